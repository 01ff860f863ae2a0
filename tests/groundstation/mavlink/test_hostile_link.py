"""The link under hostile UDP input: each datagram is parsed on its own, and packets claiming the vehicle's ids
from another address are dropped; the seeded fuzz campaign of benchmarks/fuzz_gcs_link.py against the SITL."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from groundstation.mavlink.link import Link
from groundstation.wire.dialect import mavlink
from tests.groundstation.waiting import eventually

ROOT = Path(__file__).resolve().parents[3]


class Beacon:
    """A vehicle (1, 1) on udpin that only heartbeats, at 10 Hz."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=1, dialect="ardupilotmega"
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.conn.recv_match(blocking=True, timeout=0.1)
            if self.conn.clients:
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 4)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


def test_spoofed_vehicle_packets_and_split_frames_are_dropped() -> None:
    beacon = Beacon()
    try:
        with (
            Link.connect(f"udpout:127.0.0.1:{beacon.conn.port.getsockname()[1]}", timeout_s=10) as link,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker,
            link.subscribe({"HEARTBEAT", "STATUSTEXT"}) as sub,
        ):
            own = link._conn.port.getsockname()
            spoof = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            fake_hb = mavlink.MAVLink_heartbeat_message(2, 3, 128, 9, 4, 3).pack(spoof)  # "armed, LAND"
            text = mavlink.MAVLink_statustext_message(2, b"Crash", 0, 0).pack(spoof)
            attacker.sendto(fake_hb, own)
            attacker.sendto(text[:7], own)  # the first half of a frame...
            assert eventually(lambda: link.rx_spoofed >= 1)
            # ...must not swallow the next datagram (the vehicle's heartbeats keep arriving intact)
            n = link.rx_from_vehicle
            assert eventually(lambda: link.rx_from_vehicle >= n + 3)
            time.sleep(0.3)
            seen = []
            while (msg := sub.get(0.0)) is not None:
                seen.append(msg)
            assert seen and all(m.get_type() == "HEARTBEAT" and m.custom_mode == 4 for m in seen)
            assert link.rx_errors == 0
    finally:
        beacon.close()


@pytest.mark.slow
def test_seeded_fuzz_campaign_against_the_sitl() -> None:
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "fuzz_gcs_link.py"),
            "--packets",
            "3000",
            "--items",
            "20",
            "--sources",
            "50",
            "--rate",
            "1500",
            "--seed",
            "7",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["packets"] == 3000 and set(out["by_kind"]) >= {"random", "spoof", "truncated", "bad_crc"}
    assert out["exceptions_escaping"] == 0, out
    assert out["uploads"] >= 1 and out["upload_verified"], out
    assert out["link"]["rx_spoofed"] > 0 and out["link"]["rx_bad"] > 0


def test_a_listening_link_answers_the_vehicle_only() -> None:
    """udpin: the vehicle sends to us first; our commands go to it and not to another sender on the port."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    link = Link(f"udpin:127.0.0.1:{port}")
    vehicle = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="ardupilotmega"
    )
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    stranger.settimeout(0.2)
    stop = threading.Event()
    commands: list[int] = []

    def serve() -> None:
        while not stop.is_set():
            vehicle.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 4)
            msg = vehicle.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.1)
            if msg is not None:
                commands.append(msg.command)
                vehicle.mav.command_ack_send(msg.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)

    server = threading.Thread(target=serve, daemon=True)
    server.start()
    try:
        stranger.sendto(
            mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 9, 9)), ("127.0.0.1", port)
        )
        link.discover(timeout_s=10)
        link.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
        assert commands == [mavlink.MAV_CMD_REQUEST_MESSAGE]
        with pytest.raises(socket.timeout):
            while True:  # nothing of ours reaches the stranger
                data = stranger.recv(65535)
                assert data is None
    finally:
        stop.set()
        server.join(2)
        link.close()
        vehicle.close()
        stranger.close()
