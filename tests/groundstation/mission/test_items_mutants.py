"""What the mission model's branches and limits do, one test each, where a small bug in items.py would
otherwise go unnoticed: every option's limit on both sides, the floor rule at exactly ON_FLOOR_M, each end
action with and without waypoints, the planar report's special cases (null island, an attitude item with
nothing before it), and each field the read-back comparison and the stored-changes report look at."""

from __future__ import annotations

import dataclasses
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import (
    MIN_TAKEOFF_ALT_M,
    ON_FLOOR_M,
    EndAction,
    Mission,
    MissionOptions,
    PlanarItem,
    checked_visits,
    item_differences,
    mission_differences,
    mission_frame_item,
    mission_to_planar,
    position_item,
    stored_changes,
    subgoals_to_mission,
)
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, Home, deg_to_e7, e7_to_deg, east_to_lon_deg
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MissionItem,
    float32,
    home_item,
)

LAT_E7, LON_E7 = deg_to_e7(DEFAULT_HOME.lat_deg), deg_to_e7(DEFAULT_HOME.lon_deg)


def lon_e7(east_m: float, home: Home = DEFAULT_HOME) -> int:
    return deg_to_e7(east_to_lon_deg(east_m, home))


def wp(seq: int, x: int = LAT_E7, y: int = LON_E7, z: float = 1.0, **fields: float) -> MissionItem:
    item = MissionItem(seq, FRAME_GLOBAL_RELATIVE_ALT_INT, CMD_NAV_WAYPOINT, 0, 1, 1.0, 0.15, 0.0, 0.0, x, y, z)
    return dataclasses.replace(item, **fields)


# ---------------------------------------------------------------------------------------------- the model


def test_an_empty_mission_has_no_home():
    with pytest.raises(ValueError, match="^empty mission has no home item$"):
        _ = Mission(()).home
    assert len(Mission(())) == 0


def test_home_is_item_0_as_stored():
    mission = Mission((home_item(Home(12.5, -3.25, 7.0)),))
    assert mission.home == Home(12.5, -3.25, 7.0)


def test_a_seq_gap_is_named():
    with pytest.raises(ValueError, match="^mission item at index 1 has seq 2$"):
        Mission((home_item(DEFAULT_HOME), wp(2)))


def test_provenance_is_kept_but_not_compared():
    a = Mission((home_item(DEFAULT_HOME),), provenance={"how": "learned"})
    assert a == Mission((home_item(DEFAULT_HOME),)) and a.provenance == {"how": "learned"}
    assert isinstance(Mission([home_item(DEFAULT_HOME)]).items, tuple)


def test_end_action_values_are_the_file_words():
    assert [a.value for a in EndAction] == ["land", "hold", "rtl"]
    assert MissionOptions(end_action="hold").end_action is EndAction.HOLD  # type: ignore[arg-type]
    assert MissionOptions(end_action="land").end_action is EndAction.LAND  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- options


def test_the_defaults():
    o = MissionOptions()
    assert (o.takeoff_alt_m, o.hold_s, o.acceptance_radius_m, o.attitude_hold_s, o.cruise_speed_m_s) == (
        None,
        1.0,
        0.15,
        2.0,
        None,
    )
    assert o.attitude_threshold_rad == math.radians(20.0) and o.end_action is EndAction.LAND


