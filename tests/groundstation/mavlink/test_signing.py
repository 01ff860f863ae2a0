"""MAVLink 2 signing on the ground station's link, against a pymavlink peer that signs with the same (or another)
key over real loopback UDP; keys and key files as MAVProxy derives and a user stores them."""

from __future__ import annotations

import os
import socket
import stat
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from MAVProxy.modules.mavproxy_signing import SigningModule
from pymavlink import mavutil

from groundstation.cli.signing_key import write_key_file
from groundstation.mavlink.link import Link, LinkTimeout
from groundstation.wire.dialect import mavlink
from tests.groundstation.waiting import eventually
from vehicle_sim.protocol.signing import (
    SIGNING_EPOCH_UNIX_S,
    Signing,
    SigningKeyError,
    key_from_passphrase,
    parse_signing_key,
    read_key_file,
)

PASSPHRASE = "correct horse battery staple"


class Peer:
    """A vehicle (sysid 1, compid 1) on udpin that heartbeats at 5 Hz and ACKs every COMMAND_LONG; signed with
    ``key`` (rejecting every unsigned packet) or unsigned when key is None. Keeps every raw packet it sends."""

    def __init__(self, key: bytes | None) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=1, dialect="ardupilotmega"
        )
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, link_id=0)
        self.port = self.conn.port.getsockname()[1]
        self.sent: list[bytes] = []
        self.commands: list[int] = []
        self.conn.mav.set_send_callback(lambda m: self.sent.append(bytes(m.get_msgbuf())))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            if self.conn.clients and time.monotonic() >= next_hb:
                self.conn.mav.heartbeat_send(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mavlink.MAV_STATE_STANDBY
                )
                next_hb = time.monotonic() + 0.2
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is not None and msg.get_type() == "COMMAND_LONG":
                self.commands.append(msg.command)
                self.conn.mav.command_ack_send(msg.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


@pytest.fixture
def peers():  # noqa: ANN201
    made: list[Peer] = []

    def make(key: bytes | None) -> Peer:
        made.append(Peer(key))
        return made[-1]

    yield make
    for p in made:
        p.close()


def signing_timestamp(packet: bytes) -> int:
    low, high = struct.unpack("<IH", packet[-12:-6])
    return low | high << 32


def test_key_is_mavproxys_sha256_of_the_passphrase() -> None:
    assert key_from_passphrase(PASSPHRASE) == SigningModule.passphrase_to_key(None, PASSPHRASE)
    assert len(key_from_passphrase(PASSPHRASE)) == 32
    with pytest.raises(SigningKeyError):
        key_from_passphrase("")


def test_key_file_is_written_0600_and_read_back_and_open_files_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "gcs.key"
    key = key_from_passphrase(PASSPHRASE)
    write_key_file(path, key)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert read_key_file(path) == key and parse_signing_key(f"@{path}") == key
    assert parse_signing_key(PASSPHRASE) == key
    words = tmp_path / "words.key"
    words.write_text(PASSPHRASE + "\n")
    os.chmod(words, 0o600)
    assert read_key_file(words) == key  # a passphrase in the file, as vehicle-sim reads it too
    os.chmod(path, 0o644)
    with pytest.raises(SigningKeyError, match=r"gcs.key: permissions 0644 are too open"):
        read_key_file(path)
    with pytest.raises(SigningKeyError, match="cannot read key file"):
        read_key_file(tmp_path / "missing.key")


def test_gcs_signing_key_command_writes_a_private_key_file(tmp_path: Path) -> None:
    out = tmp_path / "k"
    proc = subprocess.run(
        [sys.executable, "-m", "groundstation.cli.main", "signing-key", PASSPHRASE, "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    assert bytes.fromhex(out.read_text().strip()) == SigningModule.passphrase_to_key(None, PASSPHRASE)


def test_signed_link_talks_to_a_signed_peer_with_increasing_timestamps(peers) -> None:  # noqa: ANN001
    key = key_from_passphrase(PASSPHRASE)
    peer = peers(key)
    t_setup = time.time()
    with Link.connect(peer.url, timeout_s=10, signing=Signing(key, link_id=3)) as link:
        link.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
        stats = link.signing_stats()
        sent = []
        link.tlog = None
        for _ in range(3):
            msg = link.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)
            link.send(msg)
            sent.append(bytes(msg.get_msgbuf()))
    assert peer.commands == [mavlink.MAV_CMD_REQUEST_MESSAGE]
    assert peer.conn.mav.signing.goodsig_count > 0 and peer.conn.mav.signing.reject_count == 0
    assert stats is not None and stats["good"] > 0 and stats["rejected"] == 0
    assert all(p[2] & mavlink.MAVLINK_IFLAG_SIGNED and p[-13] == 3 for p in sent)  # signed, our link id
    stamps = [signing_timestamp(p) for p in sent]
    assert stamps == sorted(set(stamps))
    assert stamps[0] >= int((t_setup - SIGNING_EPOCH_UNIX_S) * 1e5)


@pytest.mark.parametrize("peer_key", [None, key_from_passphrase("another passphrase")], ids=["unsigned", "wrong-key"])
def test_unsigned_or_wrongly_signed_vehicle_is_not_heard(peers, peer_key: bytes | None) -> None:  # noqa: ANN001
    peer = peers(peer_key)
    link = Link(peer.url, signing=Signing(key_from_passphrase(PASSPHRASE)))
    try:
        with pytest.raises(LinkTimeout, match="no vehicle heartbeat"):
            link.discover(timeout_s=1.5)
        stats = link.signing_stats()
        assert stats is not None and stats["rejected"] > 0 and stats["good"] == 0
    finally:
        link.close()
    assert peer.commands == []


def test_replayed_and_forged_packets_are_dropped_and_do_not_lock_the_stream(peers) -> None:  # noqa: ANN001
    key = key_from_passphrase(PASSPHRASE)
    peer = peers(key)
    with Link.connect(peer.url, timeout_s=10, signing=Signing(key)) as link:
        own_port = link._conn.port.getsockname()[1]

        def heartbeats() -> list[bytes]:
            return [p for p in list(peer.sent) if p[7] | p[8] << 8 | p[9] << 16 == mavlink.MAVLINK_MSG_ID_HEARTBEAT]

        assert eventually(lambda: len(heartbeats()) >= 2)
        old_heartbeat = heartbeats()[0]
        forged = bytearray(peer.sent[-1])
        far_future = signing_timestamp(bytes(forged)) + 10**12
        forged[-12:-6] = struct.pack("<IH", far_future & 0xFFFFFFFF, far_future >> 32)
        forged[-6:] = b"\x00" * 6  # no valid signature
        time.sleep(0.5)
        before = link.signing_stats()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
            attacker.sendto(old_heartbeat, ("127.0.0.1", own_port))
            attacker.sendto(bytes(forged), ("127.0.0.1", own_port))
        assert eventually(lambda: link.signing_stats()["rejected"] >= before["rejected"] + 2)
        # the genuine vehicle is still heard after the forged far-future timestamp
        n = link.rx_from_vehicle
        assert eventually(lambda: link.rx_from_vehicle > n)
        link.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))


def test_a_reopened_signed_link_keeps_signing_and_its_replay_protection(peers) -> None:  # noqa: ANN001
    key = key_from_passphrase(PASSPHRASE)
    peer = peers(key)
    with Link.connect(peer.url, timeout_s=10, signing=Signing(key)) as link:
        streams_before = dict(link.mav.signing.stream_timestamps)
        link.reopen()
        assert link.reopens == 1
        assert set(streams_before) <= set(link.mav.signing.stream_timestamps)  # the streams seen are kept
        link.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
        n = link.rx_from_vehicle
        assert eventually(lambda: link.rx_from_vehicle > n + 2)
    assert peer.conn.mav.signing.reject_count == 0
