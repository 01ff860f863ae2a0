"""The autopilot with the real planar plant in process, sim time injected tick by tick: modes, arming checks,
takeoff, missions, fence, land / RTL, the GCS failsafe."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot import mission_exec as mx
from vehicle_sim.autopilot.autopilot import Autopilot, ItemReached, StatusText
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.plant.physics import Plant
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, deg_to_e7, east_to_lon_deg
from vehicle_sim.protocol.mission_item import MissionItem

M = mavlink
OK, DENIED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED
AUTO, GUIDED, LOITER, RTL, LAND = 3, 4, 5, 6, 9  # ArduCopter's numbers, as its documentation lists them
DT = 0.02
LAT = deg_to_e7(DEFAULT_HOME.lat_deg)


class Flight:
    """Autopilot + plant stepped at 50 Hz of sim time, as the SITL's loop does."""

    def __init__(self, **params: float) -> None:
        self.params = ParamStore(params)
        self.ap = Autopilot(self.params, DEFAULT_HOME)
        self.plant = Plant(np.zeros(8))
        self.t_s = 0.0
        self.tick()

    def tick(self) -> None:
        sp = self.ap.tick(self.t_s, self.plant.state, self.plant.on_ground, DT)
        self.plant.advance(sp)
        self.t_s += DT

    def run(self, seconds: float, until=None) -> bool:
        for _ in range(int(round(seconds / DT))):
            self.tick()
            if until is not None and until():
                return True
        return until is None

    @property
    def y(self) -> float:
        return float(self.plant.state[0])

    @property
    def z(self) -> float:
        return float(self.plant.state[1])

    def texts(self) -> list[str]:
        return [e.text for e in self.ap.events if isinstance(e, StatusText)]

    def reached(self) -> list[int]:
        return [e.seq for e in self.ap.events if isinstance(e, ItemReached)]

    def take_off(self, z_m: float = 1.5) -> None:
        assert self.ap.set_mode(GUIDED) == OK and self.ap.arm() == OK and self.ap.takeoff(z_m) == OK
        assert self.run(15.0, lambda: self.z > z_m - 0.05)


def wp(seq: int, cmd: int, y_m: float | None = None, z_m: float = 0.0, p1=0.0, p2=0.0, frame: int = 6) -> MissionItem:
    x, y = (LAT, deg_to_e7(east_to_lon_deg(y_m, DEFAULT_HOME))) if y_m is not None else (0, 0)
    return MissionItem(seq, frame, cmd, 0, 1, p1, p2, 0.0, 0.0, x, y, z_m)


HOME = MissionItem(0, 0, M.MAV_CMD_NAV_WAYPOINT, 1, 1, 0, 0, 0, 0, LAT, deg_to_e7(DEFAULT_HOME.lon_deg), 10.0)


def test_modes_and_arming_checks():
    f = Flight()
    ap = f.ap
    assert ap.mode == LOITER and not ap.armed
    # not a mode of this vehicle / STABILIZE: ArduCopter's set_mode fails, answered FAILED
    assert ap.set_mode(77) == FAILED and ap.set_mode(0) == FAILED
    assert ap.set_mode(AUTO) == FAILED  # no mission
    assert ap.set_mode(RTL) == OK and ap.arm() == FAILED and "not armable" in f.texts()[-1]
    assert ap.set_mode(GUIDED) == OK
    f.plant.set_state(np.array([0.0, 0.0, 1.0, 0, 0, 0, 0, 0]))  # tipped over on the floor
    f.tick()
    assert ap.arm() == FAILED and f.texts()[-1] == "PreArm: not level"
    f.plant.set_state(np.array([20.0, 0.0, 0.0, 0, 0, 0, 0, 0]))  # outside the 10 m circle
    f.tick()
    assert ap.arm() == FAILED and f.texts()[-1] == "PreArm: outside circle fence"
    assert ap.arm(force=True) == OK and ap.armed  # forced
    assert ap.disarm() == OK and not ap.armed


