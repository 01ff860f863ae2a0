"""Lat = lon = 0 on a located item means "where the vehicle is" (ArduPilot), so it is not fenced, except when
home itself is at 0/0, where it is the place: one 1e-7 degree quantum from null island, either way, is enough
for 0/0 to mean "here" again."""

from __future__ import annotations

import dataclasses
import math

import pytest

from groundstation.mission.items import Mission
from groundstation.mission.validate import ArenaLimits, MissionRejected, mission_problems, validate_mission
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.mission_item import CMD_NAV_ATTITUDE_TIME, MissionItem, home_item

WP, TAKEOFF = 16, 22
TINY = ArenaLimits(fence_radius_m=0.001)  # 1 mm: 1e-7 degree (about 1.1 cm) is outside it


def at_zero_zero(home: Home) -> Mission:
    return Mission.from_items(
        [
            home_item(home),
            MissionItem(0, 3, TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, 2.0),
            MissionItem(0, 3, WP, 0, 1, 0, 0, 0, math.nan, 0, 0, 2.0),
        ]
    )


@pytest.mark.parametrize("home", [Home(1e-7, 0.0, 0.0), Home(0.0, 1e-7, 0.0), Home(-1e-7, 0.0, 0.0)])
def test_zero_zero_near_null_island_is_here_and_not_fenced(home: Home):
    assert mission_problems(at_zero_zero(home), TINY, home=home) == []


def test_zero_zero_with_home_at_null_island_is_the_place_and_is_fenced():
    home = Home(0.0, 0.0, 0.0)
    assert mission_problems(at_zero_zero(home), TINY, home=home) == []  # 0 m from home: inside
    items = list(at_zero_zero(home).items)
    items[2] = MissionItem(2, 3, WP, 0, 1, 0, 0, 0, math.nan, 1, 0, 2.0)  # one quantum north of home
    problems = mission_problems(Mission(tuple(items)), TINY, home=home)
    assert [p.split(":")[0] for p in problems] == ["item 2 (MAV_CMD_NAV_WAYPOINT)"]
    assert "outside the fence radius 0.001 m (FENCE_RADIUS)" in problems[0]


def test_any_one_px4_geofence_parameter_makes_it_a_px4_fence():
    radius_only = ArenaLimits.from_params({"GF_MAX_HOR_DIST": 30.0})
    assert (radius_only.fence_radius_m, radius_only.alt_max_m, radius_only.radius_param) == (
        30.0,
        None,
        "GF_MAX_HOR_DIST",
    )
    alt_only = ArenaLimits.from_params({"GF_MAX_VER_DIST": 8.0})
    assert (alt_only.fence_radius_m, alt_only.alt_max_m, alt_only.alt_max_param) == (None, 8.0, "GF_MAX_VER_DIST")
    action_only = ArenaLimits.from_params({"GF_ACTION": 1.0}, ArenaLimits(fence_radius_m=5.0, alt_max_m=3.0))
    assert (action_only.fence_radius_m, action_only.alt_max_m) == (None, None)  # no distance given: no limit


def test_the_ceiling_must_be_above_the_floor_not_on_it():
    with pytest.raises(ValueError, match="^alt_max_m 2.0 must exceed alt_min_m 2.0$"):
        ArenaLimits(alt_max_m=2.0, alt_min_m=2.0)
    assert ArenaLimits(alt_max_m=2.0, alt_min_m=1.999).alt_max_m == 2.0


