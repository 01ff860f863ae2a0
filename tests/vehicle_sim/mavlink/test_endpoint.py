"""Discovery, identity, commands, parameters, stream rates and robustness over real UDP."""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import command, drain, gcs_peer, recv, set_param

pytestmark = pytest.mark.slow

M = mavlink


def test_identity_capabilities_and_home(sitl):
    s = sitl()
    m = s.gcs
    hb = recv(m, "HEARTBEAT")
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_header().mlen >= 0 and m.mavlink20()
    for cmd, p1 in ((M.MAV_CMD_REQUEST_MESSAGE, 148), (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)):
        drain(m)
        ack = command(m, cmd, p1)
        assert ack.result == M.MAV_RESULT_ACCEPTED and (ack.target_system, ack.target_component) == (255, 190)
        av = recv(m, "AUTOPILOT_VERSION")
        need = (
            M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        )
        assert av.capabilities & need == need
        fence_rally = M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        assert av.capabilities & fence_rally == fence_rally  # fence and rally items are stored and enforced
    for cmd, p1 in ((M.MAV_CMD_GET_HOME_POSITION, 0), (M.MAV_CMD_REQUEST_MESSAGE, 242)):
        assert command(m, cmd, p1).result == M.MAV_RESULT_ACCEPTED
        home = recv(m, "HOME_POSITION")
        assert (home.latitude, home.longitude, home.altitude) == (423601000, -710942000, 10000)
    assert command(m, M.MAV_CMD_REQUEST_MESSAGE, 9999).result == M.MAV_RESULT_DENIED
    assert command(m, M.MAV_CMD_DO_SET_ROI_LOCATION).result == M.MAV_RESULT_UNSUPPORTED
    assert command(m, 31999).result == M.MAV_RESULT_UNSUPPORTED
    # COMMAND_INT is answered too.
    m.mav.command_int_send(1, 1, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 148, 0, 0, 0, 0, 0, 0)
    assert recv(m, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_ACCEPTED
    # Default telemetry is all there.
    for t in (
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "SYS_STATUS",
        "EXTENDED_SYS_STATE",
        "VFR_HUD",
        "MISSION_CURRENT",
        "GPS_RAW_INT",
    ):
        assert recv(m, t) is not None, t
    es = recv(m, "EXTENDED_SYS_STATE")
    assert es.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    gpi = recv(m, "GLOBAL_POSITION_INT")
    assert gpi.lat == 423601000 and abs(gpi.lon - (-710942000)) < 5 and abs(gpi.relative_alt) < 20


def test_parameters_list_read_set_and_refusals(sitl):
    s = sitl()
    m = s.gcs
    m.mav.param_request_list_send(1, 1)
    seen = {}
    while True:
        pv = recv(m, "PARAM_VALUE", timeout=3)
        if pv is None:
            break
        seen[pv.param_index] = pv
        if len(seen) == pv.param_count:
            break
    count = next(iter(seen.values())).param_count
    assert len(seen) == count and sorted(seen) == list(range(count))
    names = {v.param_id for v in seen.values()}
    assert {
        "FENCE_RADIUS",
        "FENCE_ALT_MAX",
        "FENCE_ENABLE",
        "FENCE_TYPE",
        "FENCE_ACTION",
        "SIM_SPEEDUP",
        "WPNAV_SPEED",
        "DISARM_DELAY",
    } <= names
    assert all(v.param_count == count for v in seen.values())
    # Read by name and by index agree.
    m.mav.param_request_read_send(1, 1, b"FENCE_RADIUS", -1)
    by_name = recv(m, "PARAM_VALUE", lambda v: v.param_id == "FENCE_RADIUS")
    m.mav.param_request_read_send(1, 1, b"", by_name.param_index)
    by_index = recv(m, "PARAM_VALUE", lambda v: v.param_index == by_name.param_index)
    assert by_index.param_id == "FENCE_RADIUS" and by_index.param_value == by_name.param_value == 10.0
    # Set: acknowledged with the new value; out of range: refused, old value re-sent, STATUSTEXT.
    assert set_param(m, "FENCE_RADIUS", 7.5).param_value == 7.5
    drain(m)
    pv = set_param(m, "FENCE_RADIUS", -3.0)
    assert pv.param_value == 7.5
    assert recv(m, "STATUSTEXT", lambda t: "refused" in t.text) is not None
    pv = set_param(m, "DISARM_DELAY", 2.5, M.MAV_PARAM_TYPE_INT8)
    assert pv.param_value == 10.0  # integer parameter: fractional value refused
    drain(m)
    m.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert recv(m, "STATUSTEXT", lambda t: "unknown" in t.text) is not None
    assert recv(m, "PARAM_VALUE", lambda v: v.param_id == "NO_SUCH_PARAM", timeout=1.0) is None


def _attitude_period_ms(m, n=6):
    drain(m)
    ts = []
    while len(ts) < n:
        a = recv(m, "ATTITUDE")
        ts.append(a.time_boot_ms)
    d = [b - a for a, b in zip(ts, ts[1:], strict=False)]
    return sorted(d)[len(d) // 2]


def test_message_interval_and_data_stream(sitl):
    s = sitl(speedup="5")
    m = s.gcs
    assert _attitude_period_ms(m) == 100  # default 10 Hz, sim time
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 40000).result == M.MAV_RESULT_ACCEPTED
    assert _attitude_period_ms(m) == 40
    ack = command(m, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert recv(m, "MESSAGE_INTERVAL").interval_us == 40000
    m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 2, 1)
    assert _attitude_period_ms(m) == 500
    m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0)
    drain(m)
    assert recv(m, "ATTITUDE", timeout=1.5) is None
    assert recv(m, "HEARTBEAT") is not None  # heartbeats are not a data stream
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0).result == M.MAV_RESULT_ACCEPTED
    assert _attitude_period_ms(m) == 100  # 0 = back to the default
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000).result == M.MAV_RESULT_DENIED


