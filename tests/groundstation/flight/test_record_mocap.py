"""`gcs record` from a motion-capture stream (ATT_POS_MOCAP, no rates) writes a CSV that `gcs learn` reads.

The vehicle here is a real UDP peer speaking MAVLink as a mocap bridge does: heartbeats, ATT_POS_MOCAP at
50 Hz, COMMAND_ACK to the stream requests."""

from __future__ import annotations

import math
import socket
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.flight.record import record_demonstration
from groundstation.ingest.planar import load_demonstration, read_csv
from groundstation.mavlink.link import Link


def _mocap_bridge(sock: socket.socket, stop: threading.Event) -> None:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    sock.settimeout(0.02)
    peer = None
    t0 = time.monotonic()
    next_hb = 0.0
    while not stop.is_set():
        try:
            data, addr = sock.recvfrom(4096)
            peer = addr
            for msg in mav.parse_buffer(data) or []:
                if msg.get_type() == "COMMAND_LONG":
                    sock.sendto(mav.command_ack_encode(msg.command, mavlink.MAV_RESULT_ACCEPTED).pack(mav), peer)
        except (TimeoutError, mavlink.MAVError):
            pass
        if peer is None:
            continue
        t = time.monotonic() - t0
        if t >= next_hb:
            hb = mav.heartbeat_encode(
                mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, mavlink.MAV_STATE_STANDBY
            )
            sock.sendto(hb.pack(mav), peer)
            next_hb = t + 0.5
        roll = 0.5 * t
        q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
        sock.sendto(mav.att_pos_mocap_encode(int(t * 1e6), q, 0.0, 0.4 * t, -1.5).pack(mav), peer)


def test_a_mocap_recording_has_no_rate_columns_and_learns(tmp_path: Path) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    stop = threading.Event()
    bridge = threading.Thread(target=_mocap_bridge, args=(sock, stop), daemon=True)
    bridge.start()
    out = tmp_path / "mocap.csv"
    try:
        link = Link.connect(f"udpout:127.0.0.1:{sock.getsockname()[1]}", timeout_s=10.0)
        try:
            summary = record_demonstration(link, out, duration_s=2.0, until_text=None, progress=lambda _: None)
        finally:
            link.close()
    finally:
        stop.set()
        bridge.join(5.0)
        sock.close()
    assert summary["samples"] >= 20
    assert out.read_text().splitlines()[0] == "t,y,z,theta"
    raw = read_csv(out)
    assert raw.vel is None and np.all(np.isfinite(raw.pose))
    demo = load_demonstration(out)  # rates estimated by the reader
    inner = slice(3, -3)
    np.testing.assert_allclose(demo.vel[inner, 0], 0.4, atol=0.05)
    np.testing.assert_allclose(demo.vel[inner, 2], 0.5, atol=0.05)
