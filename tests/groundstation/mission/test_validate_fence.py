"""Fence checks as ArduPilot (and PX4) apply them: FENCE_ENABLE and every FENCE_TYPE bit, PX4's GF_* parameters,
the user's --fence-radius / --fence-alt-max as a cap, only navigation items fenced, polygons and circles,
limits exactly on the boundary; a refusal names the item, the limit and the parameter."""

from __future__ import annotations

import math

import pytest

from groundstation.mission.items import Mission
from groundstation.mission.validate import ArenaLimits, MissionRejected, mission_problems, validate_mission
from vehicle_sim.protocol.geodesy import Home, deg_to_e7, global_from_offsets, horizontal_distance_m
from vehicle_sim.protocol.geofence import Circle, Fence, Polygon
from vehicle_sim.protocol.mission_item import MissionItem, home_item

HOME = Home(47.0, 8.0, 500.0)
WP, TAKEOFF, LAND, ROI, LOITER_TURNS, SPLINE = 16, 22, 21, 201, 18, 82


def _at(north_m: float, east_m: float) -> tuple[int, int]:
    lat, lon = global_from_offsets(north_m, east_m, HOME)
    return deg_to_e7(float(lat)), deg_to_e7(float(lon))


def mission(*items: tuple[int, float, float, float]) -> Mission:
    """Home, take-off to 10 m, then (command, north m, east m, alt m) items in frame 3."""
    out = [home_item(HOME), MissionItem(0, 3, TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, 10.0)]
    for command, n, e, alt in items:
        out.append(MissionItem(0, 3, command, 0, 1, 0, 0, 0, math.nan, *_at(n, e), alt))
    return Mission.from_items(out)


def dist(m: Mission, seq: int) -> float:
    return horizontal_distance_m(m.items[seq].lat_deg, m.items[seq].lon_deg, HOME)


FAR = mission((WP, 400.0, 0.0, 20.0))
HIGH = mission((WP, 10.0, 0.0, 150.0))
STOCK = {"FENCE_ENABLE": 0, "FENCE_TYPE": 7, "FENCE_RADIUS": 300, "FENCE_ALT_MAX": 100}
"""A stock ArduCopter: the fence off, FENCE_RADIUS 300 m."""


def test_a_stock_arducopter_with_the_fence_off_refuses_nothing():
    limits = ArenaLimits.from_params(STOCK, ArenaLimits(fence_radius_m=10.0, alt_max_m=6.0))
    assert (limits.fence_radius_m, limits.alt_max_m) == (None, None)
    assert mission_problems(FAR, limits, home=HOME) == [] and mission_problems(HIGH, limits, home=HOME) == []


@pytest.mark.parametrize("fence_type", range(16))
def test_every_fence_type_checks_exactly_its_bits(fence_type: int):
    params = {**STOCK, "FENCE_ENABLE": 1, "FENCE_TYPE": fence_type, "FENCE_ALT_MIN": 5.0}
    limits = ArenaLimits.from_params(params).with_zones(Fence(circles=(Circle(47.0, 8.0, 50.0, True),)))
    low = mission((WP, 10.0, 0.0, 2.0))
    zone = mission((WP, 100.0, 0.0, 20.0))  # inside 300 m, outside the 50 m inclusion circle
    assert bool(mission_problems(HIGH, limits, home=HOME)) == bool(fence_type & 1)
    assert bool(mission_problems(FAR, limits, home=HOME)) == bool(fence_type & (2 | 4))
    assert bool(mission_problems(zone, limits, home=HOME)) == bool(fence_type & 4)
    assert bool(mission_problems(low, limits, home=HOME)) == bool(fence_type & 8)