def test_takeoff_refusals_climb_and_landed_state():
    f = Flight(DISARM_DELAY=0)
    ap = f.ap
    assert ap.set_mode(GUIDED) == OK
    assert ap.takeoff(1.5) == FAILED  # disarmed
    assert ap.arm() == OK
    for bad in (0.0, -1.0, math.nan, math.inf, 7.0):  # 7 m: above FENCE_ALT_MAX 6
        assert ap.takeoff(bad) == DENIED, bad
    assert ap.takeoff(1.5) == OK
    f.run(0.3)
    assert ap.landed_state == M.MAV_LANDED_STATE_TAKEOFF
    assert f.run(10.0, lambda: f.z > 1.45)
    f.run(1.0)
    assert ap.landed_state == M.MAV_LANDED_STATE_IN_AIR and abs(f.z - 1.5) < 0.05
    assert ap.disarm() == FAILED  # in the air, not forced


def test_auto_disarm_after_disarm_delay_on_the_ground():
    f = Flight(DISARM_DELAY=3)
    assert f.ap.set_mode(GUIDED) == OK and f.ap.arm() == OK
    f.run(2.9)
    assert f.ap.armed
    f.run(0.2)
    assert not f.ap.armed and "auto disarm" in f.texts()[-1]


def test_guided_destinations_outside_the_fence_or_below_home_are_refused():
    f = Flight()
    ap = f.ap
    assert ap.guided_position(1.0, 1.0) == "not in GUIDED"
    assert ap.set_mode(GUIDED) == OK
    assert ap.guided_position(1.0, 1.0) == "not flying"
    f.take_off()
    assert ap.guided_position(11.0, 1.0) == "outside the circle fence"
    assert ap.guided_position(1.0, 6.5) == "outside the altitude fence"
    assert ap.guided_position(1.0, -0.5) == "below home"
    assert (ap.hold_y, ap.hold_z) == (0.0, 1.5)  # nothing applied
    assert ap.guided_position(1.0, None) == ""
    assert (ap.hold_y, ap.hold_z) == (1.0, 1.5)
    assert f.run(10.0, lambda: abs(f.y - 1.0) < 0.02)


def test_mission_with_a_jump_lands_and_completes():
    f = Flight(DISARM_DELAY=0)
    ap = f.ap
    items = (
        HOME,
        wp(1, M.MAV_CMD_NAV_TAKEOFF, z_m=1.0),
        wp(2, M.MAV_CMD_NAV_WAYPOINT, 1.0, 1.0),
        wp(3, M.MAV_CMD_DO_JUMP, p1=2, p2=1, frame=2),
        wp(4, M.MAV_CMD_NAV_LAND),
    )
    ap.new_mission(items, 1234)
    assert ap.mission.state == mx.NOT_STARTED and ap.mission.total == 4
    assert ap.set_mode(AUTO) == OK and ap.arm() == OK  # AUTO_OPTIONS 3: arming in AUTO starts the mission
    assert f.run(60.0, lambda: ap.mission.state == mx.COMPLETE)
    # Each item is reported when done; the jump is passed twice (taken once, then exhausted).
    assert f.reached() == [1, 2, 3, 2, 3, 4]
    assert not ap.armed and abs(f.y - 1.0) < 0.1 and f.z == 0.0


def test_a_mission_may_begin_with_a_do_item():
    """MAVSDK's missions start with DO_CHANGE_SPEED: it runs at once and the first navigation item is flown."""
    f = Flight(DISARM_DELAY=0)
    ap = f.ap
    items = (
        HOME,
        wp(1, M.MAV_CMD_DO_CHANGE_SPEED, p1=1, p2=0.5, frame=2),
        wp(2, M.MAV_CMD_NAV_TAKEOFF, z_m=1.0),
        wp(3, M.MAV_CMD_NAV_WAYPOINT, -1.0, 1.0),
        wp(4, M.MAV_CMD_NAV_LAND),
    )
    ap.new_mission(items, 7)
    assert ap.set_mode(AUTO) == OK and ap.arm() == OK
    f.run(0.1)
    assert ap.mission.current == 2 and ap.speed_h_m_s == 0.5
    assert f.run(60.0, lambda: ap.mission.state == mx.COMPLETE)
    assert f.reached() == [1, 2, 3, 4]
    assert not ap.armed and abs(f.y + 1.0) < 0.15 and f.z == 0.0  # landed where the waypoint was reached (0.1 m)


def test_a_mission_whose_jump_count_is_not_a_number_never_raises():
    f = Flight()
    bad = wp(2, M.MAV_CMD_DO_JUMP, p1=1, p2=math.nan, frame=2)
    f.ap.new_mission((HOME, wp(1, M.MAV_CMD_NAV_TAKEOFF, z_m=1.0), bad), 1)
    assert f.ap.mission.jumps_left == {2: 0}
    f.ap.mission.reset_jumps()
    assert f.ap.mission.jumps_left == {2: 0}


