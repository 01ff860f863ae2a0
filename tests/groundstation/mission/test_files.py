"""QGC WPL 110 and .plan files: exact round trips, pymavlink/MAVProxy/QGC dialects, one-line errors."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavwp
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.atomic_file import OutputError
from groundstation.learning.subgoals import Subgoal
from groundstation.mission.files import MissionFileError, as_qgc_writes, format_wpl, read_mission, write_mission
from groundstation.mission.items import Mission, MissionOptions, subgoals_to_mission
from vehicle_sim.protocol.mission_item import (
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    MissionItem,
    command_has_location,
)

FIELDS = (
    "seq",
    "frame",
    "command",
    "current",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
)


def exact(mission: Mission) -> list[tuple[str, ...]]:
    """Bit-exact comparison key: repr of every field (NaN == NaN, -0.0 != 0.0)."""
    return [tuple(repr(getattr(item, f)) for f in FIELDS) for item in mission.items]


def learned_mission() -> Mission:
    goals = [
        Subgoal(-1.2345678, 1.1, 0.0, 0.3),
        Subgoal(1.5, 1.25, 0.1, 0.3),
        Subgoal(1.5, 2.0, math.pi, 0.2),
        Subgoal(-1.5, 2.0, -2.0, 0.2),
    ]
    return subgoals_to_mission(goals, [0, 1, 2, 3, 0], options=MissionOptions(cruise_speed_m_s=0.75))


COMMANDS = [16, 17, 19, 20, 21, 22, 177, 178, 183, 42703, 31000]  # 31000: unknown to the dialect
PLAN_COMMANDS = [c for c in COMMANDS if c != 177]  # DO_JUMP's param1 is a doJumpId in .plan: tested apart
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=32) | st.floats(-1e6, 1e6)
INT32 = st.integers(-(2**31), 2**31 - 1)


def items_strategy(plan: bool) -> st.SearchStrategy[Mission]:
    params = st.floats(allow_nan=True, allow_infinity=False) if plan else FLOATS
    item = st.builds(
        lambda frame, command, current, auto, p, x, y, z: MissionItem(0, frame, command, current, auto, *p, x, y, z),
        st.sampled_from([0, 2, 3, 5, 6, 10, 11, 1]),
        st.sampled_from(PLAN_COMMANDS if plan else COMMANDS),
        st.just(0) if plan else st.integers(0, 255),
        st.integers(0, 1) if plan else st.integers(0, 255),
        st.tuples(params, params, params, params),
        INT32,
        INT32,
        params,
    )
    home = st.builds(
        lambda x, y, z: MissionItem(0, FRAME_GLOBAL, CMD_NAV_WAYPOINT, 1, 1, 0.0, 0.0, 0.0, 0.0, x, y, z),
        st.integers(-900_000_000, 900_000_000),
        st.integers(-1_800_000_000, 1_800_000_000),
        st.floats(-500, 9000),
    )
    return st.builds(
        lambda h, rest: Mission.from_items([h, *rest]),
        home if plan else item.filter(lambda i: i.command != 0),
        st.lists(item, max_size=12),
    )


@pytest.mark.parametrize("suffix", [".waypoints", ".txt", ".plan"])
def test_learned_mission_round_trips_exactly(tmp_path: Path, suffix: str) -> None:
    mission = learned_mission()
    path = tmp_path / f"m{suffix}"
    write_mission(path, mission)
    expected = as_qgc_writes(mission) if suffix == ".plan" else mission  # a .plan keeps frames 0/3/10, as QGC
    assert exact(read_mission(path)) == exact(expected)
    assert sorted(os.listdir(tmp_path)) == [path.name]  # no temp file left behind


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mission=items_strategy(plan=False))
def test_wpl_round_trip_property(tmp_path: Path, mission: Mission) -> None:
    path = tmp_path / "p.waypoints"
    write_mission(path, mission)
    assert exact(read_mission(path)) == exact(mission)


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mission=items_strategy(plan=True))
def test_plan_round_trip_property(tmp_path: Path, mission: Mission) -> None:
    path = tmp_path / "p.plan"
    write_mission(path, mission)
    assert exact(read_mission(path)) == exact(as_qgc_writes(mission))


def test_pymavlink_loader_reads_our_wpl_as_mavproxy_sends_it(tmp_path: Path) -> None:
    """MAVProxy's wp load = mavwp.MAVWPLoader.load + int(x*1e7) for location commands (truncation!)."""
    mission = learned_mission()
    path = tmp_path / "m.waypoints"
    write_mission(path, mission)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(mission)
    for item in mission.items:
        wp = loader.wp(item.seq)
        assert (wp.seq, wp.frame, wp.command, wp.current, wp.autocontinue) == (
            item.seq,
            item.frame,
            item.command,
            item.current,
            item.autocontinue,
        )
        assert (wp.param1, wp.param2, wp.param3, wp.param4, wp.z) == (
            item.param1,
            item.param2,
            item.param3,
            item.param4,
            item.z,
        )
        if command_has_location(wp.command):
            assert (int(wp.x * 1.0e7), int(wp.y * 1.0e7)) == (item.x, item.y)
        else:
            assert (int(wp.x), int(wp.y)) == (item.x, item.y)


