"""The vehicle's uploaded fence zones and rally points, enforced as ArduCopter does, in process with the real
planar plant; and the ArduPilot fence rules on the parameters (every FENCE_TYPE bit, FENCE_ACTION, the margin)."""

from __future__ import annotations

import pytest

from tests.vehicle_sim.autopilot.test_autopilot import GUIDED, LAND, OK, RTL, Flight
from vehicle_sim.autopilot import fence as fn
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, global_from_offsets
from vehicle_sim.protocol.geofence import Circle, Fence, LocalFence, Polygon, RallyPoint


def _ll(n: float, e: float) -> tuple[float, float]:
    lat, lon = global_from_offsets(n, e, DEFAULT_HOME)
    return float(lat), float(lon)


BOX = Polygon((_ll(-1, -3), _ll(-1, 3), _ll(1, 3), _ll(1, -3)), True)


def _fly_east(f: Flight, y_m: float) -> None:
    f.ap.guided_position(y_m, 1.0)


def test_an_inclusion_polygon_breach_returns_home():
    f = Flight(DISARM_DELAY=0, FENCE_RADIUS=20)
    f.ap.new_fence(Fence((BOX,)))
    assert f.ap.set_mode(GUIDED) == OK and f.ap.arm() == OK and f.ap.takeoff(1.0) == OK
    assert f.run(15, lambda: f.z > 0.95)
    assert "outside the polygon fence" in f.ap.destination_refusal(5.0, 1.0, 0.0)  # a guided target is refused
    f.ap.hold_y = 5.0  # drift out as wind would
    assert f.run(20, lambda: f.ap.mode == RTL)
    assert "Fence breach: polygon, RTL" in f.texts()
    assert f.run(60, lambda: not f.ap.armed) and abs(f.y) < 0.15


def test_rtl_lands_at_the_nearest_rally_point_within_the_limit():
    f = Flight(DISARM_DELAY=0, FENCE_RADIUS=20, RALLY_LIMIT_KM=0.3)
    f.ap.new_rally((RallyPoint(*_ll(0, 6.0), 2.0), RallyPoint(*_ll(0, -9.0), 2.0)))
    assert f.ap.set_mode(GUIDED) == OK and f.ap.arm() == OK and f.ap.takeoff(1.0) == OK
    assert f.run(15, lambda: f.z > 0.95)
    f.ap.guided_position(7.0, 1.0)
    assert f.run(20, lambda: abs(f.y - 7.0) < 0.05)
    assert f.ap.set_mode(RTL) == OK
    assert f.run(60, lambda: not f.ap.armed)
    assert abs(f.y - 6.0) < 0.15  # 1 m to the rally point, 7 m to home


def test_home_nearer_than_every_rally_point_wins_and_the_limit_applies():
    f = Flight(DISARM_DELAY=0, FENCE_RADIUS=20, RALLY_LIMIT_KM=0.005)  # 5 m
    f.ap.new_rally((RallyPoint(*_ll(0, 9.0), 2.0),))
    assert f.ap.set_mode(GUIDED) == OK and f.ap.arm() == OK and f.ap.takeoff(1.0) == OK
    assert f.run(15, lambda: f.z > 0.95)
    f.ap.guided_position(2.0, 1.0)
    assert f.run(20, lambda: abs(f.y - 2.0) < 0.05)
    assert f.ap._return_point() == (0.0, 0.0)  # the rally point is 7 m away, beyond RALLY_LIMIT_KM
    f.params.set("RALLY_LIMIT_KM", 1.0)
    assert f.ap._return_point() == (0.0, 0.0)  # home is nearer (RALLY_INCL_HOME 1)
    f.params.set("RALLY_INCL_HOME", 0)
    assert f.ap._return_point()[1] == pytest.approx(9.0, abs=1e-6)