@pytest.mark.parametrize(
    "field, value",
    [
        ("takeoff_alt_m", 1e-9),
        ("takeoff_alt_m", 500.0),
        ("hold_s", 0.0),
        ("acceptance_radius_m", 1e-9),
        ("attitude_threshold_rad", 0.0),
        ("attitude_threshold_rad", math.nextafter(math.pi, 0.0)),
        ("attitude_hold_s", 0.0),
        ("attitude_hold_s", 65535.0),
        ("cruise_speed_m_s", 1e-9),
    ],
)
def test_each_limit_is_kept_on_its_inside(field: str, value: float):
    assert getattr(MissionOptions(**{field: value}), field) == value


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("takeoff_alt_m", 0.0, "takeoff altitude must be > 0 m, got 0.0"),
        ("takeoff_alt_m", -1.0, "takeoff altitude must be > 0 m, got -1.0"),
        ("takeoff_alt_m", math.inf, "takeoff altitude must be > 0 m, got inf"),
        ("takeoff_alt_m", math.nan, "takeoff altitude must be > 0 m, got nan"),
        ("hold_s", -1e-9, "hold time must be >= 0 s, got -1e-09"),
        ("hold_s", math.inf, "hold time must be >= 0 s, got inf"),
        ("acceptance_radius_m", 0.0, "acceptance radius must be > 0 m, got 0.0"),
        ("acceptance_radius_m", math.inf, "acceptance radius must be > 0 m, got inf"),
        ("attitude_threshold_rad", -1e-9, "attitude threshold must be in [0, pi) rad, got -1e-09"),
        ("attitude_threshold_rad", math.pi, f"attitude threshold must be in [0, pi) rad, got {math.pi}"),
        ("attitude_threshold_rad", math.nan, "attitude threshold must be in [0, pi) rad, got nan"),
        ("attitude_hold_s", -1e-9, "attitude hold must be in [0, 65535] s, got -1e-09"),
        ("attitude_hold_s", 65535.001, "attitude hold must be in [0, 65535] s, got 65535.001"),
        ("attitude_hold_s", math.inf, "attitude hold must be in [0, 65535] s, got inf"),
        ("cruise_speed_m_s", 0.0, "cruise speed must be > 0 m/s, got 0.0"),
        ("cruise_speed_m_s", math.inf, "cruise speed must be > 0 m/s, got inf"),
    ],
)
def test_each_limit_is_refused_just_outside_with_its_message(field: str, value: float, message: str):
    with pytest.raises(ValueError) as info:
        MissionOptions(**{field: value})
    assert str(info.value) == message


# ---------------------------------------------------------------------------------------------- building


def test_item_builders_fill_every_field():
    assert position_item(CMD_NAV_LAND, (1, 2, 3, 4), 5, 6, 7) == MissionItem(
        0, FRAME_GLOBAL_RELATIVE_ALT_INT, CMD_NAV_LAND, 0, 1, 1.0, 2.0, 3.0, 4.0, 5, 6, 7.0
    )
    assert mission_frame_item(CMD_DO_CHANGE_SPEED, (1, 2, 3, 4)) == MissionItem(
        0, FRAME_MISSION, CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 2.0, 3.0, 4.0, 0, 0, 0.0
    )


def test_visits_are_checked_against_both_ends_and_home_is_put_on_the_wire_grid():
    with pytest.raises(ValueError, match="^no subgoal visits to turn into a mission \\(empty sequence\\)$"):
        checked_visits([], 2, DEFAULT_HOME)
    with pytest.raises(ValueError, match="^sequence refers to subgoal -1, but there are 2 subgoals$"):
        checked_visits([0, -1], 2, DEFAULT_HOME)
    with pytest.raises(ValueError, match="^sequence refers to subgoal 2, but there are 2 subgoals$"):
        checked_visits([2], 2, DEFAULT_HOME)
    home = checked_visits([0, 1], 2, Home(10.123456789, 20.987654321, 3.5))
    assert home == Home(e7_to_deg(101234568), e7_to_deg(209876543), 3.5)


def test_every_item_after_home_lies_on_home_latitude_and_takes_off_at_home():
    home = Home(-33.5, 151.25, 20.0)
    goals = [Subgoal(2.0, 1.5, 0.0, 0.2), Subgoal(-3.0, 2.5, 0.0, 0.2)]
    mission = subgoals_to_mission(goals, [0, 1], home, MissionOptions(end_action=EndAction.HOLD))
    located = [i for i in mission.items[1:] if i.has_location]
    assert [i.x for i in located] == [deg_to_e7(-33.5)] * 4
    takeoff = mission.items[1]
    assert (takeoff.command, takeoff.y, takeoff.z, takeoff.params) == (
        CMD_NAV_TAKEOFF,
        deg_to_e7(151.25),
        1.5,
        (0.0, 0.0, 0.0, 0.0),
    )
    assert [i.y for i in located[1:3]] == [lon_e7(2.0, home), lon_e7(-3.0, home)]
    assert [i.params for i in located[1:3]] == [(1.0, 0.15, 0.0, 0.0)] * 2
    assert all((i.current, i.autocontinue) == (0, 1) for i in mission.items[1:])


