"""MAVLink 2 signing on the real SITL subprocess: unsigned, wrongly signed, MAVLink 1, replayed and forged packets
are refused; SETUP_SIGNING installs and removes a key; key files."""

from __future__ import annotations

import hashlib
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import command, drain, gcs_peer, raw_spoofing_socket, recv, send_spoofed

pytestmark = pytest.mark.slow
M = mavlink
OK = M.MAV_RESULT_ACCEPTED
PASSPHRASE = "correct horse battery staple"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()  # MAVProxy's "signing setup" key, computed independently
EPOCH = 1420070400


def stamp(offset_s: float = 0.0) -> int:
    return int((time.time() + offset_s - EPOCH) * 1e5)


def signed_bytes(msg, key: bytes, timestamp: int, link_id: int, sysid: int = 250, compid: int = 190) -> bytes:
    enc = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    enc.signing.secret_key, enc.signing.sign_outgoing = key, True
    enc.signing.timestamp, enc.signing.link_id = timestamp, link_id
    return msg.pack(enc)


def request_av():
    return M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
    )


def acks(sock: socket.socket, window_s: float, key: bytes | None = KEY) -> int:
    """COMMAND_ACKs from the vehicle that ``sock`` receives within ``window_s`` (signature checked with ``key``)."""
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    parser.signing.secret_key = key
    n = 0
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        try:
            data = sock.recv(65535)
        except TimeoutError:
            continue
        n += sum(1 for m in parser.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK")
    return n


def test_only_correctly_signed_mavlink2_packets_are_obeyed_and_telemetry_is_signed(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--signing-key", PASSPHRASE)
    observer = s.gcs
    observer.setup_signing(KEY, sign_outgoing=True)  # verifies what it receives from now on
    drain(observer)
    hb = recv(observer, "HEARTBEAT")
    assert hb is not None and hb._signed  # the vehicle signs with the same key
    port = s.ports()[1]
    unsigned, right = gcs_peer(port, 251), gcs_peer(port, 253)
    wrong = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    wrong.bind(("127.0.0.1", 0))
    wrong.settimeout(0.2)
    try:
        right.setup_signing(KEY, sign_outgoing=True)
        assert recv(right, "ATTITUDE") is not None  # its signed heartbeat made it a peer
        assert command(right, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == OK
        assert command(unsigned, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION, timeout=2.0) is None
        assert recv(unsigned, ["HEARTBEAT", "ATTITUDE"], timeout=1.0) is None  # its heartbeats admit nothing
        bad_key = hashlib.sha256(b"wrong").digest()
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        for msg in (hb, request_av()):
            wrong.sendto(signed_bytes(msg, bad_key, stamp(), link_id=5, sysid=252), ("127.0.0.1", port))
        assert acks(wrong, 2.0, key=None) == 0  # key=None: any ACK at all would count
        # MAVLink 1 cannot carry a signature: refused even from the key holder.
        right.mav.command_long_send(
            1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0, force_mavlink1=True
        )
        assert recv(right, "COMMAND_ACK", timeout=2.0) is None
        # ...and unsigned commands really change nothing.
        unsigned.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
        time.sleep(1.0)
        drain(observer)
        assert recv(observer, "HEARTBEAT").custom_mode == 5  # still LOITER
    finally:
        unsigned.close()
        right.close()
        wrong.close()


def test_replayed_stale_and_forged_packets_are_rejected(sitl):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--signing-key", PASSPHRASE)
    port = s.ports()[1]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    try:
        first = signed_bytes(request_av(), KEY, stamp(), link_id=3)
        sock.sendto(first, ("127.0.0.1", port))
        assert acks(sock, 1.5) == 1
        sock.sendto(first, ("127.0.0.1", port))  # the same packet again: a replay
        assert acks(sock, 1.5) == 0
        sock.sendto(signed_bytes(request_av(), KEY, stamp(), link_id=3), ("127.0.0.1", port))  # newer: fine
        assert acks(sock, 1.5) == 1
        # A new stream (link 9) whose first timestamp is two minutes old: refused (spec: at most one minute).
        sock.sendto(signed_bytes(request_av(), KEY, stamp(-120.0), link_id=9), ("127.0.0.1", port))
        assert acks(sock, 1.5) == 0
        # A forger (bad key) claiming stream (3, 250, 190) with a far-future timestamp must not lock it out.
        sock.sendto(signed_bytes(request_av(), b"\x01" * 32, stamp(3600.0), link_id=3), ("127.0.0.1", port))
        assert acks(sock, 1.0) == 0
        sock.sendto(signed_bytes(request_av(), KEY, stamp(), link_id=3), ("127.0.0.1", port))
        assert acks(sock, 1.5) == 1
    finally:
        sock.close()


def test_an_unsigned_forged_heartbeat_gets_no_stream_to_the_claimed_address(sitl):
    raw = raw_spoofing_socket()
    if raw is None:
        pytest.skip("forging a UDP source address needs CAP_NET_RAW")
    s = sitl("--connect", "udpin:127.0.0.1:0", "--signing-key", PASSPHRASE)
    victim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    victim.bind(("127.0.0.1", 0))
    victim.settimeout(0.2)
    try:
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        for _ in range(3):
            send_spoofed(
                raw, hb.pack(M.MAVLink(None, srcSystem=255, srcComponent=190)), victim.getsockname()[1], s.ports()[1]
            )
            time.sleep(0.3)
        received = 0
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            try:
                received += len(victim.recv(65535))
            except TimeoutError:
                pass
        assert received == 0
    finally:
        victim.close()
        raw.close()


def test_setup_signing_installs_a_key_and_an_all_zero_key_removes_it(sitl):
    s = sitl()
    m = s.gcs
    assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == OK
    m.mav.setup_signing_send(1, 1, list(KEY), stamp())
    assert recv(m, "STATUSTEXT", lambda t: t.text == "Signing enabled") is not None
    assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION, timeout=2.0) is None  # unsigned now
    m.setup_signing(KEY, sign_outgoing=True)
    assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == OK
    m.mav.setup_signing_send(1, 1, [0] * 32, 0)  # signed with the current key, as it must be now
    assert recv(m, "STATUSTEXT", lambda t: t.text == "Signing disabled") is not None
    m.disable_signing()
    assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == OK


def test_key_file_holds_the_key_or_a_passphrase_and_bad_files_are_usage_errors(sitl, tmp_path):
    hex_file = tmp_path / "key.hex"
    hex_file.write_text(KEY.hex() + "\n")
    phrase_file = tmp_path / "key.txt"
    phrase_file.write_text(PASSPHRASE + "\n")
    for f in (hex_file, phrase_file):
        f.chmod(0o600)
        s = sitl("--signing-key", f"@{f}")
        s.gcs.setup_signing(KEY, sign_outgoing=True)
        assert command(s.gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == OK
        s.stop()
    empty = tmp_path / "empty.key"
    empty.write_text("\n")
    empty.chmod(0o600)
    shared = tmp_path / "shared.key"
    shared.write_text(KEY.hex() + "\n")
    shared.chmod(0o644)  # others may read it: refused, as the ground station refuses it (one reader)
    cases = (
        (f"@{empty}", str(empty)),
        (f"@{tmp_path / 'missing.key'}", "missing.key"),
        ("", "empty"),
        (f"@{shared}", "too open"),
    )
    for spec, needle in cases:
        proc = subprocess.run(
            [sys.executable, "-m", "vehicle_sim", "--signing-key", spec, "--duration", "0.1"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 2 and needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
