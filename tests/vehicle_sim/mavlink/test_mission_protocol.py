"""The mission protocol as the spec (and ArduPilot's home-at-0) says, against the real SITL."""

from __future__ import annotations

import struct
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import (
    HOME_ALT,
    HOME_LAT,
    HOME_LON,
    command,
    download,
    drain,
    gcs_peer,
    home_item0,
    item,
    recv,
    upload,
    wp,
)

pytestmark = pytest.mark.slow

M = mavlink
ACC = M.MAV_MISSION_ACCEPTED


def mission_a():
    return [
        home_item0(),
        item(1, 22, 6, z=1.5),
        wp(2, 1.0, 1.5, hold_s=1.0, radius_m=0.2),
        item(3, 42703, 2, p1=2.0, p2=180.0),
        item(4, 178, 2, p1=1, p2=0.8),
        wp(5, -1.0, 2.0, frame=3),
        wp(6, 0.5, HOME_ALT + 1.0, frame=0),
        item(7, 21, 6),
    ]


def mission_b():
    return [home_item0(), item(1, 22, 6, z=1.0), wp(2, 2.0, 1.0), item(3, 20, 2)]


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0] if isinstance(v, float) else v


FIELDS = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z")


def assert_same(downloaded, uploaded):
    assert len(downloaded) == len(uploaded)
    for d, u in zip(downloaded[1:], uploaded[1:], strict=True):
        for f in FIELDS:
            assert f32(getattr(d, f)) == f32(getattr(u, f)), (d.seq, f)  # float fields travel as float32


def test_upload_download_round_trip_home_at_zero_and_clear(sitl):
    m = sitl().gcs
    assert download(m)[0].seq == 0 and len(download(m)) == 1  # no mission: home only, as ArduPilot
    items = mission_a()
    ack = upload(m, items)
    assert ack.type == ACC and (ack.target_system, ack.target_component) == (255, 190)
    got = download(m)
    assert_same(got, items)
    home = got[0]
    assert (home.x, home.y, home.z, home.frame) == (423601000, -710942000, HOME_ALT, 0)
    mc = recv(m, "MISSION_CURRENT")
    assert mc.total == len(items) - 1 and mc.mission_state == M.MISSION_STATE_NOT_STARTED
    # Legacy float MISSION_ITEM is accepted and stored as the INT form.
    legacy = [
        M.MAVLink_mission_item_message(1, 1, 0, 0, 16, 1, 1, 0, 0, 0, 0, HOME_LAT, HOME_LON, HOME_ALT),
        M.MAVLink_mission_item_message(1, 1, 1, 3, 22, 0, 1, 0, 0, 0, 0, 0, 0, 2.0),
        M.MAVLink_mission_item_message(1, 1, 2, 3, 16, 0, 1, 0, 0, 0, 0, HOME_LAT, HOME_LON, 2.0),
    ]
    assert upload(m, legacy).type == ACC
    got = download(m)
    assert len(got) == 3 and got[1].command == 22 and got[1].z == 2.0
    assert abs(got[2].x - int(HOME_LAT * 1e7)) <= 30 and abs(got[2].y - int(HOME_LON * 1e7)) <= 80  # float32 lat/lon
    # Clear, and an empty COUNT, both leave home only.
    m.mav.mission_clear_all_send(1, 1, 0)
    assert recv(m, "MISSION_ACK").type == ACC
    assert len(download(m)) == 1
    assert recv(m, "MISSION_CURRENT", lambda c: c.mission_state == M.MISSION_STATE_NO_MISSION).total == 65535
    assert upload(m, mission_b()).type == ACC
    m.mav.mission_count_send(1, 1, 0, 0)
    assert recv(m, "MISSION_ACK").type == ACC
    assert len(download(m)) == 1


