"""Hostile and unlucky input over real UDP against the real SITL subprocess: the answer, the vehicle's state and the
stored mission afterwards. Each test here failed against the SITL before these fixes."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import (
    HOME_ALT,
    HOME_LAT,
    HOME_LON,
    command,
    command_retrying,
    download,
    drain,
    gcs_peer,
    home_item0,
    item,
    lon_of_y,
    packet,
    quiet_streams,
    raw_spoofing_socket,
    recv,
    send_spoofed,
    stop_heartbeat,
    upload,
    wp,
)

pytestmark = pytest.mark.slow
M = mavlink
ACC = M.MAV_MISSION_ACCEPTED
OK = M.MAV_RESULT_ACCEPTED
NAN, INF = math.nan, math.inf
NON_FINITE = (NAN, INF, -INF)
GUIDED, LOITER = 4, 5


def mission_b():
    return [home_item0(), item(1, 22, 6, z=1.0), wp(2, 2.0, 1.0), item(3, 20, 2)]


def fields(msgs):
    return [(i.seq, i.frame, i.command, i.x, i.y) for i in msgs]


# ----- issue item 1: non-finite mission parameters -------------------------------------------------------------


def test_non_finite_mission_parameters_are_refused_at_upload_and_the_mission_stays(sitl):
    m = sitl().gcs
    old = mission_b()
    assert upload(m, old).type == ACC
    cases = [(item(2, 177, 2, p1=1.0, p2=v), M.MAV_MISSION_INVALID_PARAM2) for v in NON_FINITE]  # DO_JUMP repeat
    cases += [
        (item(2, 177, 2, p1=NAN, p2=1.0), M.MAV_MISSION_INVALID_PARAM1),  # DO_JUMP target
        (wp(2, 1.0, 1.0, hold_s=NAN), M.MAV_MISSION_INVALID_PARAM1),
        (wp(2, 1.0, 1.0, radius_m=INF), M.MAV_MISSION_INVALID_PARAM2),
        (wp(2, 1.0, NAN), M.MAV_MISSION_INVALID_PARAM7),
        (wp(2, 1.0, 1.0, hold_s=INF, command=19), M.MAV_MISSION_INVALID_PARAM1),  # NAV_LOITER_TIME
        (item(2, 42703, 2, p1=NAN, p2=0.0), M.MAV_MISSION_INVALID_PARAM1),
        (item(2, 42703, 2, p1=1.0, p2=-INF), M.MAV_MISSION_INVALID_PARAM2),
        (item(2, 178, 2, p1=NAN, p2=1.0), M.MAV_MISSION_INVALID_PARAM1),  # DO_CHANGE_SPEED type
        (item(2, 178, 2, p1=1.0, p2=INF), M.MAV_MISSION_INVALID_PARAM2),
        (item(2, 22, 6, z=INF), M.MAV_MISSION_INVALID_PARAM7),
    ]
    for bad, code in cases:
        items = [home_item0(), item(1, 22, 6, z=1.0), bad, item(3, 21, 6)]
        for attempt in range(2):  # a ground station's retry gets the same answer, not MAV_MISSION_ERROR
            ack = upload(m, items)
            assert ack is not None and ack.type == code, (bad.command, bad.param1, bad.param2, bad.z, attempt)
        assert fields(download(m)[1:]) == fields(old[1:])
    mc = recv(m, "MISSION_CURRENT")
    assert mc.total == len(old) - 1 and mc.mission_state == M.MISSION_STATE_NOT_STARTED


# ----- issue item 2: every command answered -------------------------------------------------------------------

SUPPORTED = (
    M.MAV_CMD_DO_SET_MODE,
    M.MAV_CMD_COMPONENT_ARM_DISARM,
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_SET_MISSION_CURRENT,
    M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_REPOSITION,
    M.MAV_CMD_GET_HOME_POSITION,
    M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_GET_MESSAGE_INTERVAL,
)
"""The commands docs/vehicle_sim.md lists, plus two it does not (answered UNSUPPORTED)."""
HOSTILE = (NAN, INF, -INF, 3.0e38, -3.0e38, 2.0**31, -1.0, 0.5)
NEEDED = {  # a non-finite value here must be refused (DENIED or FAILED), whatever the vehicle's state
    M.MAV_CMD_DO_SET_MODE: (0, 1),
    M.MAV_CMD_COMPONENT_ARM_DISARM: (0,),
    M.MAV_CMD_NAV_TAKEOFF: (6,),
    M.MAV_CMD_REQUEST_MESSAGE: (0,),
    M.MAV_CMD_SET_MESSAGE_INTERVAL: (0, 1),
    M.MAV_CMD_GET_MESSAGE_INTERVAL: (0,),
    M.MAV_CMD_DO_CHANGE_SPEED: (1,),
    M.MAV_CMD_DO_REPOSITION: (4, 5),
}
REFUSED = (M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED)


def test_every_command_long_is_acknowledged_whatever_its_parameters(sitl):
    m = sitl().gcs
    quiet_streams(m)
    for cmd in (*SUPPORTED, M.MAV_CMD_DO_SET_ROI_LOCATION, 31999):
        for v in HOSTILE:
            for index in (0, 1, 4, 5, 6, None):  # one parameter hostile, the others 0; None: all of them
                p = [v] * 7 if index is None else [v if i == index else 0.0 for i in range(7)]
                drain(m)
                ack = command(m, cmd, *p)
                assert ack is not None, (cmd, v, index)  # answered, never silence
                assert (ack.target_system, ack.target_component) == (255, 190)
                if not math.isfinite(v) and index in NEEDED.get(cmd, ()) + (None,) and cmd in NEEDED:
                    assert ack.result in REFUSED, (cmd, v, index, ack.result)
    # Nothing hostile took: still disarmed, in LOITER, and answering normally.
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, 0).result == OK
    hb = recv(m, "HEARTBEAT")
    assert hb.custom_mode == LOITER and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == OK


def test_every_command_int_is_acknowledged_whatever_its_parameters(sitl):
    m = sitl().gcs
    quiet_streams(m)
    for cmd in SUPPORTED:
        for v in (NAN, INF, -INF, 3.0e38):
            for xy in (2**31 - 1, -(2**31), 0):
                for frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_LOCAL_NED, 200):
                    drain(m)
                    m.mav.command_int_send(1, 1, frame, cmd, 0, 0, v, v, v, v, xy, xy, v)
                    ack = recv(m, "COMMAND_ACK", lambda a, c=cmd: a.command == c)
                    assert ack is not None, (cmd, v, xy, frame)
                    if cmd in NEEDED:
                        assert ack.result in REFUSED, (cmd, v, xy, frame, ack.result)
    hb = recv(m, "HEARTBEAT")
    assert hb.custom_mode == LOITER and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


# ----- issue item 3: guided targets outside the fence / off the plane ----------------------------------------


def _z(m):
    lp = recv(m, "LOCAL_POSITION_NED")
    return lp.y, -lp.z


def test_guided_targets_outside_the_fence_or_off_the_plane_are_refused_during_takeoff(sitl):
    s = sitl("--param", "DISARM_DELAY=2", speedup="5")
    m = s.gcs
    assert command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED).result == OK
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0).result == OK
    assert recv(m, "LOCAL_POSITION_NED", lambda p: -p.z > 0.3) is not None
    drain(m)
    # Null Island, altitude 0, with a NaN in the (ignored) velocity: thousands of km outside the fence.
    m.mav.set_position_target_global_int_send(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, 0, 0, 0.0, NAN, 0, 0, 0, 0, 0, 0, 0
    )
    assert recv(m, "STATUSTEXT", lambda t: "refused" in t.text) is not None
    # The takeoff goes on to 2 m and the vehicle stays armed there.
    assert recv(m, "LOCAL_POSITION_NED", lambda p: -p.z > 1.9, 30) is not None
    far_east = int(round(lon_of_y(20.0) * 1e7))  # on the flight line, 20 m east: outside the 10 m circle
    m.mav.set_position_target_global_int_send(
        0,
        1,
        1,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        0b110111111000,
        int(HOME_LAT * 1e7),
        far_east,
        2.0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
    )
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 5.0, 1.0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0
    )  # 5 m north: off the plane
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0.0, NAN, -2.0, 0, 0, 0, 0, 0, 0, 0, 0
    )  # NaN east: never half-applied
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0.0, 1.0, -9.0, 0, 0, 0, 0, 0, 0, 0, 0
    )  # 9 m up: above the 6 m altitude fence
    # ArduPilot's guided goto item and DO_REPOSITION to the same far point: refused with their own answers.
    m.mav.send(
        M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 2, 1, 0, 0, 0, 0, int(HOME_LAT * 1e7), far_east, 2.0, 0)
    )
    assert recv(m, "MISSION_ACK").type == M.MAV_MISSION_ERROR
    m.mav.command_int_send(1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, int(HOME_LAT * 1e7), far_east, 2.0)
    assert recv(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_FAILED
    m.mav.command_int_send(1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, 0, 0, 2.0)
    assert recv(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_DENIED
    time.sleep(1.0)
    drain(m)
    y, z = _z(m)
    assert abs(y) < 0.1 and abs(z - 2.0) < 0.1  # none of them moved it
    hb = recv(m, "HEARTBEAT")
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == GUIDED
    # A target inside the fence on the plane is still taken, whole.
    m.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0.0, 1.0, -1.5, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert recv(m, "LOCAL_POSITION_NED", lambda p: abs(p.y - 1.0) < 0.05 and abs(-p.z - 1.5) < 0.05, 30) is not None


# ----- issue item 4: peers, addresses, spoofing, floods -------------------------------------------------------


def test_streams_go_only_to_heartbeating_peers_and_stop_after_the_timeout(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--peer-timeout", "2")
    port = s.ports()[1]
    quiet = gcs_peer(port, 250, 190, heartbeat=False)
    talker = gcs_peer(port, 251, 190)
    try:
        quiet.mav.command_long_send(
            1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
        )
        assert recv(quiet, "COMMAND_ACK").result == OK  # a reply goes to who asked
        assert recv(quiet, "AUTOPILOT_VERSION") is not None
        assert recv(quiet, ["HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"], timeout=3.0) is None  # but no stream
        assert recv(talker, "ATTITUDE") is not None  # a heartbeating ground station gets the streams
        stop_heartbeat(talker)
        time.sleep(2.0 + 1.5)  # the peer timeout, and the endpoint's 0.5 s re-check
        drain(talker)
        assert recv(talker, ["HEARTBEAT", "ATTITUDE"], timeout=2.0) is None
        assert recv(s.gcs, "ATTITUDE") is not None  # the fixed --connect udpout output is always served
    finally:
        quiet.close()
        talker.close()


def test_max_peers_admits_newcomers_only_when_a_slot_expires(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--max-peers", "2", "--peer-timeout", "2")
    port = s.ports()[1]
    a, b = gcs_peer(port, 240, 190), gcs_peer(port, 241, 190)
    try:
        assert recv(a, "ATTITUDE") is not None and recv(b, "ATTITUDE") is not None
        c = gcs_peer(port, 242, 190)
        try:
            assert recv(c, "ATTITUDE", timeout=3.0) is None  # table full: not admitted
            c.mav.command_long_send(
                1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
            )
            assert recv(c, "COMMAND_ACK").result == OK  # but still answered
            stop_heartbeat(a)  # a leaves; after the timeout its slot goes to c at c's next heartbeat
            assert recv(c, "ATTITUDE", timeout=10.0) is not None
            assert recv(s.gcs, "ATTITUDE") is not None
        finally:
            c.close()
    finally:
        a.close()
        b.close()


def test_a_forged_source_address_gets_replies_but_never_a_stream(sitl):
    raw = raw_spoofing_socket()
    if raw is None:
        pytest.skip("forging a UDP source address needs CAP_NET_RAW")
    s = sitl("--connect", "udpin:127.0.0.1:0")
    victim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    victim.bind(("127.0.0.1", 0))
    victim.settimeout(0.2)
    try:
        req = M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
        )
        send_spoofed(raw, packet(req), victim.getsockname()[1], s.ports()[1])
        parser = M.MAVLink(None)
        seen: set[str] = set()
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            try:
                data = victim.recv(65535)
            except TimeoutError:
                continue
            seen |= {msg.get_type() for msg in parser.parse_buffer(data) or []}
        assert "COMMAND_ACK" in seen  # UDP cannot tell a forger: the reply goes to the claimed sender, once
        assert not seen & {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"}, seen
    finally:
        victim.close()
        raw.close()


def test_garbage_and_one_heartbeat_sources_from_many_ports_and_a_flood_leave_the_gcs_served(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0")
    port = s.ports()[1]
    hb = packet(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), 200, 190)
    for payload, n in ((b"\xfd\x09garbage" * 3, 2000), (hb, 1500)):
        for _ in range(n):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as one:
                one.sendto(payload, ("127.0.0.1", port))
    stop = threading.Event()

    def flood():  # one address sending a few tens of thousands of requests a second on the same socket
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as f:
            req = packet(M.MAVLink_param_request_read_message(1, 1, b"FENCE_RADIUS", -1), 201, 190)
            while not stop.is_set():
                for _ in range(50):
                    f.sendto(req, ("127.0.0.1", port))
                time.sleep(0.001)

    gcs = gcs_peer(port, 255, 190)
    flooder = threading.Thread(target=flood, daemon=True)
    flooder.start()
    try:
        for _ in range(5):  # a ground station retries a command whose ACK is late (UDP may drop either)
            ack = command_retrying(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            assert ack is not None and ack.result == OK
        assert recv(gcs, "ATTITUDE") is not None
    finally:
        stop.set()
        flooder.join(5)
        gcs.close()
    assert s.proc.poll() is None


# ----- issue item 5: two ground stations with the same ids -------------------------------------------------------


def test_two_ground_stations_with_the_same_ids_cannot_interleave_one_upload(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0")
    a = s.gcs
    b = gcs_peer(s.ports()[1], 255, 190)  # QGroundControl's default ids too
    try:
        assert recv(b, "HEARTBEAT") is not None
        mine = [home_item0(), item(1, 22, 6, z=1.5), wp(2, 1.0, 1.5), wp(3, -1.0, 2.0), item(4, 21, 6)]
        theirs = [home_item0(), item(1, 22, 6, z=3.0), item(2, 20, 2)]
        drain(a)
        a.mav.mission_count_send(1, 1, len(mine), 0)
        assert recv(a, "MISSION_REQUEST_INT").seq == 0
        a.mav.send(mine[0])
        assert recv(a, "MISSION_REQUEST_INT", lambda r: r.seq == 1) is not None
        drain(b)
        b.mav.send(theirs[1])  # the item the vehicle is waiting for, from the other address
        assert recv(b, "MISSION_ACK").type == M.MAV_MISSION_DENIED
        b.mav.mission_count_send(1, 1, len(theirs), 0)
        assert recv(b, "MISSION_ACK").type == M.MAV_MISSION_DENIED
        for it in mine[1:]:
            assert recv(a, "MISSION_REQUEST_INT", lambda r, q=it.seq: r.seq == q) is not None
            a.mav.send(it)
        assert recv(a, "MISSION_ACK").type == ACC
        assert fields(download(a)[1:]) == fields(mine[1:])
    finally:
        b.close()


# ----- issue item 6: legacy requests and SYSTEM_TIME ---------------------------------------------------------------


def test_legacy_request_gets_mission_item_and_system_time_is_streamed_and_requestable(sitl):
    m = sitl().gcs
    items = [home_item0(), item(1, 22, 6, z=1.5), wp(2, 1.0, 1.5), item(3, 21, 6)]
    assert upload(m, items).type == ACC
    drain(m)
    m.mav.mission_request_send(1, 1, 2, 0)
    legacy = recv(m, ["MISSION_ITEM", "MISSION_ITEM_INT"])
    assert legacy.get_type() == "MISSION_ITEM" and legacy.seq == 2
    assert abs(legacy.x - HOME_LAT) < 1e-5 and abs(legacy.y - lon_of_y(1.0)) < 1e-5 and legacy.z == 1.5  # degrees
    m.mav.mission_request_send(1, 1, 0, 0)
    home = recv(m, "MISSION_ITEM", lambda i: i.seq == 0)
    assert abs(home.x - HOME_LAT) < 1e-5 and abs(home.y - HOME_LON) < 1e-5 and home.z == HOME_ALT
    m.mav.mission_request_int_send(1, 1, 2, 0)
    modern = recv(m, ["MISSION_ITEM", "MISSION_ITEM_INT"])
    assert modern.get_type() == "MISSION_ITEM_INT" and (modern.x, modern.y) == (items[2].x, items[2].y)
    # SYSTEM_TIME: streamed at 1 Hz of sim time, and on request; Unix time from the wall clock at boot.
    stamps = [recv(m, "SYSTEM_TIME").time_boot_ms for _ in range(4)]
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert all(g > 0 and g % 1000 == 0 for g in gaps) and 1000 in gaps, gaps  # a lost packet skips a whole second
    assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_SYSTEM_TIME).result == OK
    st = recv(m, "SYSTEM_TIME")
    assert abs(st.time_unix_usec / 1e6 - time.time()) < 3600.0