@pytest.mark.parametrize("fence_type", range(16))
def test_each_fence_type_bit_is_checked_alone(fence_type: int):
    p = ParamStore({"FENCE_TYPE": fence_type, "FENCE_ALT_MAX": 5.0, "FENCE_RADIUS": 10.0, "FENCE_ALT_MIN": 1.0})
    zones = LocalFence.of(Fence(circles=(Circle(*_ll(0, 0), 3.0, True),)), DEFAULT_HOME)
    high, far, zone, low = fn.Where(0, 0, 5.5), fn.Where(0, 11, 2), fn.Where(0, 4, 2), fn.Where(0, 0, 0.5)
    assert (fn.fence_breach(p, high, zones=zones) == fn.ALTITUDE) == bool(fence_type & 1)
    assert (fn.fence_breach(p, far, zones=zones) in (fn.CIRCLE, fn.POLYGON)) == bool(fence_type & 6)
    assert (fn.fence_breach(p, zone, zones=zones) == fn.POLYGON) == bool(fence_type & 4)
    assert (fn.fence_breach(p, low, zones=zones, floor=True) == fn.FLOOR) == bool(fence_type & 8)
    assert fn.fence_breach(p, low, zones=zones, floor=False) != fn.FLOOR  # the floor only once armed


def test_fence_enable_off_checks_nothing_and_limits_are_inclusive():
    p = ParamStore({"FENCE_ENABLE": 0, "FENCE_TYPE": 15})
    assert fn.fence_breach(p, fn.Where(0, 1e4, 1e3), floor=True) == ""
    q = ParamStore({"FENCE_ALT_MAX": 5.0, "FENCE_RADIUS": 10.0})
    assert fn.fence_breach(q, fn.Where(6.0, 8.0, 5.0)) == ""  # exactly 10 m away, exactly 5 m up: inside
    assert fn.fence_breach(q, fn.Where(6.0, 8.0 + 1e-9, 5.0)) == fn.CIRCLE
    assert fn.fence_breach(q, fn.Where(0, 0, 5.0 + 1e-9)) == fn.ALTITUDE
    assert fn.fence_breach(q, fn.Where(16, 8, 1), home_ne=(10.0, 0.0)) == ""  # the circle is around home


@pytest.mark.parametrize(
    "action, expected", [(0, "report"), (1, "RTL"), (2, "LAND"), (3, "RTL"), (4, "LAND"), (5, "LAND")]
)
def test_fence_actions_as_arducopter(action: int, expected: str):
    p = ParamStore({"FENCE_ACTION": action, "FENCE_RADIUS": 10.0})
    assert fn.breach_action(p, fn.CIRCLE, fn.Where(0, 11, 1), (0, 0)) == expected
    far = fn.Where(0, 10 + fn.GIVE_UP_DISTANCE_M + 0.01, 1)  # beyond 100 m outside: land, unless report only
    assert fn.breach_action(p, fn.CIRCLE, far, (0, 0)) == ("report" if action == 0 else "LAND")
    edge = fn.Where(0, 10 + fn.GIVE_UP_DISTANCE_M, 1)
    assert fn.breach_action(p, fn.CIRCLE, edge, (0, 0)) == expected


def test_rtl_return_altitude_rules():
    p = ParamStore({"RTL_ALT": 500, "FENCE_ALT_MAX": 4.0, "FENCE_MARGIN": 1.0})
    assert fn.rtl_return_alt_m(p, 1.0) == 3.0  # capped at 4 - 1
    assert fn.rtl_return_alt_m(p, 3.5) == 3.5  # never descends
    p.set("FENCE_TYPE", 2)  # no altitude fence: RTL_ALT
    assert fn.rtl_return_alt_m(p, 1.0) == 5.0
    p.set("FENCE_TYPE", 7)
    p.set("FENCE_ENABLE", 0)
    assert fn.rtl_return_alt_m(p, 1.0) == 5.0


