"""MAVLink intake bounded by frames, not datagrams: the frame scanner, and the endpoint's per-source, shared and
per-datagram frame budgets on a real socket with a fake clock."""

from __future__ import annotations

import math
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.harness import FakeClock
from vehicle_sim.mavlink.endpoint import MAX_FRAMES_PER_DATAGRAM, Endpoint, LinkSpec
from vehicle_sim.mavlink.peers import DEFAULT_BURST, DEFAULT_RATE_HZ, STRANGER_RATE_HZ, RateLimiter
from vehicle_sim.protocol.intake import scan_frames

M = mavlink


def _frame(sysid: int = 200, msg=None, v1: bool = False) -> bytes:
    msg = msg or M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3)
    enc = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
    if v1:
        enc.WIRE_PROTOCOL_VERSION = "1.0"
    return msg.pack(enc, force_mavlink1=v1)


def test_scan_counts_mavlink1_and_2_frames_signed_or_not_and_skips_garbage():
    hb2, hb1 = _frame(), _frame(v1=True)
    signed = bytearray(hb2)
    signed[2] |= 0x01  # incompat flag "signed": 13 more bytes follow the CRC
    signed += bytes(13)
    data = b"junk" + hb2 + hb1 + b"\x00\x01" + bytes(signed) + hb2
    assert scan_frames(data, 100) == (4, len(data))
    assert scan_frames(data, 2) == (2, 4 + len(hb2) + len(hb1))  # cut just after the second frame
    assert scan_frames(data, 0) == (0, 0)
    assert scan_frames(b"no magic at all", 10) == (0, len(b"no magic at all"))
    assert scan_frames(hb2[:2], 10) == (1, 2)  # a header cut off by the datagram counts: it costs an attempt
    assert scan_frames(hb2 + hb2[:5], 10) == (2, len(hb2) + 5)


def _endpoint(clock: FakeClock) -> Endpoint:
    return Endpoint(
        [LinkSpec("udpin", "127.0.0.1", 0)], limiter=RateLimiter(now=clock), now=clock, parse_budget_s=math.inf
    )


def _send(sock: socket.socket, ep: Endpoint, data: bytes) -> list:
    sock.sendto(data, ("127.0.0.1", ep.local_ports()[0]))
    got = []
    for _ in range(20):
        more = ep.receive()
        got += more
        if more:
            break
    return got


def test_a_datagram_packed_with_frames_is_cut_to_the_per_datagram_limit():
    clock = FakeClock()
    ep = _endpoint(clock)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        got = _send(s, ep, _frame() * 2500)  # 2,500 heartbeats in one datagram (issue #23's flood)
        assert len(got) == MAX_FRAMES_PER_DATAGRAM
        assert ep.stats.truncated == 1 and ep.stats.frames_dropped == 1  # counted by the first frame of the tail
        clock.advance(10.0)
        assert len(_send(s, ep, _frame() * MAX_FRAMES_PER_DATAGRAM)) == MAX_FRAMES_PER_DATAGRAM  # exactly the limit
    ep.close()


def test_a_strangers_frames_are_charged_frame_by_frame_to_the_shared_budget():
    clock = FakeClock()
    ep = _endpoint(clock)
    per = MAX_FRAMES_PER_DATAGRAM
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        parsed = sum(len(_send(s, ep, _frame() * per)) for _ in range(20))  # 20 x 256 frames, no time passes
    budget = int(min(DEFAULT_BURST, STRANGER_RATE_HZ))
    assert parsed == budget  # 2,000 frames, then nothing (were it datagrams, all 5,120 would have been parsed)
    assert ep.stats.dropped >= 1
    ep.close()


def test_each_source_has_its_own_frame_rate_and_the_budget_refills():
    clock = FakeClock()
    ep = _endpoint(clock)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        assert len(_send(gcs, ep, _frame(255, hb))) == 1  # a ground station: a peer now, its own budget
        parsed = sum(len(_send(gcs, ep, _frame(255, hb) * 200)) for _ in range(12))
        assert parsed == DEFAULT_BURST - 1  # 2,000 frames at once (one already spent)
        clock.advance(0.5)  # half a second: DEFAULT_RATE_HZ / 2 frames back
        parsed = sum(len(_send(gcs, ep, _frame(255, hb) * 200)) for _ in range(4))
        assert parsed == int(DEFAULT_RATE_HZ * 0.5)
    ep.close()