def test_the_limits_are_an_immutable_value():
    limits = ArenaLimits(fence_radius_m=5.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        limits.fence_radius_m = 1.0  # type: ignore[misc]
    assert hash(limits) == hash(ArenaLimits(fence_radius_m=5.0))


HOME_HERE = Home(47.0, 8.0, 500.0)


def with_item(item: MissionItem) -> Mission:
    takeoff = MissionItem(0, 3, TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, 2.0)
    wp = MissionItem(0, 3, WP, 0, 1, 0, 0, 0, math.nan, 470000000, 80000000, 2.0)
    return Mission.from_items([home_item(HOME_HERE), takeoff, wp, item])


@pytest.mark.parametrize("x, y", [(-900_000_000, -1_800_000_000), (900_000_000, 1_800_000_000)])
def test_the_poles_and_the_antimeridian_are_in_range(x: int, y: int):
    far = MissionItem(0, 3, WP, 0, 1, 0, 0, 0, math.nan, x, y, 2.0)
    assert not [p for p in mission_problems(with_item(far), ArenaLimits(), home=HOME_HERE) if "out of range" in p]
    step = 1 if x > 0 else -1
    for bx, by in ((x + step, y), (x, y + step)):
        beyond = MissionItem(0, 3, WP, 0, 1, 0, 0, 0, math.nan, bx, by, 2.0)
        problems = mission_problems(with_item(beyond), ArenaLimits(), home=HOME_HERE)
        assert f"item 3 (MAV_CMD_NAV_WAYPOINT): lat/lon {bx}, {by} (1e-7 deg) out of range" in problems


@pytest.mark.parametrize("roll, ok", [(180.0, True), (-180.0, True), (180.5, False), (-180.001, False)])
def test_an_attitude_roll_of_exactly_180_degrees_is_kept(roll: float, ok: bool):
    attitude = MissionItem(0, 2, CMD_NAV_ATTITUDE_TIME, 0, 1, 2.0, roll, 0, 0, 0, 0, 0.0)
    problems = mission_problems(with_item(attitude), ArenaLimits(), home=HOME_HERE)
    assert problems == ([] if ok else [f"item 3 (MAV_CMD_NAV_ATTITUDE_TIME): roll {roll} deg outside [-180, 180]"])


def test_a_jump_to_the_first_item_after_home_is_kept():
    jump = MissionItem(0, 2, 177, 0, 1, 1.0, -1.0, 0, 0, 0, 0, 0.0)
    assert mission_problems(with_item(jump), ArenaLimits(), home=HOME_HERE) == []
    to_home = MissionItem(0, 2, 177, 0, 1, 0.0, -1.0, 0, 0, 0, 0, 0.0)
    assert mission_problems(with_item(to_home), ArenaLimits(), home=HOME_HERE) != []


@pytest.mark.parametrize("speed, ok", [(0.0, False), (1e-9, True), (-1.0, True), (-2.0, True), (-3.0, False)])
def test_a_speed_change_is_positive_or_minus_one_or_two(speed: float, ok: bool):
    change = MissionItem(0, 2, 178, 0, 1, 1.0, speed, -1.0, 0, 0, 0, 0.0)
    problems = mission_problems(with_item(change), ArenaLimits(), home=HOME_HERE)
    assert problems == ([] if ok else [f"item 3 (MAV_CMD_DO_CHANGE_SPEED): speed {speed} m/s must be > 0 (or -1/-2)"])


def test_a_px4_distance_under_a_metre_is_a_limit():
    small = ArenaLimits.from_params({"GF_ACTION": 1.0, "GF_MAX_HOR_DIST": 0.5, "GF_MAX_VER_DIST": 0.5})
    assert (small.fence_radius_m, small.alt_max_m) == (0.5, 0.5)


def test_a_rejection_names_every_reason_in_one_line():
    bad = MissionItem(0, 2, 178, 0, 1, 1.0, 0.0, -1.0, 0, 0, 0, 0.0)
    worse = MissionItem(0, 2, 178, 0, 1, 1.0, -3.0, -1.0, 0, 0, 0, 0.0)
    m = Mission.from_items([*with_item(bad).items, worse])
    with pytest.raises(MissionRejected) as info:
        validate_mission(m, ArenaLimits(), home=HOME_HERE)
    assert str(info.value) == (
        "mission rejected: item 3 (MAV_CMD_DO_CHANGE_SPEED): speed 0.0 m/s must be > 0 (or -1/-2); "
        "item 4 (MAV_CMD_DO_CHANGE_SPEED): speed -3.0 m/s must be > 0 (or -1/-2)"
    )
    assert len(info.value.reasons) == 2


def test_float32s_largest_value_fits_the_next_double_does_not():
    biggest = 3.4028234663852886e38
    fits = MissionItem(0, 3, WP, 0, 1, 0, 0, biggest, math.nan, 470000000, 80000000, 2.0)
    assert mission_problems(with_item(fits), ArenaLimits(), home=HOME_HERE) == []
    over = MissionItem(0, 3, WP, 0, 1, 0, 0, math.nextafter(biggest, math.inf), math.nan, 470000000, 80000000, 2.0)
    (problem,) = mission_problems(with_item(over), ArenaLimits(), home=HOME_HERE)
    assert problem.startswith("item 3 (MAV_CMD_NAV_WAYPOINT): params and altitude must fit a float32")