def test_a_visit_exactly_at_the_floor_height_is_a_waypoint_just_below_it_is_not():
    at, below = Subgoal(1.0, ON_FLOOR_M, 0.0, 0.2), Subgoal(2.0, math.nextafter(ON_FLOOR_M, 0.0), 0.0, 0.2)
    high = Subgoal(0.5, 1.0, 0.0, 0.2)
    mission = subgoals_to_mission([at, below, high], [0, 1, 2, 0])
    waypoints = [i for i in mission.items[2:] if i.command == CMD_NAV_WAYPOINT]
    assert [(i.y, i.z) for i in waypoints] == [(lon_e7(1.0), ON_FLOOR_M), (lon_e7(0.5), 1.0), (lon_e7(1.0), ON_FLOOR_M)]
    assert mission.items[-1].y == lon_e7(1.0)  # the last visit is at the floor height, no set-down: land below it


def test_a_single_visit_on_the_floor_is_no_set_down_and_the_takeoff_is_the_minimum():
    pad = Subgoal(3.0, 0.05, 0.0, 0.2)
    mission = subgoals_to_mission([pad], [0])
    assert [i.command for i in mission.items] == [CMD_NAV_WAYPOINT, CMD_NAV_TAKEOFF, CMD_NAV_LAND]
    assert mission.items[1].z == MIN_TAKEOFF_ALT_M
    assert mission.items[2].y == LON_E7  # no waypoint flown: lands where it took off


def test_the_set_down_moves_the_landing_but_a_hold_stays_at_the_last_waypoint():
    goals = [Subgoal(1.0, 2.0, 0.0, 0.2), Subgoal(4.0, 0.0, 0.0, 0.2)]
    land = subgoals_to_mission(goals, [0, 1])
    assert [i.command for i in land.items[1:]] == [CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, CMD_NAV_LAND]
    assert (land.items[-1].y, land.items[-1].z, land.items[-1].params) == (lon_e7(4.0), 0.0, (0.0,) * 4)
    hold = subgoals_to_mission(goals, [0, 1], options=MissionOptions(end_action=EndAction.HOLD))
    last = hold.items[-1]
    assert (last.command, last.y, last.z, last.params) == (CMD_NAV_LOITER_UNLIM, lon_e7(1.0), 2.0, (0.0,) * 4)


def test_a_hold_without_any_waypoint_holds_over_home_at_the_takeoff_altitude():
    mission = subgoals_to_mission(
        [Subgoal(2.0, 0.0, 0.0, 0.2)], [0], options=MissionOptions(end_action="hold", takeoff_alt_m=2.5)
    )  # type: ignore[arg-type]
    last = mission.items[-1]
    assert (last.command, last.x, last.y, last.z) == (CMD_NAV_LOITER_UNLIM, LAT_E7, LON_E7, 2.5)


def test_rtl_is_a_mission_frame_item_with_zero_params():
    mission = subgoals_to_mission([Subgoal(1.0, 1.0, 0.0, 0.2)], [0], options=MissionOptions(end_action="rtl"))  # type: ignore[arg-type]
    assert mission.items[-1] == MissionItem(
        len(mission) - 1, FRAME_MISSION, CMD_NAV_RETURN_TO_LAUNCH, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0
    )


def test_the_speed_item_and_options_reach_the_items():
    options = MissionOptions(cruise_speed_m_s=2.5, hold_s=0.0, acceptance_radius_m=0.4, takeoff_alt_m=1.25)
    mission = subgoals_to_mission([Subgoal(1.0, 1.0, 0.0, 0.2)], [0], options=options)
    assert mission.items[2] == MissionItem(2, FRAME_MISSION, CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 2.5, -1.0, 0.0, 0, 0, 0.0)
    assert mission.items[1].z == 1.25
    assert mission.items[3].params == (0.0, 0.4, 0.0, 0.0)


