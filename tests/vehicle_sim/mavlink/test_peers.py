"""Stream peers, rate limits and the endpoint's tables: bounded, expiring, on a fake clock and real sockets."""

from __future__ import annotations

import math
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.harness import FakeClock
from vehicle_sim.mavlink.endpoint import Endpoint, LinkSpec
from vehicle_sim.mavlink.peers import PeerTable, RateLimiter

M = mavlink


def test_peer_table_is_bounded_and_expires():
    clock = FakeClock()
    peers = PeerTable(max_peers=2, timeout_s=10.0, now=clock)
    assert peers.heartbeat("a") and peers.heartbeat("b")
    assert not peers.heartbeat("c") and peers.refused == 1  # full of live peers: no eviction
    clock.advance(6.0)
    assert peers.heartbeat("a")  # a keeps its slot
    clock.advance(5.0)  # b last heard 11 s ago
    assert peers.active() == ["a"]
    assert peers.heartbeat("c") and sorted(peers.active()) == ["a", "c"]
    clock.advance(10.5)
    assert peers.active() == []


def test_rate_limiter_burst_refill_and_bounded_table():
    clock = FakeClock()
    limiter = RateLimiter(rate_hz=100.0, burst=10.0, max_sources=50, now=clock)
    assert all(limiter.allow("x") for _ in range(10))
    assert not limiter.allow("x") and limiter.dropped == 1
    assert limiter.allow("y")  # another source is unaffected
    clock.advance(0.0505)  # 5 tokens back
    assert sum(limiter.allow("x") for _ in range(10)) == 5
    for k in range(5000):  # many one-packet sources: the table never grows past its bound
        limiter.allow(("port", k))
        clock.advance(0.001)
        assert len(limiter) <= 50
    full = RateLimiter(rate_hz=100.0, burst=10.0, max_sources=3, now=clock)
    for k in range(3):
        full.allow(k)
    assert sum(full.allow(("stranger", k)) for k in range(20)) == 10  # strangers share one overflow bucket...
    assert all(full.allow("peer", known=True) for _ in range(10))  # ...a known peer keeps a bucket of its own


def _udp(payload: bytes, port: int, n: int) -> list[int]:
    """``payload`` from ``n`` new sockets (the kernel may hand a closed one's port out again); their ports."""
    ports = []
    for _ in range(n):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(payload, ("127.0.0.1", port))
            ports.append(s.getsockname()[1])
    return ports


def _drain(ep: Endpoint) -> list:
    out = []
    while True:
        got = ep.receive()
        if not got and not ep.receive():
            return out
        out += got


def test_garbage_and_one_heartbeat_sources_from_many_ports_leave_bounded_tables():
    clock = FakeClock()
    ep = Endpoint(
        [LinkSpec("udpin", "127.0.0.1", 0)],
        max_peers=4,
        limiter=RateLimiter(max_sources=256, now=clock),
        now=clock,
        parse_budget_s=math.inf,  # the tables are under test here, not the time budget
    )
    try:
        port = ep.local_ports()[0]
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        msgs, hb_ports = [], []
        for payload, n, is_heartbeat in (
            (b"\xfd\x09\x00\x00garbage-not-mavlink", 2000, False),
            (hb.pack(M.MAVLink(None, srcSystem=200, srcComponent=190)), 1500, True),
        ):
            for _ in range(n // 250):  # 250 new ports every 0.1 s of (fake) wall time
                sent = _udp(payload, port, 250)
                if is_heartbeat:
                    hb_ports += sent
                msgs += _drain(ep)
                clock.advance(0.1)
                assert len(ep.limiter) <= 256
        assert ep.stats.datagrams == 3500 and ep.stats.bad >= 2000 and len(msgs) == 1500
        admitted = list(dict.fromkeys(hb_ports))[:4]  # the first four addresses that heartbeated
        assert sorted(ep.peers.active()) == sorted((0, ("127.0.0.1", p)) for p in admitted)
        assert ep.peers.refused == sum(1 for p in hb_ports if p not in admitted)  # at most max_peers streamed to
        assert len(ep.limiter) <= 256
        clock.advance(11.0)
        assert ep.destinations() == []  # none of them kept heartbeating
    finally:
        ep.close()


def test_replies_go_to_the_asker_streams_to_heartbeating_peers_and_fixed_outputs():
    clock = FakeClock()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fixed_rx:
        fixed_rx.bind(("127.0.0.1", 0))
        ep = Endpoint(
            [LinkSpec("udpin", "127.0.0.1", 0), LinkSpec("udpout", "127.0.0.1", fixed_rx.getsockname()[1])], now=clock
        )
        try:
            port = ep.local_ports()[0]
            asker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            asker.bind(("127.0.0.1", 0))
            enc = M.MAVLink(None, srcSystem=250, srcComponent=190)
            asker.sendto(M.MAVLink_param_request_list_message(1, 1).pack(enc), ("127.0.0.1", port))
            ((msg, link),) = _drain(ep)
            assert link == (0, asker.getsockname())
            assert ep.destinations() == ep.fixed  # a request does not make a peer
            asker.sendto(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(enc), ("127.0.0.1", port))
            _drain(ep)
            assert ep.destinations() == [*ep.fixed, link]
            clock.advance(10.5)
            assert ep.destinations() == ep.fixed  # expired
            # The fixed output heartbeating back takes no peer slot.
            fixed_rx.sendto(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(enc), ("127.0.0.1", ep.local_ports()[1]))
            _drain(ep)
            assert len(ep.peers) == 0
            asker.close()
        finally:
            ep.close()