def test_reads_a_file_written_by_pymavlink_the_way_mavproxy_wp_save_does(tmp_path: Path) -> None:
    mission = learned_mission()
    loader = mavwp.MAVWPLoader()
    for item in mission.items:
        scale = 1e-7 if command_has_location(item.command) else 1.0
        loader.add(
            mavlink.MAVLink_mission_item_message(
                1,
                1,
                item.seq,
                item.frame,
                item.command,
                item.current,
                item.autocontinue,
                item.param1,
                item.param2,
                item.param3,
                item.param4,
                item.x * scale,
                item.y * scale,
                item.z,
                0,
            ),
            comment="saved by MAVProxy",
        )
    path = tmp_path / "way.txt"
    loader.save(str(path))
    assert path.read_text().splitlines()[1] == "# saved by MAVProxy"
    got = read_mission(path)
    assert len(got) == len(mission)
    for a, b in zip(mission.items, got.items, strict=True):
        assert (a.seq, a.frame, a.command, a.current, a.autocontinue) == (
            b.seq,
            b.frame,
            b.command,
            b.current,
            b.autocontinue,
        )
        for pa, pb in zip((*a.params, a.z), (*b.params, b.z), strict=True):
            assert pb == pytest.approx(pa, abs=5e-7)  # %f keeps 6 decimals
        assert abs(a.x - b.x) <= 5 and abs(a.y - b.y) <= 5


MAVPROXY_TEXT = """QGC WPL 110
0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.363262\t149.165237\t584.039978\t1
# takeoff
1\t0\t3\t22\t10.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t30.000000\t1
2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.359833\t149.164703\t41.029999\t1

3\t0\t3\t178\t1.000000\t2.500000\t-1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
4\t0\t3\t20\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
"""


def test_parses_mavproxy_text_exactly(tmp_path: Path) -> None:
    path = tmp_path / "way.txt"
    path.write_text(MAVPROXY_TEXT)
    got = read_mission(path)
    assert [i.command for i in got.items] == [16, 22, 16, 178, 20]
    home = got.items[0]
    assert (home.frame, home.current, home.x, home.y, home.z) == (0, 1, -353632620, 1491652370, 584.039978)
    wp = got.items[2]
    assert (wp.frame, wp.x, wp.y, wp.z) == (FRAME_GLOBAL_RELATIVE_ALT, -353598330, 1491647030, 41.029999)
    assert got.items[1].param1 == 10.0 and got.items[3].params == (1.0, 2.5, -1.0, 0.0)


def test_mission_planner_home_row_with_command_zero(tmp_path: Path) -> None:
    path = tmp_path / "mp.waypoints"
    path.write_text(
        "QGC WPL 110\n0\t1\t0\t0\t0\t0\t0\t0\t42.3601\t-71.0942\t10\t1\n1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t1.5\t1\n"
    )
    got = read_mission(path)
    assert got.items[0].command == CMD_NAV_WAYPOINT
    assert (got.items[0].x, got.items[0].y) == (423601000, -710942000)


