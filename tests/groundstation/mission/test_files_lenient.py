"""Mission files read as leniently as MAVProxy and QGroundControl read them, each change said as a note; .plan
geoFence / rallyPoints; QGroundControl's complex items and old .mission; our .plan as QGroundControl writes one."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from pymavlink import mavwp

from groundstation.mission.files import (
    QGC_ALTITUDE_MODE_ABSOLUTE,
    QGC_ALTITUDE_MODE_RELATIVE,
    QGC_ALTITUDE_MODE_TERRAIN_FRAME,
    MissionFileError,
    read_mission_file,
    write_mission,
)
from groundstation.mission.items import Mission
from vehicle_sim.protocol.geofence import Circle, Fence, Polygon, RallyPoint
from vehicle_sim.protocol.mission_item import MissionItem

HOME = "0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t500\t1\n"


def _wpl(tmp_path: Path, *rows: str) -> Path:
    path = tmp_path / "m.waypoints"
    path.write_text("QGC WPL 110\n" + HOME + "".join(rows))
    return path


def test_indices_that_skip_are_renumbered_as_mavproxy_does(tmp_path: Path) -> None:
    path = _wpl(tmp_path, "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10\t1\n", "5\t0\t3\t16\t0\t0\t0\t0\t47.001\t8.0\t10\t1\n")
    got = read_mission_file(path)
    assert [i.seq for i in got.mission.items] == [0, 1, 2]
    assert got.mission.items[2].x == 470010000
    assert len(got.notes) == 1 and "index 5 at line 4 read as 2" in got.notes[0] and str(path) in got.notes[0]
    loader = mavwp.MAVWPLoader()  # pymavlink's loader (MAVProxy's wp load) numbers it the same way
    assert loader.load(str(path)) == 3 and [loader.wp(k).seq for k in range(3)] == [0, 1, 2]


def test_lat_lon_in_a_command_without_a_location_is_zeroed_with_a_note(tmp_path: Path) -> None:
    # Mission Planner writes lat/lon into CONDITION_DISTANCE (114) and RTL (20)
    path = _wpl(
        tmp_path, "1\t0\t3\t114\t5\t0\t0\t0\t47.0001\t8.0002\t0\t1\n", "2\t0\t3\t20\t0\t0\t0\t0\t47.1\t8.1\t0\t1\n"
    )
    got = read_mission_file(path)
    assert [(i.x, i.y) for i in got.mission.items[1:]] == [(0, 0), (0, 0)]
    assert len(got.notes) == 2
    assert "item 1 (CONDITION_DISTANCE): x/y 47.0001, 8.0002 zeroed (command has no location)" in got.notes[0]
    assert ":3: note:" in got.notes[0]  # names the line


def test_integer_x_y_of_a_command_without_a_location_are_kept(tmp_path: Path) -> None:
    got = read_mission_file(_wpl(tmp_path, "1\t0\t2\t203\t0\t0\t0\t0\t1\t0\t0\t1\n"))  # DIGICAM_CONTROL shoot 1
    assert (got.mission.items[1].x, got.notes) == (1, ())


def test_a_location_that_is_not_a_number_is_still_an_error(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match=r":3: x/y nan, 8.0 must be finite"):
        read_mission_file(_wpl(tmp_path, "1\t0\t3\t16\t0\t0\t0\t0\tnan\t8.0\t10\t1\n"))


def _plan(items: list, **extra) -> dict:
    return {
        "fileType": "Plan",
        "groundStation": "QGroundControl",
        "version": 1,
        "mission": {
            "plannedHomePosition": [47.0, 8.0, 500.0],
            "items": items,
            "vehicleType": 2,
            "firmwareType": 3,
            "version": 2,
        },
        **extra,
    }


def _simple(command: int, frame: int, params: list, jump_id: int) -> dict:
    return {"type": "SimpleItem", "command": command, "frame": frame, "params": params, "doJumpId": jump_id}


def test_nan_x_y_of_a_mission_frame_item_is_zeroed_and_survey_items_are_flown(tmp_path: Path) -> None:
    inner = [
        _simple(530, 2, [0, 2, None, None, None, None, None], 3),  # SET_CAMERA_MODE, as QGC writes it
        _simple(16, 3, [0, 0, 0, None, 47.001, 8.001, 30], 4),
        _simple(206, 2, [25, 0, 1, 0, 0, 0, 0], 5),
        _simple(16, 3, [0, 0, 0, None, 47.002, 8.001, 30], 6),
    ]
    survey = {
        "type": "ComplexItem",
        "complexItemType": "survey",
        "version": 5,
        "polygon": [[47.001, 8.0], [47.002, 8.0], [47.002, 8.002]],
        "TransectStyleComplexItem": {"Items": inner, "version": 2},
    }
    doc = _plan([_simple(22, 3, [0, 0, 0, None, 0, 0, 30], 1), survey, _simple(177, 2, [4, 1, 0, 0, 0, 0, 0], 7)])
    path = tmp_path / "survey.plan"
    path.write_text(json.dumps(doc))
    got = read_mission_file(path)
    assert [i.command for i in got.mission.items] == [16, 22, 530, 16, 206, 16, 177]
    assert got.mission.items[2].x == 0 and got.mission.items[2].y == 0
    assert got.mission.items[6].param1 == 3  # DO_JUMP doJumpId 4 -> seq 3, inside the survey
    assert any("survey flown through the 4 items it stores" in n for n in got.notes)
    assert any("item 2 (SET_CAMERA_MODE): x/y nan, nan zeroed (MAV_FRAME_MISSION item)" in n for n in got.notes)
    assert got.vehicle == "copter"


def test_a_complex_item_without_stored_items_is_refused_by_name(tmp_path: Path) -> None:
    path = tmp_path / "scan.plan"
    path.write_text(json.dumps(_plan([{"type": "ComplexItem", "complexItemType": "StructureScan"}])))
    with pytest.raises(MissionFileError, match=r"mission.items\[0\]: complex item 'StructureScan' stores no"):
        read_mission_file(path)


def test_the_old_qgroundcontrol_mission_json_is_read(tmp_path: Path) -> None:
    doc = {
        "MAV_AUTOPILOT": 3,
        "complexItems": [],
        "groundStation": "QGroundControl",
        "items": [
            {"autoContinue": True, "command": 22, "coordinate": [47.0, 8.0, 15], "frame": 3, "id": 1,
             "param1": 0, "param2": 0, "param3": 0, "param4": 0, "type": "missionItem"},
            {"autoContinue": True, "command": 16, "coordinate": [47.001, 8.0, 15], "frame": 3, "id": 2,
             "param1": 2, "param2": 0, "param3": 0, "param4": 0, "type": "missionItem"},
        ],
        "plannedHomePosition": {"autoContinue": True, "command": 16, "coordinate": [47.0, 8.0, 500], "frame": 0,
                                "id": 0, "param1": 0, "param2": 0, "param3": 0, "param4": 0, "type": "missionItem"},
        "version": "1.0",
    }  # fmt: skip
    path = tmp_path / "old.mission"
    path.write_text(json.dumps(doc))
    got = read_mission_file(path)
    assert [(i.command, i.x, i.param1) for i in got.mission.items] == [
        (16, 470000000, 0.0),
        (22, 470000000, 0.0),
        (16, 470010000, 2.0),
    ]
    assert got.mission.home.alt_m == 500.0 and "old .mission format" in got.notes[-1]
    doc["complexItems"] = [{"type": "survey"}]
    path.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError, match="old QGroundControl .mission with complex"):
        read_mission_file(path)


FENCE = Fence(
    (Polygon(((47.0, 8.0), (47.01, 8.0), (47.01, 8.01), (47.0, 8.01)), True),
     Polygon(((47.004, 8.004), (47.005, 8.004), (47.005, 8.005)), False)),
    (Circle(47.0, 8.0, 1500.0, True), Circle(47.003, 8.003, 20.0, False)),
)  # fmt: skip
RALLY = (RallyPoint(47.002, 8.002, 30.0), RallyPoint(47.003, 8.001, 25.5))


def _mission() -> Mission:
    home = MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, 470000000, 80000000, 500.0)
    items = [
        MissionItem(1, 6, 22, 0, 1, 0, 0, 0, math.nan, 0, 0, 20.0),
        MissionItem(2, 5, 16, 0, 1, 0, 0, 0, math.nan, 470010000, 80010000, 530.0),
        MissionItem(3, 11, 16, 0, 1, 0, 0, 0, math.nan, 470020000, 80010000, 20.0),
        MissionItem(4, 2, 178, 0, 1, 1, 3, -1, 0, 0, 0, 0.0),
    ]
    return Mission((home, *items))


def test_our_plan_is_written_as_qgroundcontrol_writes_one_and_holds_fence_and_rally(tmp_path: Path) -> None:
    path = tmp_path / "ours.plan"
    assert write_mission(path, _mission(), FENCE, RALLY) == []
    doc = json.loads(path.read_text())
    items = doc["mission"]["items"]
    # QGroundControl's SimpleMissionItem edits frames 0, 3 and 10 normally; AltitudeMode says which
    assert [(i["frame"], i.get("AltitudeMode")) for i in items] == [
        (3, QGC_ALTITUDE_MODE_RELATIVE),
        (0, QGC_ALTITUDE_MODE_ABSOLUTE),
        (10, QGC_ALTITUDE_MODE_TERRAIN_FRAME),
        (2, None),
    ]
    assert all(i["Altitude"] == i["params"][6] for i in items[:3])
    assert doc["geoFence"]["polygons"][1] == {
        "inclusion": False,
        "polygon": [[47.004, 8.004], [47.005, 8.004], [47.005, 8.005]],
        "version": 1,
    }
    assert doc["geoFence"]["circles"][0] == {
        "circle": {"center": [47.0, 8.0], "radius": 1500.0},
        "inclusion": True,
        "version": 1,
    }
    assert doc["rallyPoints"] == {"points": [[47.002, 8.002, 30.0], [47.003, 8.001, 25.5]], "version": 2}
    got = read_mission_file(path)
    assert (got.fence, got.rally) == (FENCE, RALLY)
    assert [i.frame for i in got.mission.items] == [0, 3, 0, 10, 2]


def test_a_waypoints_file_cannot_hold_the_fence_and_says_so(tmp_path: Path) -> None:
    path = tmp_path / "ours.waypoints"
    notes = write_mission(path, _mission(), FENCE, RALLY)
    assert len(notes) == 1 and "fence and rally points need .plan" in notes[0]
    assert read_mission_file(path).fence == Fence()


@pytest.mark.parametrize(
    "fence, fragment",
    [
        ({"polygons": [{"inclusion": True, "polygon": [[47, 8], [47.1, 8]]}]}, "at least 3"),
        ({"polygons": [{"inclusion": "yes", "polygon": [[47, 8], [47.1, 8], [47.1, 8.1]]}]}, "inclusion must be"),
        ({"polygons": [{"polygon": [[47, 8], [147.1, 8], [47.1, 8.1]]}]}, "latitude, longitude] in range"),
        ({"circles": [{"circle": {"center": [47, 8], "radius": 0}}]}, "radius must be a number > 0"),
        ({"circles": "none"}, "geoFence.circles must be a list"),
    ],
)
def test_bad_geofences_are_one_line_errors(tmp_path: Path, fence: dict, fragment: str) -> None:
    path = tmp_path / "f.plan"
    path.write_text(json.dumps(_plan([_simple(22, 3, [0, 0, 0, None, 0, 0, 30], 1)], geoFence=fence)))
    with pytest.raises(MissionFileError, match=fragment) as info:
        read_mission_file(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(str(path))


def test_a_rally_point_without_an_altitude_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "r.plan"
    path.write_text(json.dumps(_plan([], rallyPoints={"points": [[47.0, 8.0]]})))
    with pytest.raises(MissionFileError, match=r"rallyPoints.points\[0\]: expected \[latitude, longitude, altitude\]"):
        read_mission_file(path)
