"""3-D subgoals as a mission: where each item points (checked through the geodesy's inverse), heading, take-off
top and landing, end actions, the vehicle's fence limits, and exact WPL 110 / .plan round trips."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.frames import FRAME_3D, PLANAR
from groundstation.learning.subgoals import Subgoal
from groundstation.mission.files import read_mission, write_mission
from groundstation.mission.items import EndAction, Mission, MissionOptions, mission_differences, subgoals_to_mission
from groundstation.mission.items3d import mission_frame, subgoals3d_to_mission
from groundstation.mission.validate import ArenaLimits, MissionRejected, mission_problems, validate_mission
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, Home, offsets_from_home_m

M = mavlink
HOME = Home(47.397742, 8.545594, 488.0)
TOP = Subgoal.from_pose(FRAME_3D, (0.4, -0.8, 12.0, 0.1), 0.1)
A = Subgoal.from_pose(FRAME_3D, (60.0, 10.0, 15.0, math.radians(45.0)), 0.2)
B = Subgoal.from_pose(FRAME_3D, (60.0, 90.0, 30.0, -math.radians(170.0)), 0.2)
C = Subgoal.from_pose(FRAME_3D, (-20.0, 90.0, 30.0, math.pi), 0.2)
LANDING = Subgoal.from_pose(FRAME_3D, (1.0, 1.5, 0.8, 0.0), 0.1)
SUBGOALS = (TOP, A, B, C, LANDING)


def _where(item) -> tuple[float, float]:
    north, east = offsets_from_home_m(item.lat_deg, item.lon_deg, HOME)
    return float(north), float(east)


def test_waypoints_point_at_the_subgoals_with_their_heading():
    mission = subgoals3d_to_mission(
        SUBGOALS, [0, 1, 2, 3, 1, 2, 4], HOME, MissionOptions(hold_s=0.5, acceptance_radius_m=2.0)
    )
    commands = [item.command for item in mission.items]
    assert commands == [M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF] + [M.MAV_CMD_NAV_WAYPOINT] * 5 + [
        M.MAV_CMD_NAV_LAND
    ]
    assert mission.items[1].z == TOP.up_m  # the first visit near home is the take-off's climb
    for item, goal in zip(mission.items[2:7], (A, B, C, A, B), strict=True):
        assert item.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        north, east = _where(item)
        assert abs(north - goal.north_m) < 0.02 and abs(east - goal.east_m) < 0.02  # 1e-7 deg is about 1 cm
        assert item.z == goal.up_m
        assert abs(math.remainder(math.radians(item.param4) - goal.yaw_rad, 2 * math.pi)) < 1e-9
        assert (item.param1, item.param2) == (0.5, 2.0)
    north, east = _where(mission.items[-1])
    assert abs(north - LANDING.north_m) < 0.02 and abs(east - LANDING.east_m) < 0.02 and mission.items[-1].z == 0.0


def test_without_a_take_off_top_the_take_off_climbs_to_the_first_waypoint():
    mission = subgoals3d_to_mission(SUBGOALS, [1, 2], HOME, MissionOptions(end_action=EndAction.RTL))
    assert mission.items[1].z == A.up_m
    assert [i.command for i in mission.items[2:]] == [M.MAV_CMD_NAV_WAYPOINT] * 2 + [M.MAV_CMD_NAV_RETURN_TO_LAUNCH]
    hold = subgoals3d_to_mission(
        SUBGOALS, [1, 2, 4], HOME, MissionOptions(end_action=EndAction.HOLD), yaw_from_subgoals=False
    )
    assert hold.items[-1].command == M.MAV_CMD_NAV_LOITER_UNLIM
    assert _where(hold.items[-1]) == _where(hold.items[-2]) and hold.items[-1].z == B.up_m  # the landing dropped
    assert all(math.isnan(i.param4) for i in hold.items[2:4])


def test_visits_on_the_ground_are_not_waypoints():
    """The bundled sample's sequence starts take-off top, ground, ...: time on the ground before the take-off (or
    between two flights that did not disarm) is the mission's own take-off and landing, never a 0 m waypoint."""
    ground = [4, 0, 4, 1, 2, 4, 3, 0, 4]  # ground first, top, ground, A, B, ground (touch-down), C, top, landing
    mission = subgoals3d_to_mission(SUBGOALS, ground, HOME)
    commands = [item.command for item in mission.items]
    assert commands == [M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF] + [M.MAV_CMD_NAV_WAYPOINT] * 4 + [
        M.MAV_CMD_NAV_LAND
    ]
    assert mission.items[1].z == TOP.up_m
    assert [item.z for item in mission.items[2:6]] == [A.up_m, B.up_m, C.up_m, TOP.up_m]
    only_ground = subgoals3d_to_mission(SUBGOALS, [4, 4], HOME)
    assert [i.command for i in only_ground.items[1:]] == [M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND]