QGC_PLAN = {
    "fileType": "Plan",
    "groundStation": "QGroundControl",
    "version": 1,
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "rallyPoints": {"points": [], "version": 2},
    "mission": {
        "cruiseSpeed": 15,
        "firmwareType": 12,
        "hoverSpeed": 5,
        "globalPlanAltitudeMode": 1,
        "plannedHomePosition": [47.3977419, 8.5455939, 488.105],
        "vehicleType": 2,
        "version": 2,
        "items": [
            {
                "AMSLAltAboveTerrain": None,
                "Altitude": 15,
                "AltitudeMode": 1,
                "autoContinue": True,
                "command": 22,
                "doJumpId": 1,
                "frame": 3,
                "params": [0, 0, 0, None, 47.39774, 8.54559, 15],
                "type": "SimpleItem",
            },
            {
                "AMSLAltAboveTerrain": None,
                "Altitude": 15,
                "AltitudeMode": 1,
                "autoContinue": True,
                "command": 16,
                "doJumpId": 5,
                "frame": 3,
                "params": [0, 0, 0, None, 47.3977711, 8.5466122, 15],
                "type": "SimpleItem",
            },
            {
                "autoContinue": True,
                "command": 177,
                "doJumpId": 6,
                "frame": 2,
                "params": [5, 2, 0, 0, 0, 0, 0],
                "type": "SimpleItem",
            },
            {
                "autoContinue": True,
                "command": 20,
                "doJumpId": 7,
                "frame": 2,
                "params": [0, 0, 0, 0, 0, 0, 0],
                "type": "SimpleItem",
            },
        ],
    },
}


def test_reads_a_qgroundcontrol_plan(tmp_path: Path) -> None:
    path = tmp_path / "qgc.plan"
    path.write_text(json.dumps(QGC_PLAN, indent=4))
    got = read_mission(path)
    assert [i.command for i in got.items] == [16, 22, 16, 177, 20]
    home = got.items[0]
    assert (home.seq, home.frame, home.x, home.y, home.z) == (0, FRAME_GLOBAL, 473977419, 85455939, 488.105)
    takeoff = got.items[1]
    assert takeoff.frame == 3 and math.isnan(takeoff.param4) and (takeoff.x, takeoff.y) == (473977400, 85455900)
    assert got.items[3].param1 == 2.0  # DO_JUMP doJumpId 5 -> seq 2


def test_an_old_qgc_wpl_100_file_reads_as_pymavlink_reads_it(tmp_path: Path) -> None:
    path = tmp_path / "old.txt"
    # seq frame action p3 p4 p1 p2 current lon lat alt (unused) autocontinue
    path.write_text(
        "QGC WPL 100\n"
        "0 0 25 0 0 0 0 1 8.5455939 47.3977419 488.1 0 1\n"
        "1 3 24 0 0 15 0 0 8.5455900 47.3977400 20 0 1\n"
        "2 3 25 0 0 3 0.5 0 8.5460000 47.3980000 25 0 1\n"
        "3 3 3 0 0 0 0 0 0 0 0 0 1\n"
    )
    ours = read_mission(path)
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    assert len(ours) == loader.count() == 4
    for item, ref in zip(ours.items, (loader.wp(i) for i in range(loader.count())), strict=True):
        assert (item.seq, item.frame, item.command, item.current, item.autocontinue) == (
            ref.seq,
            ref.frame,
            ref.command,
            ref.current,
            ref.autocontinue,
        )
        for name in ("param1", "param2", "param3", "param4", "z"):
            assert getattr(item, name) == pytest.approx(getattr(ref, name), abs=1e-4), name
        if item.has_location:
            assert (item.x, item.y) == (round(ref.x * 1e7), round(ref.y * 1e7))


@pytest.mark.parametrize("suffix", [".waypoints", ".plan"])
def test_a_byte_order_mark_is_not_part_of_the_file(tmp_path: Path, suffix: str) -> None:
    plain = tmp_path / f"plain{suffix}"
    write_mission(plain, learned_mission())
    bom = tmp_path / f"bom{suffix}"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    assert exact(read_mission(bom)) == exact(read_mission(plain))