def test_a_refusal_names_the_item_the_limit_and_the_parameter():
    limits = ArenaLimits.from_params({**STOCK, "FENCE_ENABLE": 1})
    (problem,) = mission_problems(FAR, limits, home=HOME)
    assert problem.startswith("item 2 (MAV_CMD_NAV_WAYPOINT): ")
    assert problem.endswith("outside the fence radius 300.000 m (FENCE_RADIUS)")
    (problem,) = mission_problems(HIGH, limits, home=HOME)
    assert (
        problem == "item 2 (MAV_CMD_NAV_WAYPOINT): altitude 150.000 m above the fence ceiling 100.000 m (FENCE_ALT_MAX)"
    )
    with pytest.raises(MissionRejected, match=r"^mission rejected: item 2 .*\(FENCE_RADIUS\)$"):
        validate_mission(FAR, limits, home=HOME)


def test_limits_exactly_on_the_boundary_are_inside():
    m = mission((WP, 123.4, 56.7, 40.0))
    d = dist(m, 2)
    on = ArenaLimits(fence_radius_m=d, alt_max_m=40.0)
    assert mission_problems(m, on, home=HOME) == []
    just_inside = ArenaLimits(fence_radius_m=math.nextafter(d, 0.0), alt_max_m=math.nextafter(40.0, 0.0))
    assert len(mission_problems(m, just_inside, home=HOME)) == 2
    floor = ArenaLimits(fence_alt_min_m=40.0)
    assert mission_problems(m, floor, home=HOME) == []
    assert len(mission_problems(m, ArenaLimits(fence_alt_min_m=math.nextafter(40.0, 99.0)), home=HOME)) == 1


def test_only_items_the_vehicle_flies_to_are_fenced():
    limits = ArenaLimits(fence_radius_m=50.0, alt_max_m=30.0)
    looked_at = mission((WP, 10.0, 0.0, 20.0), (ROI, 900.0, 0.0, 200.0))  # a place to look at, far away
    assert mission_problems(looked_at, limits, home=HOME) == []
    for command in (LOITER_TURNS, SPLINE, LAND):
        assert mission_problems(mission((command, 900.0, 0.0, 20.0)), limits, home=HOME), command


def test_the_minimum_altitude_fence_lets_takeoff_and_landing_through():
    limits = ArenaLimits.from_params({**STOCK, "FENCE_ENABLE": 1, "FENCE_TYPE": 8, "FENCE_ALT_MIN": 12.0})
    assert limits.fence_alt_min_m == 12.0
    m = mission((WP, 10.0, 0.0, 20.0), (LAND, 10.0, 0.0, 0.0))  # take-off to 10 m: below 12, exempt
    assert mission_problems(m, limits, home=HOME) == []
    (problem,) = mission_problems(mission((WP, 10.0, 0.0, 11.0)), limits, home=HOME)
    assert "below the minimum-altitude fence 12.000 m (FENCE_ALT_MIN" in problem


def _polygon(inclusion: bool, *ne: tuple[float, float]) -> Polygon:
    return Polygon(tuple((float(a), float(b)) for a, b in (global_from_offsets(n, e, HOME) for n, e in ne)), inclusion)


def test_polygons_inclusion_and_exclusion():
    square = _polygon(True, (0, 0), (100, 0), (100, 100), (0, 100))
    hole = _polygon(False, (30, 30), (60, 30), (60, 60))
    limits = ArenaLimits().with_zones(Fence((square, hole)))
    assert mission_problems(mission((WP, 20.0, 80.0, 10.0)), limits, home=HOME) == []
    (problem,) = mission_problems(mission((WP, 150.0, 30.0, 10.0)), limits, home=HOME)
    assert problem.endswith("outside the geofence's inclusion polygon 1 (the plan's geoFence; FENCE_TYPE bit 4)")
    (problem,) = mission_problems(mission((WP, 50.0, 40.0, 10.0)), limits, home=HOME)
    assert "exclusion polygon 2" in problem


