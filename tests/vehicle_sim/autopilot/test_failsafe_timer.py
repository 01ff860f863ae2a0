"""The GCS failsafe, branch by branch: the timer's second cycle, switching it off while triggered, the boundary;
and what the autopilot does for every FS_GCS_ENABLE value in each situation (ArduCopter's table)."""

from __future__ import annotations

import math

import pytest

from tests.vehicle_sim.autopilot.test_autopilot import AUTO, GUIDED, LAND, LOITER, OK, RTL, Flight
from tests.vehicle_sim.harness import FakeClock
from vehicle_sim.autopilot import failsafe as fs
from vehicle_sim.autopilot.failsafe import LOST, REGAINED, GcsFailsafe
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, deg_to_e7, east_to_lon_deg
from vehicle_sim.protocol.mission_item import MissionItem, home_item


def test_a_second_cycle_after_the_link_came_back_fires_again():
    clock = FakeClock()
    timer = GcsFailsafe(clock)
    timer.heard()
    clock.advance(2.5)
    assert timer.check(True, 2.0) == LOST
    timer.heard()
    assert timer.check(True, 2.0) == REGAINED
    assert timer.check(True, 2.0) is None  # regained once
    clock.advance(2.0)
    assert timer.check(True, 2.0) is None  # exactly the timeout again: not yet
    clock.advance(1e-6)
    assert timer.check(True, 2.0) == LOST  # the second cycle


def test_switching_the_failsafe_off_while_triggered_forgets_it():
    clock = FakeClock()
    timer = GcsFailsafe(clock)
    timer.heard()
    clock.advance(10.0)
    assert timer.check(True, 5.0) == LOST and timer.triggered
    assert timer.check(False, 5.0) is None and not timer.triggered
    timer.heard()
    assert timer.check(True, 5.0) is None  # nothing to clear: it was forgotten, not regained
    clock.advance(5.5)
    assert timer.check(True, 5.0) == LOST


def test_the_action_table_names_arducopters_modes():
    assert fs.ACTION_MODE == {1: RTL, 2: RTL, 3: RTL, 4: LAND, 5: LAND, 6: RTL, 7: LAND}
    assert fs.CONTINUE_IN_AUTO == 2 and fs.LAND_START == 6


def _flying_guided(**params: float) -> Flight:
    f = Flight(DISARM_DELAY=0, **params)
    assert f.ap.set_mode(GUIDED) == OK and f.ap.arm() == OK and f.ap.takeoff(1.0) == OK
    assert f.run(15, lambda: f.z > 0.95)
    return f


@pytest.mark.parametrize("action, mode", [(1, RTL), (2, RTL), (3, RTL), (4, LAND), (5, LAND), (6, RTL), (7, LAND)])
def test_flying_in_guided_every_action_goes_to_its_mode(action: int, mode: int):
    f = _flying_guided()
    f.ap.gcs_failsafe(action)
    assert f.ap.mode == mode and f.ap.failsafe_active
    assert (
        f.texts()[-2 if f.texts()[-1].startswith("Mode") else -1] == f"GCS Failsafe: {'RTL' if mode == RTL else 'LAND'}"
    )


def test_disarmed_the_failsafe_only_says_so():
    f = Flight()
    f.ap.gcs_failsafe(1)
    assert f.texts()[-1] == "GCS Failsafe" and f.ap.mode == LOITER and not f.ap.armed


def test_armed_on_the_ground_it_disarms():
    f = Flight(DISARM_DELAY=0)
    assert f.ap.set_mode(GUIDED) == OK and f.ap.arm() == OK
    f.ap.gcs_failsafe(1)
    assert not f.ap.armed and "GCS Failsafe - Disarming" in f.texts()


def test_in_land_it_keeps_landing_and_in_rtl_it_keeps_returning():
    f = _flying_guided()
    assert f.ap.set_mode(LAND) == OK
    f.ap.gcs_failsafe(1)
    assert f.ap.mode == LAND and f.texts()[-1] == "GCS Failsafe - Continuing Landing"
    g = _flying_guided()
    assert g.ap.set_mode(RTL) == OK
    g.ap.gcs_failsafe(1)
    assert g.ap.mode == RTL and g.texts()[-1] == "GCS Failsafe: RTL"  # already there: no mode change


def _wp(seq: int, command: int, east_m: float, alt_m: float) -> MissionItem:
    lat, lon = deg_to_e7(DEFAULT_HOME.lat_deg), deg_to_e7(east_to_lon_deg(east_m, DEFAULT_HOME))
    return MissionItem(seq, 6, command, 0, 1, 0, 0, 0, math.nan, lat, lon, alt_m)


def _in_auto(items: list[MissionItem]) -> Flight:
    f = Flight(DISARM_DELAY=0, FENCE_RADIUS=30)
    f.ap.new_mission(tuple([home_item(DEFAULT_HOME), *items]), 7)
    assert f.ap.set_mode(AUTO) == OK and f.ap.arm() == OK
    assert f.run(20, lambda: f.ap.mission.current >= 2)
    return f


MISSION = [_wp(1, 22, 0.0, 1.0), _wp(2, 16, 6.0, 1.0), _wp(3, 16, 8.0, 1.0), _wp(4, 189, 8.0, 0.0),
           _wp(5, 16, 4.0, 1.0), _wp(6, 21, 4.0, 0.0)]  # fmt: skip


def test_in_auto_action_2_continues_the_mission():
    f = _in_auto(MISSION)
    f.ap.gcs_failsafe(fs.CONTINUE_IN_AUTO)
    assert f.ap.mode == AUTO and f.texts()[-1] == "GCS Failsafe - Continuing Auto Mode"


def test_action_6_flies_the_missions_landing_sequence():
    f = _in_auto(MISSION)
    f.ap.gcs_failsafe(fs.LAND_START)
    assert f.ap.mode == AUTO and f.ap.mission.current == 5  # the navigation item after DO_LAND_START
    assert "GCS Failsafe: DO_LAND_START" in f.texts()
    assert f.run(60, lambda: not f.ap.armed) and abs(f.y - 4.0) < 0.15


def test_action_6_without_a_landing_sequence_is_rtl():
    f = _in_auto([m for m in MISSION if m.command != 189][:3])
    f.ap.gcs_failsafe(fs.LAND_START)
    assert f.ap.mode == RTL
