"""The ground station's receiver bounded by frames: a stranger's datagram packed with thousands of frames, or a
stream of them, is cut to its budget; the vehicle's own packets are not limited."""

from __future__ import annotations

import socket
import time

from groundstation.mavlink.link import FOREIGN_BURST, MAX_FRAMES_PER_DATAGRAM, Link
from groundstation.wire.dialect import mavlink


def _heartbeats(n: int, sysid: int = 42) -> bytes:
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3)
    return bytes(hb.pack(enc)) * n


def _wait(cond, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def test_a_packed_datagram_from_a_stranger_is_parsed_only_up_to_the_limit():
    link = Link("udpin:127.0.0.1:0", heartbeat_hz=0)
    try:
        port = link._conn.port.getsockname()[1]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(_heartbeats(2500), ("127.0.0.1", port))
            assert _wait(lambda: link.rx_frames_dropped >= 1)
            assert _wait(lambda: link.rx_packets == MAX_FRAMES_PER_DATAGRAM)
            # the same source keeps sending: its budget (FOREIGN_BURST frames at once) runs out
            for _ in range(20):
                s.sendto(_heartbeats(MAX_FRAMES_PER_DATAGRAM), ("127.0.0.1", port))
            assert _wait(lambda: link.rx_packets >= FOREIGN_BURST - 300)
            time.sleep(0.3)
            # 21 x 256 frames offered in well under a second; about FOREIGN_BURST plus the refill parsed
            assert link.rx_packets < 21 * MAX_FRAMES_PER_DATAGRAM - 1000, link.rx_packets
    finally:
        link.close()