@pytest.mark.parametrize(("action", "mode"), [(0, RTL), (1, RTL), (2, LAND)])
def test_fence_breach_actions(action, mode):
    f = Flight(FENCE_RADIUS=2, FENCE_ACTION=action, DISARM_DELAY=0)
    f.take_off(1.0)
    assert f.ap.guided_velocity(1.0, 0.0) == ""
    assert f.run(10.0, lambda: f.ap.fence_breached)
    if action == 0:
        assert f.ap.mode == GUIDED and f.texts()[-1] == "Fence breach: circle"
    else:
        assert f.ap.mode == mode and f.texts()[-2].startswith("Fence breach: circle")


def test_land_descends_in_place_and_rtl_returns_home():
    f = Flight(DISARM_DELAY=0)
    f.take_off(1.0)
    assert f.ap.guided_position(2.0, 1.0) == ""
    assert f.run(10.0, lambda: abs(f.y - 2.0) < 0.02)
    assert f.ap.set_mode(LAND) == OK
    assert f.run(20.0, lambda: not f.ap.armed)
    assert abs(f.y - 2.0) < 0.05 and f.z == 0.0 and "Land complete" in f.texts()
    g = Flight(DISARM_DELAY=0)
    g.take_off(1.0)
    assert g.ap.guided_position(2.0, 1.0) == "" and g.run(10.0, lambda: abs(g.y - 2.0) < 0.02)
    assert g.ap.set_mode(RTL) == OK
    assert g.run(5.0, lambda: g.z > 1.45)  # climbs to RTL_ALT 1.5 m first
    assert g.run(30.0, lambda: not g.ap.armed)
    assert abs(g.y) < 0.1 and g.z == 0.0


@pytest.mark.parametrize(("action", "mode"), [(1, RTL), (3, RTL), (4, LAND), (5, LAND), (6, RTL), (7, LAND)])
def test_gcs_failsafe_flies_the_configured_mode(action, mode):
    f = Flight()
    f.take_off()
    f.ap.gcs_failsafe(action)
    assert f.ap.mode == mode and f.ap.failsafe_active
    assert f"GCS Failsafe: {'RTL' if mode == RTL else 'LAND'}" in f.texts()
    f.ap.gcs_failsafe_cleared()
    assert not f.ap.failsafe_active and f.ap.mode == mode and f.texts()[-1] == "GCS Failsafe Cleared"


def test_gcs_failsafe_special_cases():
    landed = Flight()
    assert landed.ap.set_mode(GUIDED) == OK and landed.ap.arm() == OK
    landed.ap.gcs_failsafe(1)
    assert not landed.ap.armed and "GCS Failsafe - Disarming" in landed.texts()  # armed on the ground: disarm
    idle = Flight()
    idle.ap.gcs_failsafe(1)
    assert idle.ap.mode == LOITER and idle.texts() == ["GCS Failsafe"]  # disarmed: nothing to do
    auto = Flight()
    auto.ap.new_mission(
        (HOME, wp(1, M.MAV_CMD_NAV_TAKEOFF, z_m=1.0), wp(2, M.MAV_CMD_NAV_WAYPOINT, 1.0, 1.0, p1=30)), 1
    )
    assert auto.ap.set_mode(AUTO) == OK and auto.ap.arm() == OK
    assert auto.run(10.0, lambda: auto.z > 0.5)
    auto.ap.gcs_failsafe(2)  # 2: a mission in AUTO goes on
    assert auto.ap.mode == AUTO and "GCS Failsafe - Continuing Auto Mode" in auto.texts()
    landing = Flight()
    landing.take_off()
    assert landing.ap.set_mode(LAND) == OK
    landing.ap.gcs_failsafe(1)
    assert landing.ap.mode == LAND and "GCS Failsafe - Continuing Landing" in landing.texts()


def test_carried_vehicle_never_arms():
    ap = Autopilot(ParamStore(), DEFAULT_HOME, carried=True)
    assert ap.arm() == FAILED and ap.arm(force=True) == FAILED
    assert ap.set_mode(RTL) == FAILED and ap.set_mode(GUIDED) == OK  # carried: only LOITER and GUIDED