def test_refusals_leave_the_old_mission_untouched(sitl):
    m = sitl().gcs
    old = mission_b()
    assert upload(m, old).type == ACC
    cases = [
        (item(2, 31000, 2), M.MAV_MISSION_UNSUPPORTED),  # unknown command
        (wp(2, 1.0, 1.0, frame=1), M.MAV_MISSION_UNSUPPORTED_FRAME),  # MAV_FRAME_LOCAL_NED
        (wp(2, 1.0, 1.0, frame=8), M.MAV_MISSION_UNSUPPORTED_FRAME),  # MAV_FRAME_BODY_NED
        (item(2, 16, 6, x=int((HOME_LAT + 0.01) * 1e7), y=int(HOME_LON * 1e7), z=1.0), M.MAV_MISSION_INVALID_PARAM5_X),
        (item(2, 42703, 2, p1=1.0, p2=270.0), M.MAV_MISSION_INVALID_PARAM2),
        (item(2, 177, 2, p1=9.0, p2=1.0), M.MAV_MISSION_INVALID_PARAM1),
    ]
    for bad, code in cases:
        items = [home_item0(), item(1, 22, 6, z=1.0), bad, item(3, 21, 6)]
        ack = upload(m, items)
        assert ack.type == code, (bad.command, bad.frame)
        assert_same(download(m), old)
    # Fence and rally: none stored yet; a rally upload is requested in its own type, and a mission command
    # offered as a rally point is refused, the mission untouched.
    drain(m)
    m.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    cnt = recv(m, "MISSION_COUNT")
    assert cnt.count == 0 and cnt.mission_type == M.MAV_MISSION_TYPE_FENCE
    m.mav.mission_count_send(1, 1, 3, M.MAV_MISSION_TYPE_RALLY)
    req = recv(m, "MISSION_REQUEST_INT")
    assert (req.seq, req.mission_type) == (0, M.MAV_MISSION_TYPE_RALLY)
    m.mav.mission_item_int_send(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, int(HOME_LAT * 1e7), int(HOME_LON * 1e7), 2.0, 2)
    ack = recv(m, "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_UNSUPPORTED and ack.mission_type == M.MAV_MISSION_TYPE_RALLY
    m.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    assert recv(m, "MISSION_ACK").type == ACC
    assert_same(download(m), old)
    # Too many items.
    m.mav.mission_count_send(1, 1, 5000, 0)
    assert recv(m, "MISSION_ACK").type == M.MAV_MISSION_NO_SPACE


def test_staging_buffer_aborted_upload_and_retries(sitl):
    m = sitl().gcs
    old = mission_b()
    assert upload(m, old).type == ACC
    new = mission_a()
    drain(m)
    m.mav.mission_count_send(1, 1, len(new), 0)
    r0 = recv(m, "MISSION_REQUEST_INT")
    assert r0.seq == 0 and (r0.target_system, r0.target_component) == (255, 190)
    # Duplicate COUNT at seq 0: item 0 requested again.
    m.mav.mission_count_send(1, 1, len(new), 0)
    assert recv(m, "MISSION_REQUEST_INT").seq == 0
    m.mav.send(new[0])
    assert recv(m, "MISSION_REQUEST_INT", lambda r: r.seq == 1) is not None
    # Out of order: item 3 when 1 is expected is dropped; 1 is (re-)requested.
    m.mav.send(new[3])
    r = recv(m, "MISSION_REQUEST_INT")
    assert r.seq == 1
    # No answer: re-requested on the vehicle's timeout (wall time), then given up with CANCELLED.
    t0 = time.monotonic()
    again = recv(m, "MISSION_REQUEST_INT", lambda r: r.seq == 1)
    assert again is not None
    ack = recv(m, "MISSION_ACK", timeout=12)
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED and time.monotonic() - t0 > 2.0
    # Old mission intact.
    assert_same(download(m), old)
    # A GCS-side cancel mid-upload also leaves it intact.
    m.mav.mission_count_send(1, 1, len(new), 0)
    assert recv(m, "MISSION_REQUEST_INT").seq == 0
    m.mav.send(new[0])
    assert recv(m, "MISSION_REQUEST_INT", lambda r: r.seq == 1) is not None
    m.mav.mission_ack_send(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0)
    time.sleep(0.3)
    assert_same(download(m), old)
    # Final item sent again after the ACK (our ACK "lost"): ACCEPTED re-sent, mission replaced once.
    assert upload(m, new).type == ACC
    drain(m)
    m.mav.send(new[-1])
    assert recv(m, "MISSION_ACK").type == ACC
    assert_same(download(m), new)
    # A late duplicate of an earlier item of that upload (a lossy link) is ignored: no error ACK.
    drain(m)
    m.mav.send(new[2])
    assert recv(m, "MISSION_ACK", timeout=0.5) is None
    assert_same(download(m), new)


def test_second_ground_station_is_denied_during_an_upload(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0")
    m = s.gcs
    other = gcs_peer(s.ports()[1], 254, 191)
    try:
        assert recv(other, "HEARTBEAT") is not None
        new = mission_a()
        m.mav.mission_count_send(1, 1, len(new), 0)
        assert recv(m, "MISSION_REQUEST_INT").seq == 0
        other.mav.mission_count_send(1, 1, 2, 0)
        ack = recv(other, "MISSION_ACK", lambda a: a.target_system == 254)
        assert ack.type == M.MAV_MISSION_DENIED
        other.mav.mission_request_list_send(1, 1, 0)
        assert recv(other, "MISSION_ACK", lambda a: a.target_system == 254).type == M.MAV_MISSION_DENIED
        # The first GCS's upload is unaffected.
        for it in new:
            req = recv(m, "MISSION_REQUEST_INT", lambda r, s=it.seq: r.seq == s and r.target_system == 255)
            assert req is not None
            m.mav.send(it)
        assert recv(m, "MISSION_ACK", lambda a: a.target_system == 255).type == ACC
    finally:
        other.close()


def test_set_current_and_download_requests(sitl):
    m = sitl().gcs
    items = mission_a()
    assert upload(m, items).type == ACC
    ack = command(m, M.MAV_CMD_DO_SET_MISSION_CURRENT, 3)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert recv(m, "MISSION_CURRENT", lambda c: c.seq == 3) is not None
    m.mav.mission_set_current_send(1, 1, 5)
    assert recv(m, "MISSION_CURRENT", lambda c: c.seq == 5) is not None
    hb = recv(m, "HEARTBEAT")
    assert hb.custom_mode == 5  # MISSION_SET_CURRENT does not change the mode
    assert command(m, M.MAV_CMD_DO_SET_MISSION_CURRENT, 99).result == M.MAV_RESULT_DENIED
    # Any in-range seq may be requested, in any order; out of range is INVALID_SEQUENCE.
    drain(m)
    m.mav.mission_request_int_send(1, 1, 4, 0)
    assert recv(m, "MISSION_ITEM_INT").seq == 4
    m.mav.mission_request_send(1, 1, 2, 0)  # legacy request answered with the legacy (float) MISSION_ITEM
    assert recv(m, "MISSION_ITEM").seq == 2
    m.mav.mission_request_int_send(1, 1, 50, 0)
    assert recv(m, "MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE
