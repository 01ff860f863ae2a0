"""Modes, arming, guided flight, landing, RTL, fence, and a mission with an inverted item, flown for real."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import (
    HOME_LAT,
    MissionProgress,
    command,
    drain,
    home_item0,
    item,
    lon_of_y,
    quiet_streams,
    recv,
    set_param,
    upload,
    wp,
)

pytestmark = pytest.mark.slow

M = mavlink
OK = M.MAV_RESULT_ACCEPTED
GUIDED, AUTO, LOITER, RTL, LAND = 4, 3, 5, 6, 9


def pose(m):
    lp = recv(m, "LOCAL_POSITION_NED")
    return lp.y, -lp.z


def wait_pose(m, cond, timeout=30):
    return recv(m, "LOCAL_POSITION_NED", lambda p: cond(p.y, -p.z), timeout)


def mode(m, n):
    return command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, n)


def test_modes_arming_prearm_guided_flight_and_land(sitl):
    s = sitl("--param", "DISARM_DELAY=0", speedup="20")
    m = s.gcs
    assert mode(m, 77).result == M.MAV_RESULT_FAILED  # no such mode: FAILED, as ArduPilot
    assert mode(m, AUTO).result == M.MAV_RESULT_FAILED  # no mission
    assert mode(m, RTL).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_FAILED  # RTL not armable
    assert recv(m, "STATUSTEXT", lambda t: "not armable" in t.text) is not None
    m.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    assert recv(m, "COMMAND_ACK", lambda a: a.command == M.MAVLINK_MSG_ID_SET_MODE).result == OK
    assert recv(m, "HEARTBEAT", lambda h: h.custom_mode == GUIDED) is not None
    # Takeoff refused while disarmed; then arm, take off.
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5).result == M.MAV_RESULT_FAILED
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert recv(m, "HEARTBEAT", lambda h: h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50.0).result == M.MAV_RESULT_DENIED  # above fence
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5).result == OK
    assert (
        recv(
            m, "EXTENDED_SYS_STATE", lambda e: e.landed_state in (M.MAV_LANDED_STATE_TAKEOFF, M.MAV_LANDED_STATE_IN_AIR)
        )
        is not None
    )
    assert wait_pose(m, lambda y, z: abs(z - 1.5) < 0.05) is not None
    # Disarm in the air is refused without force.
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_FAILED
    # GUIDED targets: local NED (east 1 m, up 2 m), then global int (1 m west of home).
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 1.0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert wait_pose(m, lambda y, z: abs(y - 1.0) < 0.05 and abs(z - 2.0) < 0.05) is not None
    m.mav.set_position_target_global_int_send(
        0,
        1,
        1,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        0b110111111000,
        int(HOME_LAT * 1e7),
        int(round(lon_of_y(-1.0) * 1e7)),
        1.0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
    )
    assert wait_pose(m, lambda y, z: abs(y + 1.0) < 0.05 and abs(z - 1.0) < 0.05) is not None
    # DO_REPOSITION (COMMAND_INT, frame 6) back over home.
    m.mav.command_int_send(
        1,
        1,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_CMD_DO_REPOSITION,
        0,
        0,
        -1,
        0,
        0,
        0,
        int(HOME_LAT * 1e7),
        int(round(lon_of_y(0.0) * 1e7)),
        1.2,
    )
    assert recv(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_DO_REPOSITION).result == OK
    assert wait_pose(m, lambda y, z: abs(y) < 0.05 and abs(z - 1.2) < 0.05) is not None
    # LAND: descends, touches down, disarms by itself.
    assert command(m, M.MAV_CMD_NAV_LAND).result == OK
    assert recv(m, "EXTENDED_SYS_STATE", lambda e: e.landed_state == M.MAV_LANDED_STATE_LANDING) is not None
    assert (
        recv(m, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and h.custom_mode == LAND, 30)
        is not None
    )
    y, z = pose(m)
    assert abs(z) < 0.02 and abs(y) < 0.05


def test_rtl_and_fence_breach(sitl):
    s = sitl("--param", "DISARM_DELAY=0", "--param", "FENCE_RADIUS=2", speedup="20")
    m = s.gcs
    assert mode(m, GUIDED).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0).result == OK
    assert wait_pose(m, lambda y, z: z > 0.9) is not None
    drain(m)
    # A destination outside the fence is refused (ArduCopter), explained to the sender, and not flown.
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 4.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert recv(m, "STATUSTEXT", lambda t: "refused" in t.text and "fence" in t.text) is not None
    assert abs(pose(m)[0]) < 0.2
    # A velocity target is not a destination: flying east at 1 m/s breaches the 2 m circle and the fence acts.
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111000111, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0
    )
    assert recv(m, "STATUSTEXT", lambda t: "Fence breach" in t.text and "RTL" in t.text, 30) is not None
    assert recv(m, "HEARTBEAT", lambda h: h.custom_mode == RTL) is not None
    # RTL flies home (at >= RTL_ALT, 1.5 m) and lands and disarms there.
    assert wait_pose(m, lambda y, z: z > 1.4) is not None
    assert recv(m, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 40) is not None
    y, z = pose(m)
    assert abs(y) < 0.1 and abs(z) < 0.02


def test_mission_with_inverted_item_reaches_every_item(sitl):
    s = sitl("--param", "DISARM_DELAY=0", speedup="10")
    m = s.gcs
    quiet_streams(m)
    items = [
        home_item0(),
        item(1, 22, 6, z=2.0),
        wp(2, 1.0, 2.0, hold_s=0.5),
        item(3, 42703, 2, p1=2.0, p2=180.0),
        item(4, 178, 2, p1=1, p2=1.0),
        wp(5, 0.0, 1.5, hold_s=0.5),
        item(6, 21, 6),
    ]
    assert upload(m, items).type == M.MAV_MISSION_ACCEPTED
    # AUTO_OPTIONS cleared: arming in AUTO refused (ArduCopter semantics); restored: mission starts on arm.
    assert set_param(m, "AUTO_OPTIONS", 0, M.MAV_PARAM_TYPE_INT8).param_value == 0
    assert mode(m, AUTO).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_FAILED
    assert set_param(m, "AUTO_OPTIONS", 3, M.MAV_PARAM_TYPE_INT8).param_value == 3
    drain(m)
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    progress, inverted_seen, min_z_inverted = MissionProgress(), False, 10.0
    inverted_now, last_inverted_pos = False, None
    while True:
        msg = recv(m, ["MISSION_ITEM_REACHED", "ATTITUDE", "LOCAL_POSITION_NED", "MISSION_CURRENT"], timeout=40)
        assert msg is not None, f"mission stalled after {progress.reached} / {progress.currents}"
        t = msg.get_type()
        progress.add(msg)
        reached = progress.done()
        if t == "ATTITUDE":
            inverted_now = abs(abs(msg.roll) - 3.14159) < 0.05
            inverted_seen = inverted_seen or inverted_now
        elif t == "LOCAL_POSITION_NED" and inverted_seen and 3 not in reached:
            min_z_inverted = min(min_z_inverted, -msg.z)
            if inverted_now:
                last_inverted_pos = (msg.y, -msg.z)
        elif t == "MISSION_CURRENT" and msg.mission_state == M.MISSION_STATE_COMPLETE:
            break
    assert progress.done() == {1, 2, 3, 4, 5, 6}
    # navigation items are reported in order; the DO item after item 3 runs while 3 flies (AP_Mission's do
    # command), so it is reported before 3 completes
    assert [k for k in progress.reached if k != 4] == sorted(k for k in progress.reached if k != 4)
    assert (
        4 not in progress.reached or 3 not in progress.reached or progress.reached.index(4) < progress.reached.index(3)
    )
    assert inverted_seen and min_z_inverted > 1.0
    # a hover-able roll (180 deg) holds the entry waypoint: back at (1, 2) inverted by the end of the hold
    assert last_inverted_pos is not None
    assert math.hypot(last_inverted_pos[0] - 1.0, last_inverted_pos[1] - 2.0) < 0.15
    assert recv(m, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    mc = recv(m, "MISSION_CURRENT")
    assert mc.mission_state == M.MISSION_STATE_COMPLETE and mc.seq == mc.total == 6


def test_mission_start_command_and_pause(sitl):
    s = sitl("--param", "DISARM_DELAY=0", speedup="25")
    m = s.gcs
    items = [home_item0(), item(1, 22, 6, z=1.0), wp(2, 1.5, 1.0, hold_s=3.0), item(3, 20, 2)]
    assert upload(m, items).type == M.MAV_MISSION_ACCEPTED
    assert mode(m, GUIDED).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert command(m, M.MAV_CMD_MISSION_START, 0, 0).result == OK
    assert recv(m, "HEARTBEAT", lambda h: h.custom_mode == AUTO) is not None
    assert recv(m, "MISSION_ITEM_REACHED", lambda r: r.seq == 1, 30) is not None
    assert recv(m, "MISSION_CURRENT", lambda c: c.seq == 2 and c.mission_state == M.MISSION_STATE_ACTIVE) is not None
    assert mode(m, LOITER).result == OK
    assert recv(m, "MISSION_CURRENT", lambda c: c.mission_state == M.MISSION_STATE_PAUSED) is not None
    assert mode(m, AUTO).result == OK
    assert recv(m, "MISSION_ITEM_REACHED", lambda r: r.seq == 3, 40) is not None  # RTL item: landed at home
    assert recv(m, "MISSION_CURRENT", lambda c: c.mission_state == M.MISSION_STATE_COMPLETE) is not None
    y, z = pose(m)
    assert abs(y) < 0.1 and abs(z) < 0.02