def test_a_roll_just_above_the_threshold_gets_an_attitude_item_with_its_degrees():
    threshold = math.radians(20.0)
    tilted = Subgoal(1.0, 1.0, math.nextafter(threshold, 1.0), 0.2)
    mission = subgoals_to_mission([tilted], [0])
    attitude = mission.items[3]
    assert (attitude.command, attitude.frame, attitude.param1) == (CMD_NAV_ATTITUDE_TIME, FRAME_MISSION, 2.0)
    assert attitude.param2 == pytest.approx(20.0, abs=1e-9) and attitude.param2 > 0
    assert attitude.params[2:] == (0.0, 0.0) and (attitude.x, attitude.y, attitude.z) == (0, 0, 0.0)
    level = subgoals_to_mission([tilted], [0], options=MissionOptions(attitude_threshold_rad=0.5))
    assert CMD_NAV_ATTITUDE_TIME not in [i.command for i in level.items]


# ---------------------------------------------------------------------------------------------- planar report


def test_the_planar_report_of_a_learned_mission_item_by_item():
    goals = [Subgoal(1.0, 2.0, math.pi, 0.2), Subgoal(-1.0, 1.0, 0.0, 0.2)]
    mission = subgoals_to_mission(goals, [0, 1], options=MissionOptions(cruise_speed_m_s=1.0))
    planar = mission_to_planar(mission)
    assert [(p.seq, p.command) for p in planar] == [
        (1, CMD_NAV_TAKEOFF),
        (3, CMD_NAV_WAYPOINT),
        (5, CMD_NAV_WAYPOINT),
        (6, CMD_NAV_LAND),
    ]
    assert [p.roll_rad for p in planar] == [None, pytest.approx(math.pi), None, None]
    assert [p.z_m for p in planar] == [2.0, 2.0, 1.0, 0.0]
    assert [p.y_m for p in planar] == pytest.approx([0.0, 1.0, -1.0, -1.0], abs=0.01)
    assert all(abs(p.north_m) < 0.006 for p in planar)
    assert isinstance(planar[0], PlanarItem)


def test_an_attitude_item_with_no_waypoint_before_it_and_a_second_one_are_not_rolls():
    attitude = MissionItem(0, FRAME_MISSION, CMD_NAV_ATTITUDE_TIME, 0, 1, 2.0, 90.0, 0, 0, 0, 0, 0.0)
    items = [home_item(DEFAULT_HOME), attitude, wp(0), attitude, dataclasses.replace(attitude, param2=-45.0)]
    planar = mission_to_planar(Mission.from_items(items))
    assert [(p.seq, p.roll_rad) for p in planar] == [(2, pytest.approx(math.pi / 2))]


def test_the_report_in_another_home_frame_and_with_amsl_items():
    north = Home(DEFAULT_HOME.lat_deg + 1e-4, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m - 2.0)
    amsl = dataclasses.replace(wp(0, z=DEFAULT_HOME.alt_m + 1.0), frame=FRAME_GLOBAL_INT)
    mission = Mission.from_items([home_item(DEFAULT_HOME), wp(0), amsl])
    (rel, absolute) = mission_to_planar(mission, north)
    assert rel.north_m == pytest.approx(-11.1, abs=0.1)  # 1e-4 degrees of latitude south of that home
    assert (rel.z_m, absolute.z_m) == (1.0, pytest.approx(3.0))
    (own_rel, own_abs) = mission_to_planar(mission)
    assert own_rel.north_m == 0.0 and own_abs.z_m == pytest.approx(1.0)


