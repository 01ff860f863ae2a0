"""Subgoals -> MAVLink mission items, and back to the planar frame for reports."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import (
    ON_FLOOR_M,
    EndAction,
    Mission,
    MissionOptions,
    mission_differences,
    mission_to_planar,
    subgoals_to_mission,
)
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, WGS84_A_M, WGS84_E2, Home, deg_to_e7, east_to_lon_deg
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MissionItem,
    float32,
    same_float32,
)

SQUARE = [
    Subgoal(-1.0, 1.0, 0.0, 0.25),
    Subgoal(1.0, 1.0, 0.0, 0.25),
    Subgoal(1.0, 2.0, 0.0, 0.25),
    Subgoal(-1.0, 2.0, 0.0, 0.25),
]


def lon_quantum_m(home: Home) -> float:
    """East metres of one 1e-7 degree of longitude at home (the wire resolution)."""
    lat = math.radians(home.lat_deg)
    r_e = WGS84_A_M / math.sqrt(1 - WGS84_E2 * math.sin(lat) ** 2)
    return math.radians(1e-7) * r_e * math.cos(lat)


def test_square_mission_layout() -> None:
    mission = subgoals_to_mission(SQUARE, [0, 1, 2, 3, 0])
    commands = [item.command for item in mission.items]
    assert commands == [CMD_NAV_WAYPOINT, CMD_NAV_TAKEOFF] + [CMD_NAV_WAYPOINT] * 5 + [CMD_NAV_LAND]
    assert [item.seq for item in mission.items] == list(range(len(mission)))
    home = mission.items[0]
    assert (home.frame, home.current, home.x, home.y, home.z) == (FRAME_GLOBAL, 1, 423601000, -710942000, 10.0)
    assert all(item.current == 0 for item in mission.items[1:])
    assert all(item.frame == FRAME_GLOBAL_RELATIVE_ALT_INT for item in mission.items[1:])
    takeoff = mission.items[1]
    assert (takeoff.x, takeoff.y, takeoff.z) == (home.x, home.y, 1.0)  # first waypoint's altitude
    for item, index in zip(mission.items[2:7], [0, 1, 2, 3, 0], strict=True):
        goal = SQUARE[index]
        assert item.x == 423601000
        assert item.y == deg_to_e7(east_to_lon_deg(goal.east_m, DEFAULT_HOME))
        assert item.z == goal.up_m
        assert (item.param1, item.param2) == (1.0, 0.15)
    land = mission.items[-1]
    assert (land.x, land.y, land.z) == (mission.items[6].x, mission.items[6].y, 0.0)


def test_takeoff_altitude_is_at_least_half_a_metre_and_overridable() -> None:
    low = [Subgoal(0.5, 0.2, 0.0, 1.0)]
    assert subgoals_to_mission(low, [0]).items[1].z == 0.5
    assert subgoals_to_mission(low, [0], options=MissionOptions(takeoff_alt_m=3.0)).items[1].z == 3.0


def test_attitude_item_follows_only_tilted_subgoals() -> None:
    threshold = math.radians(20.0)
    goals = [
        Subgoal(0.0, 1.0, threshold, 0.3),  # exactly at the threshold: level enough
        Subgoal(1.0, 2.0, math.pi, 0.3),  # inverted (the flip)
        Subgoal(0.0, 1.5, -0.5, 0.2),  # -28.6 deg
        Subgoal(0.5, 1.5, 3 * math.pi / 2, 0.2),
    ]  # unwrapped 270 deg == -90 deg
    mission = subgoals_to_mission(goals, [0, 1, 2, 3], options=MissionOptions(attitude_hold_s=2.5))
    commands = [item.command for item in mission.items]
    assert commands == [
        CMD_NAV_WAYPOINT,
        CMD_NAV_TAKEOFF,
        CMD_NAV_WAYPOINT,
        CMD_NAV_WAYPOINT,
        CMD_NAV_ATTITUDE_TIME,
        CMD_NAV_WAYPOINT,
        CMD_NAV_ATTITUDE_TIME,
        CMD_NAV_WAYPOINT,
        CMD_NAV_ATTITUDE_TIME,
        CMD_NAV_LAND,
    ]
    attitudes = [item for item in mission.items if item.command == CMD_NAV_ATTITUDE_TIME]
    # roll wrapped to (-pi, pi]: the inverted subgoal is +180 deg
    assert [a.param2 for a in attitudes] == pytest.approx([180.0, math.degrees(-0.5), -90.0], abs=1e-12)
    for item in attitudes:
        assert (item.frame, item.param1, item.param3, item.param4, item.x, item.y, item.z) == (
            FRAME_MISSION,
            2.5,
            0.0,
            0.0,
            0,
            0,
            0.0,
        )


@pytest.mark.parametrize(
    "action, command, frame",
    [
        (EndAction.LAND, CMD_NAV_LAND, FRAME_GLOBAL_RELATIVE_ALT_INT),
        (EndAction.HOLD, CMD_NAV_LOITER_UNLIM, FRAME_GLOBAL_RELATIVE_ALT_INT),
        (EndAction.RTL, CMD_NAV_RETURN_TO_LAUNCH, FRAME_MISSION),
    ],
)
def test_end_actions(action: EndAction, command: int, frame: int) -> None:
    mission = subgoals_to_mission(SQUARE, [0, 1], options=MissionOptions(end_action=action))
    last = mission.items[-1]
    assert (last.command, last.frame) == (command, frame)
    if command == CMD_NAV_LOITER_UNLIM:
        assert (last.x, last.y, last.z) == (mission.items[-2].x, mission.items[-2].y, mission.items[-2].z)


def test_end_action_accepts_strings() -> None:
    assert MissionOptions(end_action="rtl").end_action is EndAction.RTL  # type: ignore[arg-type]


def test_cruise_speed_adds_change_speed_after_takeoff() -> None:
    mission = subgoals_to_mission(SQUARE, [0, 1], options=MissionOptions(cruise_speed_m_s=1.5))
    speed = mission.items[2]
    assert (speed.command, speed.frame, speed.param1, speed.param2, speed.param3) == (
        CMD_DO_CHANGE_SPEED,
        FRAME_MISSION,
        1.0,
        1.5,
        -1.0,
    )


def test_bad_sequences_and_options_are_refused() -> None:
    with pytest.raises(ValueError, match="empty sequence"):
        subgoals_to_mission(SQUARE, [])
    with pytest.raises(ValueError, match="subgoal 4"):
        subgoals_to_mission(SQUARE, [0, 4])
    for bad in (
        {"acceptance_radius_m": 0.0},
        {"hold_s": -1.0},
        {"takeoff_alt_m": 0.0},
        {"attitude_threshold_rad": 4.0},
        {"cruise_speed_m_s": math.nan},
        {"end_action": "hover"},
    ):
        with pytest.raises(ValueError):
            MissionOptions(**bad)  # type: ignore[arg-type]


def test_mission_requires_contiguous_seq() -> None:
    item = subgoals_to_mission(SQUARE, [0]).items[1]
    with pytest.raises(ValueError, match="seq"):
        Mission((item,))
    assert Mission.from_items([item, item]).items[1].seq == 1


@settings(max_examples=60, deadline=None, database=None)
@given(
    goals=st.lists(
        st.builds(
            Subgoal, st.floats(-20, 20), st.floats(ON_FLOOR_M, 10), st.floats(-math.pi, math.pi), st.floats(0.01, 1.0)
        ),
        min_size=1,
        max_size=6,
    ),
    data=st.data(),
    lat=st.floats(-70, 70),
    lon=st.floats(-179, 179),
)
def test_planar_report_recovers_the_subgoals(goals: list[Subgoal], data: st.DataObject, lat: float, lon: float) -> None:
    home = Home(lat, lon, 5.0)
    sequence = data.draw(st.lists(st.integers(0, len(goals) - 1), min_size=1, max_size=8))
    options = MissionOptions()
    mission = subgoals_to_mission(goals, sequence, home, options)
    planar = [p for p in mission_to_planar(mission) if p.command == CMD_NAV_WAYPOINT]
    assert len(planar) == len(sequence)
    half_quantum = lon_quantum_m(home) / 2 * (1 + 1e-6)
    for point, index in zip(planar, sequence, strict=True):
        goal = goals[index]
        assert abs(point.y_m - goal.east_m) <= half_quantum + 1e-9
        assert point.z_m == goal.up_m
        assert abs(point.north_m) <= 0.006  # lat rounded to 1e-7 deg, < 5.6 mm
        wrapped = math.remainder(goal.roll_rad, 2 * math.pi)
        if abs(wrapped) > options.attitude_threshold_rad:
            assert point.roll_rad is not None
            assert math.remainder(point.roll_rad - goal.roll_rad, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        else:
            assert point.roll_rad is None


def test_visits_on_the_floor_are_the_take_off_and_landing_not_waypoints() -> None:
    pad, corner, touch, other, set_down = (
        Subgoal(0.0, 0.01, 0.0, 0.1),
        Subgoal(0.0, 1.0, 0.0, 0.2),
        Subgoal(0.5, -0.003, 0.0, 0.1),
        Subgoal(1.0, 1.0, 0.0, 0.2),
        Subgoal(1.4, 0.02, 0.0, 0.1),
    )
    mission = subgoals_to_mission([pad, corner, touch, other, set_down], [0, 1, 2, 3, 4])
    planar = mission_to_planar(mission)
    waypoints = [(p.y_m, p.z_m) for p in planar if p.command == CMD_NAV_WAYPOINT]
    assert waypoints == [pytest.approx((0.0, 1.0), abs=0.01), pytest.approx((1.0, 1.0), abs=0.01)]
    (land,) = [p for p in planar if p.command == CMD_NAV_LAND]
    assert land.y_m == pytest.approx(1.4, abs=0.01)  # set down where the demonstrator set it down
    assert mission.items[1].command == CMD_NAV_TAKEOFF and mission.items[1].z == pytest.approx(1.0)
    only_floor = subgoals_to_mission([pad], [0])
    assert [i.command for i in only_floor.items[1:]] == [CMD_NAV_TAKEOFF, CMD_NAV_LAND]


def test_float32_helpers() -> None:
    assert float32(0.15) != 0.15 and same_float32(0.15, float32(0.15))
    assert same_float32(math.nan, math.nan) and not same_float32(math.nan, 0.0)
    assert not same_float32(1.0, 1.0 + 1e-6)


def test_mission_differences_reports_fields_and_ignores_frame_int_variants() -> None:
    sent = subgoals_to_mission(SQUARE, [0, 1])
    got_items = list(sent.items)
    wp = got_items[2]
    got_items[2] = MissionItem(
        wp.seq,
        FRAME_GLOBAL_RELATIVE_ALT,
        wp.command,
        1,
        wp.autocontinue,
        float32(wp.param1),
        float32(wp.param2),
        wp.param3,
        wp.param4,
        wp.x,
        wp.y,
        float32(wp.z),
    )
    got_items[0] = MissionItem(0, FRAME_GLOBAL, CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 1, 2, 3.0)  # vehicle's home
    assert mission_differences(sent, Mission(tuple(got_items))) == []
    wp3 = got_items[3]
    got_items[3] = MissionItem(wp3.seq, wp3.frame, wp3.command, 0, 1, wp3.param1, 0.2, 0, 0, wp3.x + 1, wp3.y, wp3.z)
    diffs = mission_differences(sent, Mission(tuple(got_items)))
    assert len(diffs) == 2 and all(d.startswith("seq 3 (MAV_CMD_NAV_WAYPOINT)") for d in diffs)
    assert mission_differences(sent, Mission(tuple(got_items[:-1]))) == [f"item count {len(sent)} != {len(sent) - 1}"]