def test_px4_geofence_parameters():
    assert ArenaLimits.from_params({"GF_ACTION": 0, "GF_MAX_HOR_DIST": 50}).fence_radius_m is None
    limits = ArenaLimits.from_params({"GF_ACTION": 2, "GF_MAX_HOR_DIST": 300, "GF_MAX_VER_DIST": 0})
    assert (limits.fence_radius_m, limits.alt_max_m) == (300.0, None)  # 0: no vertical limit
    assert mission_problems(FAR, limits, home=HOME)[0].endswith("(GF_MAX_HOR_DIST)")
    assert mission_problems(HIGH, limits, home=HOME) == []


def test_the_users_limits_cap_the_vehicles_and_never_lift_them():
    vehicle = ArenaLimits.from_params({**STOCK, "FENCE_ENABLE": 1})
    tighter = vehicle.capped(radius_m=50.0, alt_max_m=500.0)
    assert (tighter.fence_radius_m, tighter.radius_param) == (50.0, "--fence-radius")
    assert (tighter.alt_max_m, tighter.alt_max_param) == (100.0, "FENCE_ALT_MAX")  # 500 does not lift 100
    off = ArenaLimits.from_params(STOCK).capped(radius_m=50.0)
    assert mission_problems(FAR, off, home=HOME)[0].endswith("(--fence-radius)")


def test_a_limit_the_vehicle_reports_as_zero_is_the_fallback():
    fallback = ArenaLimits(fence_radius_m=10.0, alt_max_m=6.0)
    limits = ArenaLimits.from_params({"FENCE_RADIUS": 0.0, "FENCE_ALT_MAX": 0.5}, fallback)
    assert (limits.fence_radius_m, limits.alt_max_m) == (10.0, 0.5)  # an indoor 0.5 m ceiling is kept


def test_a_vehicle_reporting_only_fence_enable_is_known():
    fallback = ArenaLimits(fence_radius_m=10.0, alt_max_m=6.0)
    off = ArenaLimits.from_params({"FENCE_ENABLE": 0}, fallback)
    assert (off.fence_radius_m, off.alt_max_m, off.zones_enforced) == (None, None, False)
    on = ArenaLimits.from_params({"FENCE_ENABLE": 1}, fallback)  # no radius reported: the fallback's
    assert (on.fence_radius_m, on.alt_max_m) == (10.0, 6.0)
    assert ArenaLimits.from_params({}, fallback) == fallback


def test_a_cap_equal_to_the_vehicles_limit_keeps_the_vehicles_name():
    vehicle = ArenaLimits(fence_radius_m=50.0, alt_max_m=30.0)
    same = vehicle.capped(radius_m=50.0, alt_max_m=30.0)
    assert (same.radius_param, same.alt_max_param) == ("FENCE_RADIUS", "FENCE_ALT_MAX")
    lower = vehicle.capped(alt_max_m=math.nextafter(30.0, 0.0))
    assert lower.alt_max_param == "--fence-alt-max"
    assert ArenaLimits(alt_max_m=None).capped(alt_max_m=5.0).alt_max_m == 5.0


def test_px4_off_still_knows_the_plans_zones_and_names_its_parameters():
    zones = Fence(circles=(Circle(47.0, 8.0, 5.0, True),))
    off = ArenaLimits.from_params({"GF_ACTION": 0}, ArenaLimits(zones=zones, alt_min_m=0.5))
    assert (off.zones, off.zones_enforced, off.alt_min_m) == (zones, False, 0.5)
    on = ArenaLimits.from_params({"GF_MAX_VER_DIST": 20})
    assert (on.alt_max_m, on.alt_max_param, on.zones_enforced) == (20.0, "GF_MAX_VER_DIST", True)
    assert mission_problems(HIGH, on, home=HOME)[0].endswith("(GF_MAX_VER_DIST)")


def test_a_mission_frame_location_is_an_absolute_altitude():
    m = mission((WP, 10.0, 0.0, 20.0))
    items = list(m.items)
    it = items[2]
    items[2] = MissionItem(2, 2, WP, 0, 1, 0, 0, 0, math.nan, it.x, it.y, HOME.alt_m + 31.0)
    (problem,) = mission_problems(Mission(tuple(items)), ArenaLimits(alt_max_m=30.0), home=HOME)
    assert "altitude 31.000 m above the fence ceiling 30.000 m" in problem


