"""Pre-upload validation: altitudes, arena/geofence, supported commands, frames, params."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import Mission, MissionOptions, subgoals_to_mission
from groundstation.mission.validate import (
    SUPPORTED_COMMANDS,
    ArenaLimits,
    MissionRejected,
    mission_problems,
    validate_mission,
)
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, Home, deg_to_e7, east_to_lon_deg
from vehicle_sim.protocol.mission_item import CMD_NAV_ATTITUDE_TIME, CMD_NAV_TAKEOFF, MissionItem

ARENA = ArenaLimits(fence_radius_m=5.0, alt_max_m=3.0)
QUANTUM_M = 0.0083
"""East metres of 1e-7 degree of longitude at the default home, the wire resolution."""


def distance_in(problem: str) -> float:
    return float(re.search(r": ([0-9.]+) m from home", problem).group(1))  # type: ignore[union-attr]


def mission_of(*goals: Subgoal, **options: object) -> Mission:
    return subgoals_to_mission(list(goals), list(range(len(goals))), options=MissionOptions(**options))


def replace_item(mission: Mission, seq: int, **changes: object) -> Mission:
    items = list(mission.items)
    items[seq] = dataclasses.replace(items[seq], **changes)
    return Mission(tuple(items))


def test_learned_square_inside_the_arena_passes() -> None:
    mission = mission_of(
        Subgoal(-1, 1, 0, 0.25),
        Subgoal(1, 1, 0, 0.25),
        Subgoal(1, 2, math.pi, 0.25),
        Subgoal(-1, 2, 0, 0.25),
        cruise_speed_m_s=1.0,
    )
    assert mission_problems(mission, ARENA) == []
    validate_mission(mission, ARENA)


def test_fence_radius_is_horizontal_distance_from_home() -> None:
    inside = mission_of(Subgoal(4.99, 1.0, 0.0, 1.0))
    outside = mission_of(Subgoal(-5.02, 1.0, 0.0, 1.0))
    assert mission_problems(inside, ARENA) == []
    problems = mission_problems(outside, ARENA)
    # the waypoint (seq 2) and the landing below it (seq 3) are both outside
    assert len(problems) == 2
    assert problems[0].startswith("item 2 (MAV_CMD_NAV_WAYPOINT): ")
    assert problems[0].endswith(" m from home, outside the fence radius 5.000 m (FENCE_RADIUS)")
    assert distance_in(problems[0]) == pytest.approx(5.02, abs=QUANTUM_M)


def test_fence_is_measured_from_the_vehicle_home_when_given() -> None:
    mission = mission_of(Subgoal(4.0, 1.0, 0.0, 1.0))
    moved_home = Home(DEFAULT_HOME.lat_deg, east_to_lon_deg(-2.0, DEFAULT_HOME), DEFAULT_HOME.alt_m)
    assert mission_problems(mission, ARENA) == []
    problems = mission_problems(mission, ARENA, home=moved_home)
    assert distance_in(problems[0]) == pytest.approx(6.0, abs=QUANTUM_M)


def test_altitude_ceiling_and_floor() -> None:
    assert "above the fence ceiling 3.000 m" in mission_problems(mission_of(Subgoal(0, 3.5, 0, 1)), ARENA)[1]
    low = replace_item(mission_of(Subgoal(0, 1, 0, 1)), 2, z=-0.5)
    assert mission_problems(low, ARENA) == [
        "item 2 (MAV_CMD_NAV_WAYPOINT): altitude -0.500 m below the minimum 0.000 m"
    ]
    raised_floor = ArenaLimits(fence_radius_m=5.0, alt_max_m=3.0, alt_min_m=0.5)
    assert mission_problems(mission_of(Subgoal(0, 0.4, 0, 1)), raised_floor)[0].startswith("item 2")


def test_amsl_frame_altitudes_are_converted_with_home_altitude() -> None:
    mission = mission_of(Subgoal(0, 1, 0, 1))
    amsl_ok = replace_item(mission, 2, frame=0, z=DEFAULT_HOME.alt_m + 2.9)
    amsl_high = replace_item(mission, 2, frame=0, z=DEFAULT_HOME.alt_m + 3.1)
    assert mission_problems(amsl_ok, ARENA) == []
    assert "3.100 m above" in mission_problems(amsl_high, ARENA)[0]


def test_unsupported_commands_frames_and_params_are_named() -> None:
    mission = mission_of(Subgoal(0, 1, 0.0, 1), Subgoal(1, 1, 1.0, 1))
    servo = replace_item(mission, 2, command=183, frame=2, param1=9.0, param2=1500.0, x=0, y=0)
    assert mission_problems(servo, ARENA) == []  # the bundled vehicle runs servo commands as events
    parachute = replace_item(mission, 2, command=208, frame=2, x=0, y=0)
    assert mission_problems(parachute, ARENA) == [
        "item 2 (MAV_CMD_DO_PARACHUTE): command 208 not supported by the vehicle"
    ]
    assert mission_problems(mission, ARENA, supported_commands=SUPPORTED_COMMANDS - {CMD_NAV_ATTITUDE_TIME}) == [
        "item 4 (MAV_CMD_NAV_ATTITUDE_TIME): command 42703 not supported by the vehicle"
    ]
    local = replace_item(mission, 2, frame=1)
    assert "frame 1 unsupported" in mission_problems(local, ARENA)[0]
    nan_hold = replace_item(mission, 2, param1=math.nan)
    assert "params must be finite" in mission_problems(nan_hold, ARENA)[0]
    assert mission_problems(replace_item(mission, 2, param4=math.nan), ARENA) == []  # NaN yaw = default
    roll = replace_item(mission, 4, param2=190.0)
    assert mission_problems(roll, ARENA) == ["item 4 (MAV_CMD_NAV_ATTITUDE_TIME): roll 190.0 deg outside [-180, 180]"]
    assert "out of range" in mission_problems(replace_item(mission, 2, x=deg_to_e7(91.0)), ARENA)[0]
    huge = replace_item(mission, 2, param3=1e39)  # finite in Python, no float32 on the wire
    assert "must fit a float32" in mission_problems(huge, ARENA)[0]
    assert mission_problems(replace_item(mission, 2, param3=3.4e38), ARENA) == []
    # with no command list the vehicle decides: a servo item is checked for frame and params only
    assert mission_problems(servo, ARENA, supported_commands=None) == []


def test_takeoff_must_climb_and_home_must_come_first() -> None:
    mission = mission_of(Subgoal(0, 1, 0, 1))
    grounded = replace_item(mission, 1, z=0.0)
    assert mission_problems(grounded, ARENA) == [
        "item 1 (MAV_CMD_NAV_TAKEOFF): takeoff altitude 0.000 m must be above home"
    ]
    no_home = Mission.from_items(mission.items[1:])
    assert mission_problems(no_home, ARENA)[0].startswith("item 0 must be the home position")
    assert mission_problems(Mission(mission.items[:1]), ARENA) == ["mission has no items after home"]
    assert mission_problems(Mission(()), ARENA) == ["mission has no items (item 0 must be home)"]
    assert mission.items[1].command == CMD_NAV_TAKEOFF


def test_validate_raises_one_line_with_every_reason() -> None:
    mission = mission_of(Subgoal(9.0, 4.0, 0, 1))
    with pytest.raises(MissionRejected) as info:
        validate_mission(mission, ARENA)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("mission rejected: ")
    assert len(info.value.reasons) == 4  # takeoff + waypoint ceiling, waypoint + landing outside the fence
    assert all(reason in message for reason in info.value.reasons)


def test_limits_from_vehicle_parameters_with_fallback() -> None:
    fallback = ArenaLimits(fence_radius_m=10.0, alt_max_m=4.0, alt_min_m=0.2)
    limits = ArenaLimits.from_params({"FENCE_RADIUS": 6.0, "FENCE_ALT_MAX": 2.5}, fallback)
    assert limits == ArenaLimits(fence_radius_m=6.0, alt_max_m=2.5, alt_min_m=0.2)
    assert ArenaLimits.from_params({"FENCE_RADIUS": 0.0}, fallback) == fallback
    assert ArenaLimits.from_params({}) == ArenaLimits()
    with pytest.raises(ValueError):
        ArenaLimits(fence_radius_m=-1.0)


def test_unlimited_arena_still_checks_altitude_floor() -> None:
    far = mission_of(Subgoal(500.0, 100.0, 0.0, 1.0))
    assert mission_problems(far, ArenaLimits()) == []
    item = far.items[2]
    below = replace_item(far, 2, z=-1.0)
    assert mission_problems(below, ArenaLimits())[0].startswith(f"item {item.seq}")
    assert isinstance(item, MissionItem)