def _assert_error(path: Path, line: int | None, fragment: str) -> None:
    with pytest.raises(MissionFileError) as info:
        read_mission(path)
    message = str(info.value)
    assert "\n" not in message
    prefix = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(prefix), message
    assert fragment in message, message


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("", 1, "empty file"),
        ("QGC WPL 120\n0 1 0 16 0 0 0 0 1 2 3 1\n", 1, "unsupported header 'QGC WPL 120'"),
        ("QGC WPL 100\n0 1 0 16 0 0 0 0 1 2 3 1\n", 2, "expected 13 fields (QGC WPL 100), found 12"),
        ("QGC WPL 100\n0 0 16 0 0 0 0 1 8.5 47.3 500 0 1\n", 2, "unknown QGC WPL 100 action 16"),
        ("QGC WPL PB 110\nwaypoint {\n}\n", 1, "'wp save' it as QGC WPL 110"),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t16\t0\t0\t0\t1\t2\t3\t1\n",
            3,
            "expected 12 fields, found 11",
        ),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n\n# c\n1\t0\t3\t16\tfast\t0\t0\t0\t1\t2\t3\t1\n",
            5,
            "param1 'fast' is not a number",
        ),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t16\t0\t0\t0\t0\tnan\t2\t3\t1\n",
            3,
            "must be finite",
        ),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t300\t2\t3\t1\n", 2, "does not fit MISSION_ITEM_INT"),
        ("QGC WPL 110\n", 1, "no mission items"),
    ],
)
def test_wpl_errors_name_file_and_line(tmp_path: Path, text: str, line: int, fragment: str) -> None:
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    _assert_error(path, line, fragment)


def _plan_with(item: dict[str, object]) -> tuple[str, int]:
    """A QGC plan with `item` inserted as items[1], and the line its '{' is on (found via a marker key)."""
    doc = json.loads(json.dumps(QGC_PLAN))
    doc["mission"]["items"].insert(1, {"marker": True, **item})
    text = json.dumps(doc, indent=4)
    marker_line = next(i for i, line in enumerate(text.splitlines(), start=1) if '"marker"' in line)
    return text, marker_line - 1


SURVEY = _plan_with({"type": "ComplexItem", "complexItemType": "survey"})
SHORT_PARAMS = _plan_with({"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0]})
TEXT_PARAM = _plan_with({"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, 0, "a", 0, 0]})
NO_COMMAND = _plan_with({"type": "SimpleItem", "frame": 3, "params": [0, 0, 0, 0, 0, 0, 0]})


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ('{"fileType": "Plan",\n "mission": {\n "items": [,]}}', 3, "invalid JSON"),
        ('{"fileType": "Mission"}', 1, "not a QGroundControl plan"),
        ('{"fileType": "Plan",\n "mission": {"items": []}}', 2, "plannedHomePosition"),
        (*SURVEY, "mission.items[1]: complex item 'survey' stores no mission items"),
        (*SHORT_PARAMS, "params must be a list of 7"),
        (*TEXT_PARAM, 'expected a number or null, got "a"'),
        (*NO_COMMAND, "missing key 'command'"),
    ],
)
def test_plan_errors_name_file_and_line(tmp_path: Path, text: str, line: int, fragment: str) -> None:
    path = tmp_path / "bad.plan"
    path.write_text(text)
    _assert_error(path, line, fragment)


def test_unreadable_and_unknown_files(tmp_path: Path) -> None:
    _assert_error(tmp_path / "missing.plan", None, "cannot read")
    binary = tmp_path / "bin.waypoints"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    _assert_error(binary, None, "not a text file")
    with pytest.raises(MissionFileError, match="unknown mission file extension '.json'"):
        write_mission(tmp_path / "m.json", learned_mission())
    jump_home = Mission.from_items([*learned_mission().items[:2], MissionItem(0, 2, 177, 0, 1, 0, 1, 0, 0, 0, 0, 0)])
    with pytest.raises(MissionFileError, match="DO_JUMP target 0.0 is not an item"):
        write_mission(tmp_path / "jump.plan", jump_home)


def test_failed_write_leaves_the_previous_file_untouched(tmp_path: Path) -> None:
    path = tmp_path / "keep.plan"
    write_mission(path, learned_mission())
    before = path.read_bytes()
    items = list(learned_mission().items)
    items[2] = MissionItem(2, 6, 16, 0, 1, math.inf, 0, 0, 0, 1, 2, 3.0)  # QGC JSON has no infinity
    with pytest.raises(MissionFileError, match="keep.plan: "):
        write_mission(path, Mission(tuple(items)))
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["keep.plan"]
    with pytest.raises(OutputError, match=r"dir.waypoints: cannot write: No such file or directory$"):
        write_mission(tmp_path / "no" / "such" / "dir.waypoints", learned_mission())


def test_wpl_text_is_tab_separated_with_twelve_columns() -> None:
    lines = format_wpl(learned_mission()).splitlines()
    assert lines[0] == "QGC WPL 110"
    assert all(len(line.split("\t")) == 12 for line in lines[1:])
    assert lines[1].split("\t")[8:10] == ["42.360100025", "-71.094200025"]
