"""ArduCopter's safety semantics on the real SITL subprocess: the arming magic numbers, RTL under the altitude
fence, DO_SET_HOME, and the result codes ArduPilot answers with (issue #23's second battery)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import HOME_LAT, command, lon_of_y, quiet_streams, recv

pytestmark = pytest.mark.slow
M = mavlink
OK, DENIED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED
GUIDED, LOITER, RTL = 4, 5, 6
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
FORCE_ARM, FORCE_DISARM = 2989, 21196
HOME_ALT_M = 10.0


def _airborne(m, z_m: float) -> None:
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, z_m).result == OK
    assert recv(m, "LOCAL_POSITION_NED", lambda p: -p.z > z_m - 0.1, 30) is not None


def _goto_east(m, y_m: float, z_m: float) -> None:
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, y_m, -z_m, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert recv(m, "LOCAL_POSITION_NED", lambda p: abs(p.y - y_m) < 0.05, 30) is not None


def test_the_arming_magic_numbers_force_only_their_own_direction(sitl):
    m = sitl("--param", "DISARM_DELAY=0").gcs
    quiet_streams(m)
    _airborne(m, 1.0)
    # 2989 forces arming only: a disarm with it in the air is an ordinary disarm, refused
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM).result == FAILED
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == FAILED
    assert recv(m, "HEARTBEAT", lambda h: True).base_mode & ARMED
    # 21196 forces the disarm: the motors stop in the air
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM).result == OK
    assert recv(m, "HEARTBEAT", lambda h: not h.base_mode & ARMED) is not None


def test_forcing_skips_the_prearm_checks_but_not_the_mode(sitl):
    # outside the 2 m circle fence on the ground: the pre-arm check fails
    m = sitl("--param", "FENCE_RADIUS=1", "--param", "DISARM_DELAY=0").gcs
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED).result == OK
    _ = command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # inside the fence at home: arms
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == OK
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, RTL).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM).result == FAILED  # RTL is never armable
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED).result == OK
    # 21196 is not the arming magic: the checks run (they pass here), so this is an ordinary arm
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_DISARM).result == OK


def test_rtl_returns_under_the_altitude_fence_and_lands_at_home(sitl):
    s = sitl(
        "--param", "FENCE_ALT_MAX=2", "--param", "RTL_ALT=500", "--param", "FENCE_MARGIN=0.5",
        "--param", "DISARM_DELAY=0",
    )  # fmt: skip
    m = s.gcs
    quiet_streams(m)
    _airborne(m, 1.0)
    _goto_east(m, 3.0, 1.0)
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, RTL).result == OK
    top, texts = 0.0, []

    def landed(msg) -> bool:
        nonlocal top
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        elif msg.get_type() == "LOCAL_POSITION_NED":
            top = max(top, -msg.z)
        return msg.get_type() == "HEARTBEAT" and not msg.base_mode & ARMED

    assert recv(m, ["HEARTBEAT", "LOCAL_POSITION_NED", "STATUSTEXT"], landed, 60) is not None, texts
    assert not [t for t in texts if t.startswith("Fence breach")], texts
    # RTL_ALT 5 m capped at FENCE_ALT_MAX - FENCE_MARGIN = 1.5 m (a few cm of overshoot at most)
    assert 1.4 < top < 1.6, top
    lp = recv(m, "LOCAL_POSITION_NED")
    assert abs(lp.y) < 0.15 and abs(lp.z) < 0.02, (lp.y, lp.z)


def test_rtl_never_descends_to_reach_the_cap(sitl):
    m = sitl("--param", "FENCE_ALT_MAX=2", "--param", "FENCE_MARGIN=2", "--param", "DISARM_DELAY=0").gcs
    quiet_streams(m)
    _airborne(m, 1.0)
    _goto_east(m, 3.0, 1.0)
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, RTL).result == OK
    # the cap is 0 m: the return altitude is the current 1 m, until the final descent at home
    lows = []
    assert recv(m, "LOCAL_POSITION_NED", lambda p: lows.append((p.y, -p.z)) is not None or abs(p.y) < 0.2, 20)
    assert min(z for _, z in lows) > 0.9, lows


def test_do_set_home_valid_and_invalid(sitl):
    m = sitl("--param", "DISARM_DELAY=0", "--param", "FENCE_RADIUS=20").gcs
    quiet_streams(m)
    lon_3m = lon_of_y(3.0)
    for bad in ((91.0, lon_3m), (math.nan, lon_3m), (HOME_LAT, math.inf)):
        assert command(m, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, bad[0], bad[1], HOME_ALT_M).result == DENIED, bad
    assert command(m, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, HOME_LAT + 1.0, lon_3m, HOME_ALT_M).result == FAILED  # 111 km
    north_5m = HOME_LAT + 5.0 / 111_000.0
    assert command(m, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, north_5m, lon_3m, HOME_ALT_M).result == FAILED  # off the line
    assert command(m, M.MAV_CMD_GET_HOME_POSITION).result == OK
    home = recv(m, "HOME_POSITION")
    assert abs(home.longitude / 1e7 - lon_of_y(0.0)) < 1e-7  # unchanged by the refusals
    # COMMAND_INT carries the location exactly (COMMAND_LONG's float32 params only to about a metre)
    x, y = round(HOME_LAT * 1e7), round(lon_3m * 1e7)
    m.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0, x, y, HOME_ALT_M)
    assert recv(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_DO_SET_HOME).result == OK
    assert command(m, M.MAV_CMD_GET_HOME_POSITION).result == OK
    home = recv(m, "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (x, y, HOME_ALT_M * 1000)
    # RTL goes to the new home
    _airborne(m, 1.0)
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, RTL).result == OK
    assert recv(m, "HEARTBEAT", lambda h: not h.base_mode & ARMED, 60) is not None
    lp = recv(m, "LOCAL_POSITION_NED")
    assert abs(lp.y - 3.0) < 0.15, lp.y
    # param1 = 1: home where the vehicle is (here, the new home again)
    assert command(m, M.MAV_CMD_DO_SET_HOME, 1).result == OK


def test_an_unknown_mode_is_failed_as_ardupilot_answers(sitl):
    m = sitl().gcs
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 77).result == FAILED
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER).result == OK
