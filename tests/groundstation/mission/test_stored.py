"""The read-back check against ArduPilot's way of storing items (AP_Mission: integer fields, centimetre
altitudes, params it does not keep read back as 0). Expected read-backs are written out by hand from
ArduPilot's conversion rules, not computed by the code under test."""

from __future__ import annotations

import dataclasses
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import (
    Mission,
    MissionOptions,
    mission_differences,
    stored_changes,
    subgoals_to_mission,
)
from groundstation.mission.stored import ardupilot_stored, is_fixed_wing

SUBGOALS = [Subgoal(1.0, 1.2345, 0.0, 1.0), Subgoal(-0.5, 1.5, math.radians(171.9), 1.0)]


def _learned() -> Mission:
    return subgoals_to_mission(SUBGOALS, [0, 1], options=MissionOptions(hold_s=1.5, cruise_speed_m_s=0.8))


def _as_arducopter_gives_it_back(m: Mission) -> Mission:
    """Item by item, what ArduCopter sends back for this mission (by hand, per AP_Mission)."""
    by_command = {
        mavlink.MAV_CMD_NAV_TAKEOFF: {"param1": 0.0},
        mavlink.MAV_CMD_DO_CHANGE_SPEED: {"param1": 1.0, "param3": -1.0},  # speed type, throttle as ints
        mavlink.MAV_CMD_NAV_WAYPOINT: {"param1": 1.0, "param2": 0.0},  # whole seconds; radius not kept
        mavlink.MAV_CMD_NAV_ATTITUDE_TIME: {"param1": 2.0, "param2": 171.0},  # whole degrees
        mavlink.MAV_CMD_NAV_LAND: {"param4": 1.0},  # yaw direction flag
    }
    out = [m.items[0]]
    for item in m.items[1:]:
        fields = dict(by_command[item.command])
        if item.has_location and item.z == pytest.approx(1.2345):
            fields["z"] = 1.23  # whole centimetres
        frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT if item.has_location else item.frame  # non-INT frame back
        out.append(dataclasses.replace(item, frame=frame, **fields))
    return Mission.from_items(out)


def test_an_arducopter_read_back_passes_and_its_changes_are_reported():
    sent = _learned()
    got = _as_arducopter_gives_it_back(sent)
    assert mission_differences(sent, got) != []  # a float32-exact comparison fails on it
    assert mission_differences(sent, got, ardupilot=True) == []
    changes = stored_changes(sent, got)
    assert any("NAV_WAYPOINT" in c and "param1 1.5 -> 1" in c and "param2 0.15 -> 0" in c for c in changes)
    assert any("z 1.2345 -> 1.23" in c for c in changes)
    assert any("NAV_ATTITUDE_TIME" in c and "171" in c for c in changes)


def test_the_item_as_sent_still_passes_for_a_vehicle_that_keeps_everything():
    sent = _learned()  # the bundled SITL says ArduPilot but stores every field at float32
    assert mission_differences(sent, sent, ardupilot=True) == []
    assert stored_changes(sent, sent) == []


@pytest.mark.parametrize("field, value", [("x", 1), ("y", -7), ("z", 0.05), ("param1", 3.0)])
def test_a_real_change_is_still_a_difference(field, value):
    sent = _learned()
    got = _as_arducopter_gives_it_back(sent)
    seq = next(i.seq for i in sent.items[1:] if i.command == mavlink.MAV_CMD_NAV_WAYPOINT)
    item = got.items[seq]
    new = getattr(item, field) + value if field in ("x", "y", "z") else value
    items = list(got.items)
    items[seq] = dataclasses.replace(item, **{field: new})
    diffs = mission_differences(sent, Mission.from_items(items), ardupilot=True)
    assert len(diffs) == 1 and diffs[0].startswith(f"seq {seq} (MAV_CMD_NAV_WAYPOINT): {field}")


def test_plane_keeps_radius_and_pass_by_in_a_byte_each():
    wp = next(i for i in _learned().items[1:] if i.command == mavlink.MAV_CMD_NAV_WAYPOINT)
    wp = dataclasses.replace(wp, param1=5.0, param2=30.7, param3=400.0)
    stored = ardupilot_stored(wp, fixed_wing=True)
    assert (stored.param1, stored.param2, stored.param3, stored.param4) == (0.0, 30.0, 255.0, 0.0)
    assert is_fixed_wing(mavlink.MAV_TYPE_FIXED_WING) and not is_fixed_wing(mavlink.MAV_TYPE_QUADROTOR)


def test_params_of_a_command_the_model_does_not_cover_are_not_compared_on_ardupilot():
    sent = _learned()
    items = list(sent.items)
    roi = dataclasses.replace(items[2], command=mavlink.MAV_CMD_DO_SET_ROI, param1=3.0, param2=7.5)
    items[2] = roi
    sent = Mission.from_items(items)
    got_items = list(sent.items)
    got_items[2] = dataclasses.replace(roi, param2=0.0)
    got = Mission.from_items(got_items)
    assert mission_differences(sent, got, ardupilot=True) == []
    assert mission_differences(sent, got) != []