def test_a_located_item_at_zero_zero_is_here_unless_home_is_at_null_island():
    here = wp(0, x=0, y=0, z=1.0)
    away = Mission.from_items([home_item(DEFAULT_HOME), here, wp(0)])
    assert [p.seq for p in mission_to_planar(away)] == [2]
    island = Home(0.0, 0.0, 0.0)
    at_island = Mission.from_items([home_item(island), here, wp(0, x=0, y=lon_e7(1.0, island))])
    report = mission_to_planar(at_island)
    assert [(p.seq, p.y_m, p.z_m) for p in report] == [(1, 0.0, 1.0), (2, pytest.approx(1.0, abs=0.01), 1.0)]
    off_island = Home(0.0, 1e-7, 0.0)  # one quantum east: 0/0 is not home any more
    near = Mission.from_items([home_item(off_island), here])
    assert mission_to_planar(near) == []
    lat_off = Mission.from_items([home_item(Home(1e-7, 0.0, 0.0)), here])
    assert mission_to_planar(lat_off) == []


def test_items_without_a_location_are_left_out():
    speed = mission_frame_item(CMD_DO_CHANGE_SPEED, (1, 2, -1, 0))
    located_frame_mission = dataclasses.replace(wp(0), frame=FRAME_MISSION)
    mission = Mission.from_items([home_item(DEFAULT_HOME), speed, located_frame_mission, wp(0)])
    assert [p.seq for p in mission_to_planar(mission)] == [3]


# ---------------------------------------------------------------------------------------------- read-back check


def test_a_different_command_is_the_only_difference_reported():
    a, b = wp(1), dataclasses.replace(wp(1, x=5), command=CMD_NAV_LAND)
    assert item_differences(a, b) == [f"command {CMD_NAV_WAYPOINT} != {CMD_NAV_LAND}"]


@pytest.mark.parametrize(
    "sent, got, same",
    [
        (FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_RELATIVE_ALT, True),
        (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT, True),
        (FRAME_GLOBAL_INT, FRAME_GLOBAL, True),
        (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, True),
        (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, False),
        (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, False),
        (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, FRAME_GLOBAL_RELATIVE_ALT, False),
    ],
)
def test_int_and_float_frames_of_one_kind_match_other_kinds_do_not(sent: int, got: int, same: bool):
    diffs = item_differences(wp(1, frame=sent), wp(1, frame=got))
    assert diffs == ([] if same else [f"frame {sent} != {got}"])


def test_the_frame_of_an_item_without_a_location_is_not_compared_on_either_side():
    speed = mission_frame_item(CMD_DO_CHANGE_SPEED, (1, 2, -1, 0))
    assert item_differences(speed, dataclasses.replace(speed, frame=FRAME_GLOBAL_RELATIVE_ALT_INT)) == []
    # a located command sent in MAV_FRAME_MISSION but given back in a global frame is a difference
    located = dataclasses.replace(wp(1), frame=FRAME_MISSION)
    assert item_differences(located, wp(1)) == [f"frame {FRAME_MISSION} != {FRAME_GLOBAL_RELATIVE_ALT_INT}"]
    assert item_differences(wp(1), located) == [f"frame {FRAME_GLOBAL_RELATIVE_ALT_INT} != {FRAME_MISSION}"]


def test_autocontinue_position_and_mission_type_are_each_compared():
    base = wp(1)
    assert item_differences(base, dataclasses.replace(base, autocontinue=0)) == ["autocontinue 1 != 0"]
    assert item_differences(base, dataclasses.replace(base, autocontinue=2)) == []  # any non-zero is on
    assert item_differences(base, dataclasses.replace(base, x=base.x + 1)) == [f"x {base.x} != {base.x + 1}"]
    assert item_differences(base, dataclasses.replace(base, y=base.y - 1)) == [f"y {base.y} != {base.y - 1}"]
    assert item_differences(base, dataclasses.replace(base, mission_type=1)) == ["mission_type 0 != 1"]
    assert item_differences(base, dataclasses.replace(base, current=1)) == []  # current is the vehicle's


@pytest.mark.parametrize("name", ["param1", "param2", "param3", "param4", "z"])
def test_each_param_and_the_altitude_are_compared_at_float32(name: str):
    base = wp(1, param3=0.3, param4=0.7, z=1.3)
    value = getattr(base, name)
    assert item_differences(base, dataclasses.replace(base, **{name: float32(value)})) == []
    other = value + 0.01
    assert item_differences(base, dataclasses.replace(base, **{name: other})) == [f"{name} {value!r} != {other!r}"]