def test_garbage_bad_crc_and_wrong_target_are_survived(sitl):
    s = sitl()
    m = s.gcs
    port = s.ports()[0]
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.sendto(b"\x00\xff garbage \xfd\xfe" * 20, ("127.0.0.1", port))
    enc = M.MAVLink(None, srcSystem=250, srcComponent=190)
    good = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(enc)
    bad = bytearray(good)
    bad[-1] ^= 0xFF  # CRC broken
    raw.sendto(bytes(bad), ("127.0.0.1", port))
    raw.sendto(bytes(good[: len(good) // 2]), ("127.0.0.1", port))  # truncated
    unknown = bytearray(good)
    unknown[7:10] = (60000).to_bytes(3, "little")  # an id this dialect does not know
    raw.sendto(bytes(unknown), ("127.0.0.1", port))
    raw.close()
    # Wrong target system / component: ignored (no ACK).
    drain(m)
    m.mav.command_long_send(7, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    m.mav.command_long_send(1, 42, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    assert recv(m, "COMMAND_ACK", timeout=1.5) is None
    # Still alive and answering; target 0 (broadcast) is accepted.
    m.mav.command_long_send(0, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    assert recv(m, "COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    assert s.proc.poll() is None


def test_udpin_serves_two_ground_stations_and_replies_to_each(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0", connect_gcs=False)
    port = s.ports()[0]
    links = []
    try:
        for sysid, compid in ((255, 190), (254, 191)):
            links.append(gcs_peer(port, sysid, compid))
        for out in links:
            assert recv(out, "HEARTBEAT") is not None  # both learned as peers
        for out, ids in ((links[0], (255, 190)), (links[1], (254, 191))):
            out.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
            ack = recv(out, "COMMAND_ACK")
            assert (ack.target_system, ack.target_component) == ids
    finally:
        for out in links:
            out.close()