def test_longitude_range_is_exact():
    m = mission((WP, 10.0, 0.0, 20.0))
    items = list(m.items)
    it = items[2]
    edge = MissionItem(2, 3, WP, 0, 1, 0, 0, 0, math.nan, it.x, 1_800_000_000, 20.0)
    past = MissionItem(2, 3, WP, 0, 1, 0, 0, 0, math.nan, it.x, 1_800_000_001, 20.0)
    assert not any("out of range" in p for p in mission_problems(Mission((*items[:2], edge)), ArenaLimits(), home=HOME))
    assert any("out of range" in p for p in mission_problems(Mission((*items[:2], past)), ArenaLimits(), home=HOME))


def _with(command: int, p1: float = 0.0, p2: float = 0.0, frame: int = 2, x: int = 0, y: int = 0, z: float = 0.0):
    base = list(mission((WP, 10.0, 0.0, 20.0)).items)
    return Mission((*base, MissionItem(3, frame, command, 0, 1, p1, p2, 0, 0, x, y, z)))


def test_parameter_limits_exactly_on_their_bounds():
    ok = ArenaLimits()
    assert mission_problems(_with(42703, 0.0, 0.0), ok, home=HOME) == []
    assert mission_problems(_with(42703, 65535.0, 180.0), ok, home=HOME) == []
    assert "hold time -0.001 s outside [0, 65535]" in mission_problems(_with(42703, -0.001), ok, home=HOME)[0]
    assert "hold time 65535.5 s outside" in mission_problems(_with(42703, 65535.5), ok, home=HOME)[0]
    assert mission_problems(_with(177, 2.0, -1.0), ok, home=HOME) == []  # repeat forever
    (problem,) = mission_problems(_with(177, 2.0, -2.0), ok, home=HOME)
    assert problem.endswith("is not a jump to another item 1..3, repeated -1 (forever) or more times")
    wp0 = list(mission((WP, 10.0, 0.0, 20.0)).items)
    radius0 = MissionItem(2, 3, WP, 0, 1, 0, 0.0, 0, math.nan, wp0[2].x, wp0[2].y, 20.0)
    assert mission_problems(Mission((*wp0[:2], radius0)), ok, home=HOME) == []  # acceptance radius 0: default
    negative = MissionItem(2, 3, WP, 0, 1, 0, -0.001, 0, math.nan, wp0[2].x, wp0[2].y, 20.0)
    assert (
        "acceptance radius -0.001 m must be >= 0" in mission_problems(Mission((*wp0[:2], negative)), ok, home=HOME)[0]
    )


def test_here_is_not_fenced_and_a_nan_altitude_is_named():
    tiny = ArenaLimits(fence_radius_m=1.0)
    here = _with(WP, frame=3, x=0, y=0, z=5.0)  # lat = lon = 0: where the vehicle is
    problems = mission_problems(here, tiny, home=HOME)
    assert [p for p in problems if p.startswith("item 3")] == []
    one = _with(WP, frame=3, x=1, y=0, z=5.0)  # 1e-7 deg from the equator: a real place, far away
    assert any(
        p.startswith("item 3") and "outside the fence radius" in p for p in mission_problems(one, tiny, home=HOME)
    )
    nan = _with(WP, frame=3, x=470000000, y=80000000, z=math.nan)
    assert "item 3 (MAV_CMD_NAV_WAYPOINT): altitude nan is not finite" in mission_problems(
        nan, ArenaLimits(), home=HOME
    )


@pytest.mark.parametrize("field", ["fence_radius_m", "alt_max_m"])
def test_a_limit_must_be_above_zero(field: str):
    with pytest.raises(ValueError, match=f"^{field} must be > 0, got 0.0$"):
        ArenaLimits(**{field: 0.0})
    assert getattr(ArenaLimits(**{field: 5e-324}), field) == 5e-324
