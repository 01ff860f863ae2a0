"""Any bytes into the mission readers, and missions through the wire encoding: a valid mission or one clean
MissionFileError naming the file (and the line where there is one), never a traceback, never a partial file."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.mission.files import MissionFileError, read_mission, write_mission
from groundstation.mission.items import Mission
from vehicle_sim.protocol.mission_item import MissionItem, same_float32

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=32)
TOKENS = st.sampled_from(
    [
        "0",
        "1",
        "3",
        "16",
        "22",
        "177",
        "42703",
        "-1",
        "1e400",
        "nan",
        "inf",
        "-inf",
        "0x10",
        "47.5",
        "8.5",
        "999999999999",
        "",
        "#",
        "QGC",
        "\x00",
        "é",
        "1.5e-7",
        "2147483648",
    ]
)


def mission_outcome(path: Path) -> tuple[Mission | None, list[str]]:
    """read_mission: the mission (None if refused) and what is wrong with the outcome (empty when it is a mission
    of at least one item, or one MissionFileError whose text starts with the path, is one line and names a line
    >= 1 if any)."""
    try:
        mission = read_mission(path)
    except MissionFileError as exc:
        text = str(exc)
        clean = text.startswith(str(path)) and "\n" not in text and (exc.line is None or exc.line >= 1)
        return None, [] if clean else [f"unclean error {text!r} (line {exc.line})"]
    return mission, [] if isinstance(mission, Mission) and len(mission) >= 1 else ["not a mission"]


def write_problems(mission: Mission, directory: Path) -> list[str]:
    """Writing a parsed mission either succeeds and reads back, or fails cleanly with nothing left behind."""
    problems = []
    for suffix in (".waypoints", ".plan"):
        out = directory / f"out{suffix}"
        try:
            write_mission(out, mission)
        except MissionFileError as exc:
            if not str(exc).startswith(str(out)) or out.exists():
                problems.append(f"{suffix}: unclean refusal {exc} (file left: {out.exists()})")
        else:
            if len(read_mission(out)) != len(mission):
                problems.append(f"{suffix}: read back with another length")
        left = [p.name for p in directory.iterdir() if p.name.startswith(".")]
        if left:
            problems.append(f"temporary files left: {left}")
    return problems


def round_trip_problems(path: Path) -> list[str]:
    """What is wrong with reading ``path`` and, if it is a mission, writing it again beside it."""
    mission, problems = mission_outcome(path)
    return problems if mission is None else problems + write_problems(mission, path.parent)


@SETTINGS
@given(data=st.binary(max_size=600), suffix=st.sampled_from([".waypoints", ".plan", ".txt"]))
def test_any_bytes_give_a_mission_or_a_clean_error(data: bytes, suffix: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"in{suffix}"
        path.write_bytes(data)
        problems = round_trip_problems(path)
    assert problems == []


@SETTINGS
@given(
    lines=st.lists(st.lists(TOKENS, min_size=10, max_size=13).map("\t".join), max_size=6),
    header=st.sampled_from(["QGC WPL 110", "QGC WPL 120", "", "# comment\nQGC WPL 110"]),
)
def test_wpl_shaped_text(lines: list[str], header: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "in.waypoints"
        path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
        problems = round_trip_problems(path)
    assert problems == []


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=8)
        | st.dictionaries(
            st.sampled_from(["type", "command", "frame", "params", "autoContinue", "doJumpId", "coordinate", "x"]),
            inner,
            max_size=6,
        )
    ),
    max_leaves=30,
)
ITEM = st.fixed_dictionaries(
    {
        "type": st.sampled_from(["SimpleItem", "ComplexItem", 3]),
        "command": st.sampled_from([16, 22, 177, 21, 42703, -5, 1.5, "16", None]),
        "frame": st.sampled_from([0, 2, 3, 6, 99, None]),
        "params": st.lists(st.none() | st.floats() | st.integers(-(2**33), 2**33) | JSON, min_size=0, max_size=8),
    },
    optional={"doJumpId": JSON, "autoContinue": JSON, "coordinate": JSON},
)


@SETTINGS
@given(items=st.lists(ITEM | JSON, max_size=5), home=st.lists(st.floats() | JSON, max_size=4), extra=JSON)
def test_plan_shaped_documents(items: list, home: list, extra: object) -> None:
    doc = {"fileType": "Plan", "version": 1, "mission": {"items": items, "plannedHomePosition": home}, "bnirl": extra}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "in.plan"
        path.write_text(json.dumps(doc), encoding="utf-8")
        problems = round_trip_problems(path)
    assert problems == []


INT32 = st.integers(-(2**31), 2**31 - 1)
WIRE_ITEM = st.builds(
    MissionItem,
    st.integers(0, 65535),
    st.integers(0, 255),
    st.integers(0, 65535),
    st.integers(0, 255),
    st.integers(0, 255),
    FLOATS,
    FLOATS,
    FLOATS,
    FLOATS,
    INT32,
    INT32,
    FLOATS,
    st.integers(0, 255),
)


@SETTINGS
@given(item=WIRE_ITEM, target=st.tuples(st.integers(0, 255), st.integers(0, 255)))
def test_mission_item_wire_round_trip(item: MissionItem, target: tuple[int, int]) -> None:
    packed = item.to_message(*target).pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
    msg = mavlink.MAVLink(None).parse_buffer(packed)[0]
    assert (msg.target_system, msg.target_component) == target
    back = MissionItem.from_message(msg)
    ints = ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type")
    assert all(getattr(back, f) == getattr(item, f) for f in ints)
    assert all(same_float32(getattr(back, f), getattr(item, f)) for f in ("param1", "param2", "param3", "param4", "z"))


@SETTINGS
@given(item=WIRE_ITEM, lat=st.floats(-90, 90), lon=st.floats(-180, 180))
def test_legacy_mission_item_never_raises_and_scales_global_positions(
    item: MissionItem, lat: float, lon: float
) -> None:
    legacy = mavlink.MAVLink_mission_item_message(1, 1, item.seq, 6, 16, 0, 1, *item.params, lat, lon, item.z, 0)
    msg = mavlink.MAVLink(None).parse_buffer(legacy.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))[0]
    back = MissionItem.from_message(msg)
    assert abs(back.x - lat * 1e7) <= max(1.0, abs(lat) * 1e7 * 2**-23)  # float32 latitude, scaled
    assert abs(back.y - lon * 1e7) <= max(1.0, abs(lon) * 1e7 * 2**-23)
    assert math.isfinite(back.x) and math.isfinite(back.y)