def test_ardupilot_storage_accepts_what_it_keeps_and_refuses_anything_else():
    sent = wp(1, param1=1.7, param2=0.4, z=1.237)
    kept = dataclasses.replace(sent, param1=1.0, param2=0.0, z=float32(1.23))
    assert item_differences(sent, kept) != []
    assert item_differences(sent, kept, ardupilot=True) == []
    assert item_differences(sent, dataclasses.replace(kept, param1=2.0), ardupilot=True) == ["param1 1.7 != 2.0"]
    radius = dataclasses.replace(sent, param2=3.6)
    plane = dataclasses.replace(kept, param1=0.0, param2=3.0)  # Plane keeps the radius (whole metres), no hold
    assert item_differences(radius, plane, ardupilot=True, fixed_wing=True) == []
    assert item_differences(radius, plane, ardupilot=True) == ["param1 1.7 != 0.0", "param2 3.6 != 3.0"]
    assert item_differences(radius, kept, ardupilot=True, fixed_wing=True) == ["param1 1.7 != 1.0", "param2 3.6 != 0.0"]


def test_a_read_back_altitude_within_the_centimetre_tolerance_matches_just_outside_not():
    sent = wp(1, param1=1.0, param2=0.0, z=1.25)  # whole centimetres already: stored as 1.25
    for z, same in ((1.25009, True), (1.24991, True), (1.2502, False), (1.2498, False), (math.nan, False)):
        diffs = item_differences(sent, dataclasses.replace(sent, z=z), ardupilot=True)
        assert diffs == ([] if same else [f"z 1.25 != {z!r}"])
    ground = wp(1, param1=1.0, param2=0.0, z=0.0)  # stored as 0.0: the tolerance itself is exactly representable
    for z in (1e-4, -1e-4):
        assert item_differences(ground, dataclasses.replace(ground, z=z), ardupilot=True) == []  # inclusive
    assert item_differences(ground, dataclasses.replace(ground, z=1.0001e-4), ardupilot=True) != []
    nan_sent = dataclasses.replace(sent, z=math.nan)
    assert item_differences(nan_sent, nan_sent, ardupilot=True) == []
    assert item_differences(nan_sent, sent, ardupilot=True) == ["z nan != 1.25"]


def test_a_command_the_storage_model_does_not_cover_compares_only_its_altitude():
    servo = MissionItem(
        1, FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_PAYLOAD_PLACE, 0, 1, 3, 4, 5, 6, 1, 2, 2.0
    )
    changed = dataclasses.replace(servo, param1=0.0, param2=0.0, param3=0.0, param4=0.0)
    assert item_differences(servo, changed, ardupilot=True) == []
    assert len(item_differences(servo, changed)) == 4
    assert item_differences(servo, dataclasses.replace(changed, z=2.5), ardupilot=True) == ["z 2.0 != 2.5"]


def test_mission_differences_start_at_from_seq_and_name_each_item():
    sent = Mission.from_items([home_item(DEFAULT_HOME), wp(0), wp(0, z=2.0)])
    got = Mission.from_items([home_item(Home(1.0, 2.0, 3.0)), wp(0, z=1.5), wp(0, z=2.5)])
    assert mission_differences(sent, got) == [
        "seq 1 (MAV_CMD_NAV_WAYPOINT): z 1.0 != 1.5",
        "seq 2 (MAV_CMD_NAV_WAYPOINT): z 2.0 != 2.5",
    ]
    assert mission_differences(sent, got, from_seq=2) == ["seq 2 (MAV_CMD_NAV_WAYPOINT): z 2.0 != 2.5"]
    assert len(mission_differences(sent, got, from_seq=0)) == 5  # home's x, y and z as well
    assert mission_differences(sent, sent, from_seq=0) == []