def test_the_vehicles_fence_limits_are_applied():
    mission = subgoals3d_to_mission(SUBGOALS, [0, 1, 2, 3, 4], HOME)
    validate_mission(mission, ArenaLimits(fence_radius_m=300.0, alt_max_m=100.0), home=HOME)
    problems = mission_problems(
        mission, ArenaLimits.from_params({"FENCE_RADIUS": 80.0, "FENCE_ALT_MAX": 25.0}), home=HOME
    )
    b_dist = math.hypot(B.north_m, B.east_m)
    assert any(f"{b_dist:.3f} m from home, outside the fence radius 80.000 m" in p for p in problems), problems
    assert any("altitude 30.000 m above the fence ceiling 25.000 m" in p for p in problems), problems
    with pytest.raises(MissionRejected):
        validate_mission(mission, ArenaLimits(fence_radius_m=80.0), home=HOME)


def test_a_two_lap_mission_with_do_jump_is_validated():
    mission = subgoals3d_to_mission(SUBGOALS, [1, 2, 3], HOME)
    items = list(mission.items)
    jump = dataclasses.replace(
        items[2],
        command=M.MAV_CMD_DO_JUMP,
        frame=M.MAV_FRAME_MISSION,
        param1=2.0,
        param2=1.0,
        param3=0.0,
        param4=0.0,
        x=0,
        y=0,
        z=0.0,
    )
    ok = Mission.from_items(items[:5] + [jump] + items[5:])
    assert mission_problems(ok, ArenaLimits(), home=HOME) == []
    bad = Mission.from_items(items[:5] + [dataclasses.replace(jump, param1=40.0)] + items[5:])
    assert any("jump to item 40" in p for p in mission_problems(bad, ArenaLimits(), home=HOME))


@pytest.mark.parametrize("suffix", [".waypoints", ".plan"])
def test_3d_missions_round_trip_through_files(tmp_path, suffix):
    mission = subgoals3d_to_mission(SUBGOALS, [0, 1, 2, 3, 1, 2, 4], HOME, MissionOptions(cruise_speed_m_s=4.0))
    path = tmp_path / f"m{suffix}"
    write_mission(path, mission)
    back = read_mission(path)
    assert mission_differences(mission, back, from_seq=0) == []
    assert len(back) == len(mission)
    got = np.array([_where(i) for i in back.items[2:]])
    want = np.array([_where(i) for i in mission.items[2:]])
    assert np.max(np.abs(got - want)) < 1e-9


def test_mission_frame_is_3d_only_off_the_planar_axis():
    planar = subgoals_to_mission([Subgoal(1.0, 1.5, 0.0, 0.5), Subgoal(-1.0, 1.0, 0.0, 0.5)], [0, 1])
    assert mission_frame(planar) is PLANAR
    three_d = subgoals3d_to_mission([Subgoal.from_pose(FRAME_3D, (20.0, 5.0, 10.0, math.nan), 1.0)], [0], DEFAULT_HOME)
    assert mission_frame(three_d) is FRAME_3D
