"""The GCS failsafe timer on a fake wall clock, alone and inside the in-process vehicle."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.harness import FakeClock
from vehicle_sim.autopilot.failsafe import LOST, REGAINED, GcsFailsafe

M = mavlink
RTL = 6


def test_timer_fires_once_after_the_timeout_and_clears_on_the_next_heartbeat():
    clock = FakeClock()
    fs = GcsFailsafe(clock)
    clock.advance(100.0)
    assert fs.check(True, 5.0) is None  # never heard a GCS: never fires (ArduCopter)
    fs.heard()
    clock.advance(5.0)
    assert fs.check(True, 5.0) is None  # exactly the timeout: not yet
    clock.advance(0.01)
    assert fs.check(True, 5.0) == LOST
    clock.advance(30.0)
    assert fs.check(True, 5.0) is None  # once
    fs.heard()
    assert fs.check(True, 5.0) == REGAINED
    clock.advance(6.0)
    assert fs.check(False, 5.0) is None  # disabled


def test_in_process_vehicle_returns_when_its_gcs_goes_quiet_and_only_that_gcs_counts(vehicle):
    v = vehicle(params={"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 3, "DISARM_DELAY": 0})
    gcs = v.station(255, 190)
    other = v.station(254, 190)  # not SYSID_MYGCS: its heartbeats do not keep the failsafe off
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5).result == M.MAV_RESULT_ACCEPTED
    assert v.fly_until(lambda: v.v.here()[1] > 1.45, 20.0, st=gcs)
    assert v.v.ap.mode == 4 and not v.v.ap.failsafe_active
    # Only the other station heartbeats now; 3 s of wall time later the vehicle flies RTL.
    assert v.fly_until(lambda: v.v.ap.mode == RTL, 10.0, st=other)
    texts = [m.text for m in gcs.read() + other.read() if m.get_type() == "STATUSTEXT"]
    assert "GCS Failsafe: RTL" in texts
    assert v.fly_until(lambda: not v.v.ap.armed, 40.0, st=gcs)  # GCS back: cleared, RTL lands at home
    assert not v.v.ap.failsafe_active and abs(v.v.here()[0]) < 0.1