def test_stored_changes_name_each_changed_field_and_skip_other_commands():
    sent = Mission.from_items(
        [home_item(DEFAULT_HOME), wp(0, param1=0.5, param2=0.15), wp(0, param3=0.25, z=1.234), wp(0, z=3.0)]
    )
    land = dataclasses.replace(wp(3, z=0.0), command=CMD_NAV_LAND)
    got = Mission((home_item(Home(1.0, 2.0, 3.0)), wp(1, param1=0.0, param2=0.0), wp(2, param3=0.0, z=1.23), land))
    assert stored_changes(sent, got) == [
        "seq 1 (MAV_CMD_NAV_WAYPOINT): param1 0.5 -> 0, param2 0.15 -> 0",
        "seq 2 (MAV_CMD_NAV_WAYPOINT): param3 0.25 -> 0, z 1.234 -> 1.23",
    ]
    assert stored_changes(sent, got, from_seq=2) == ["seq 2 (MAV_CMD_NAV_WAYPOINT): param3 0.25 -> 0, z 1.234 -> 1.23"]
    assert stored_changes(sent, sent) == []
    f32 = Mission((sent.items[0], wp(1, param1=float32(0.5), param2=float32(0.15))))
    assert stored_changes(Mission(sent.items[:2]), f32) == []  # float32 rounding is no change
    assert stored_changes(sent, got, from_seq=0)[0].startswith("seq 0 (MAV_CMD_NAV_WAYPOINT): z ")


def test_by_default_the_comparison_is_exact_and_the_storage_model_a_copters():
    sent = Mission.from_items([home_item(DEFAULT_HOME), wp(0, param1=1.7)])
    copter_kept = Mission.from_items([home_item(DEFAULT_HOME), wp(0, param1=1.0, param2=0.0)])
    assert mission_differences(sent, copter_kept) == [
        "seq 1 (MAV_CMD_NAV_WAYPOINT): param1 1.7 != 1.0",
        "seq 1 (MAV_CMD_NAV_WAYPOINT): param2 0.15 != 0.0",
    ]
    assert mission_differences(sent, copter_kept, ardupilot=True) == []  # a Copter unless told otherwise
    assert mission_differences(sent, copter_kept, ardupilot=True, fixed_wing=True) == [
        "seq 1 (MAV_CMD_NAV_WAYPOINT): param1 1.7 != 1.0"
    ]


@pytest.mark.parametrize(
    "value, field",
    [
        (Mission((home_item(DEFAULT_HOME),)), "items"),
        (MissionOptions(), "hold_s"),
        (PlanarItem(1, CMD_NAV_WAYPOINT, 0.0, 1.0, 0.0, None), "z_m"),
    ],
)
def test_the_models_are_values_that_cannot_be_changed(value: object, field: str):
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(value, field, 0)
    assert hash(value) == hash(dataclasses.replace(value))


def test_the_centimetre_tolerance_is_for_the_altitude_only():
    speed = mission_frame_item(CMD_DO_CHANGE_SPEED, (1, 1.5, -1, 0))
    close = dataclasses.replace(speed, param2=1.50005)  # within 1e-4 of the speed, but not at float32
    assert item_differences(speed, close, ardupilot=True) == ["param2 1.5 != 1.50005"]
    waypoint = wp(1, param1=1.0, param2=0.0, param3=0.0)
    near = dataclasses.replace(waypoint, param1=1.00005)
    assert item_differences(waypoint, near, ardupilot=True) == ["param1 1.0 != 1.00005"]


def test_stored_changes_compare_as_far_as_both_missions_go():
    sent = Mission.from_items([home_item(DEFAULT_HOME), wp(0, param1=0.5), wp(0, param1=0.5)])
    got = Mission.from_items([home_item(DEFAULT_HOME), wp(0, param1=0.0)])
    assert stored_changes(sent, got) == ["seq 1 (MAV_CMD_NAV_WAYPOINT): param1 0.5 -> 0"]
    assert stored_changes(got, sent) == ["seq 1 (MAV_CMD_NAV_WAYPOINT): param1 0 -> 0.5"]