def test_land_is_not_turned_into_rtl_by_a_breach():
    f = Flight(DISARM_DELAY=0, FENCE_ALT_MAX=2.0)
    assert f.ap.set_mode(GUIDED) == OK and f.ap.arm() == OK and f.ap.takeoff(1.9) == OK
    assert f.run(15, lambda: f.z > 1.85)
    assert f.ap.set_mode(LAND) == OK
    f.params.set("FENCE_ALT_MAX", 1.0)  # now above the ceiling, landing
    assert f.run(30, lambda: not f.ap.armed) and f.ap.mode == LAND


def test_the_floor_is_inclusive_and_breach_distances_are_exact():
    p = ParamStore({"FENCE_TYPE": 15, "FENCE_ALT_MIN": 2.0, "FENCE_ALT_MAX": 5.0, "FENCE_RADIUS": 10.0})
    assert fn.fence_breach(p, fn.Where(0, 0, 2.0), floor=True) == ""  # exactly on the floor: inside
    assert fn.fence_breach(p, fn.Where(0, 0, 2.0 - 1e-9), floor=True) == fn.FLOOR
    assert fn.breach_distance_m(p, fn.ALTITUDE, fn.Where(0, 0, 7.5), (0, 0)) == 2.5
    assert fn.breach_distance_m(p, fn.FLOOR, fn.Where(0, 0, 0.5), (0, 0)) == 1.5
    assert fn.breach_distance_m(p, fn.CIRCLE, fn.Where(6.0, 18.0, 1), (0.0, 10.0)) == 0.0  # 10 m from home
    assert fn.breach_distance_m(p, fn.CIRCLE, fn.Where(0.0, 13.0, 1), (0.0, 0.0)) == 3.0
    assert fn.breach_distance_m(p, fn.POLYGON, fn.Where(0.0, 99.0, 1), (0.0, 0.0)) == 0.0
    # a floor breach far below lands rather than returns (> 100 m outside), exactly 100 m still returns
    deep = ParamStore({"FENCE_TYPE": 8, "FENCE_ALT_MIN": 100.0, "FENCE_ACTION": 1})
    assert fn.breach_action(deep, fn.FLOOR, fn.Where(0, 0, -0.5), (0, 0)) == "LAND"
    assert fn.breach_action(deep, fn.FLOOR, fn.Where(0, 0, 0.0), (0, 0)) == "RTL"


def test_rtl_at_the_lowest_rtl_alt_and_the_fence_centre_offsets():
    p = ParamStore({"RTL_ALT": 30, "FENCE_ALT_MAX": 100.0})
    assert fn.rtl_return_alt_m(p, 7.0) == 7.0 and fn.rtl_return_alt_m(p, 0.1) == 0.3  # RTL_ALT 0.3 m (its minimum)
    q = ParamStore({"FENCE_RADIUS": 10.0, "FENCE_TYPE": 10, "FENCE_ALT_MIN": 3.0})
    assert fn.fence_breach(q, fn.Where(4.0, 11.0, 5.0), home_ne=(-2.0, 3.0)) == ""  # (6, 8) from home: 10 m
    assert fn.fence_breach(q, fn.Where(4.0, 11.0, 5.0), home_ne=(2.0, -3.0)) == fn.CIRCLE
    assert fn.breach_distance_m(q, fn.CIRCLE, fn.Where(14.0, 0.0, 1), (-2.0, 0.0)) == 6.0
    assert fn.breach_distance_m(q, fn.CIRCLE, fn.Where(0.0, 14.0, 1), (0.0, -2.0)) == 6.0
    assert fn.fence_breach(q, fn.Where(0, 0, 1.0)) == ""  # the floor is not armed unless said (the default)
    assert fn.enabled_types(ParamStore({"FENCE_TYPE": 5})) == 5
    assert fn.enabled_types(ParamStore({"FENCE_TYPE": 5, "FENCE_ENABLE": 0})) == 0
