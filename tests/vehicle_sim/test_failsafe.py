"""ArduCopter's GCS failsafe on the real SITL subprocess: a ground station that stops heartbeating."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import (
    Heartbeat,
    command,
    home_item0,
    item,
    quiet_streams,
    recv,
    stop_heartbeat,
    upload,
    wp,
)

pytestmark = pytest.mark.slow
M = mavlink
OK = M.MAV_RESULT_ACCEPTED
AUTO, GUIDED, RTL, LAND = 3, 4, 6, 9


def heartbeat_after_texts(m, cond, timeout: float = 30.0):
    """The first streamed HEARTBEAT satisfying ``cond``, and the STATUSTEXTs received before it."""
    texts: list[str] = []

    def wanted(x) -> bool:
        if x.get_type() == "STATUSTEXT":
            texts.append(x.text)
            return False
        return cond(x)

    return recv(m, ["HEARTBEAT", "STATUSTEXT"], wanted, timeout), texts


def go_quiet(m) -> None:
    """One last heartbeat (so the vehicle has surely heard this ground station: its failsafe only watches a GCS it
    has heard, as ArduCopter's), then none."""
    m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
    stop_heartbeat(m)


def _fly_guided(m, z_m: float = 1.5) -> None:
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, z_m).result == OK
    assert recv(m, "LOCAL_POSITION_NED", lambda p: -p.z > z_m - 0.1, 30) is not None


def test_rtl_when_the_gcs_heartbeats_stop_and_cleared_when_they_return(sitl):
    s = sitl("--param", "FS_GCS_ENABLE=1", "--param", "FS_GCS_TIMEOUT=4", "--param", "DISARM_DELAY=0", speedup="5")
    m = s.gcs
    quiet_streams(m)  # fewer packets to fall behind on
    _fly_guided(m)
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 1.0, -1.5, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert recv(m, "LOCAL_POSITION_NED", lambda p: abs(p.y - 1.0) < 0.05, 30) is not None
    go_quiet(m)
    t0 = time.monotonic()
    hb, texts = heartbeat_after_texts(m, lambda h: h.custom_mode == RTL)
    assert hb is not None and time.monotonic() - t0 > 3.0, texts  # FS_GCS_TIMEOUT is wall time: 4 s
    assert "GCS Failsafe: RTL" in texts and hb.system_status == M.MAV_STATE_CRITICAL
    beat = Heartbeat(m)  # the ground station is back
    try:
        assert recv(m, "STATUSTEXT", lambda t: t.text == "GCS Failsafe Cleared", 20) is not None
        assert recv(m, "HEARTBEAT", lambda h: h.system_status != M.MAV_STATE_CRITICAL) is not None
        # RTL goes on (the mode is not restored): home, land, disarm.
        assert recv(m, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 40).custom_mode == RTL
        lp = recv(m, "LOCAL_POSITION_NED")
        assert abs(lp.y) < 0.1 and abs(lp.z) < 0.02
    finally:
        beat.stop()


def test_land_in_place_during_a_mission_when_configured(sitl):
    s = sitl("--param", "FS_GCS_ENABLE=5", "--param", "FS_GCS_TIMEOUT=4", "--param", "DISARM_DELAY=0", speedup="5")
    m = s.gcs
    quiet_streams(m)  # fewer packets to fall behind on
    items = [home_item0(), item(1, 22, 6, z=1.5), wp(2, 1.0, 1.5, hold_s=3000.0), item(3, 21, 6)]
    assert upload(m, items).type == M.MAV_MISSION_ACCEPTED
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert recv(m, "LOCAL_POSITION_NED", lambda p: abs(p.y - 1.0) < 0.05 and -p.z > 1.4, 30) is not None
    go_quiet(m)
    hb, texts = heartbeat_after_texts(m, lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 40)
    assert hb is not None, texts
    assert hb.custom_mode == LAND and "GCS Failsafe: LAND" in texts
    lp = recv(m, "LOCAL_POSITION_NED")
    assert abs(lp.y - 1.0) < 0.1 and abs(lp.z) < 0.02  # landed where it was, not at home
    assert recv(m, "MISSION_CURRENT").mission_state == M.MISSION_STATE_PAUSED


def test_no_failsafe_when_disabled(sitl):
    s = sitl("--param", "FS_GCS_TIMEOUT=4", speedup="5")  # FS_GCS_ENABLE defaults to 0, as in ArduCopter
    m = s.gcs
    quiet_streams(m)  # fewer packets to fall behind on
    _fly_guided(m)
    go_quiet(m)
    assert recv(m, "STATUSTEXT", lambda t: "Failsafe" in t.text, 7.0) is None
    hb = recv(m, "HEARTBEAT")
    assert hb.custom_mode == GUIDED and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
