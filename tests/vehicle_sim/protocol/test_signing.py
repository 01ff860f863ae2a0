"""MAVLink 2 signing as both ends use it, in process: the key, key files, the spec-order check, replays, streams,
the vehicle's datagram parser."""

from __future__ import annotations

import hashlib
import os
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.mavlink.parser import VerifyingParser
from vehicle_sim.protocol.signing import (
    MAX_STREAMS,
    Signing,
    SigningKeyError,
    key_from_passphrase,
    parse_signing_key,
    timestamp_of,
)

M = mavlink
KEY = key_from_passphrase("abc")


def test_key_is_sha256_of_the_passphrase():
    # FIPS 180-2, appendix B.1: SHA-256("abc")
    assert KEY.hex() == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def test_key_files(tmp_path):
    for name, content in (("hex", KEY.hex().upper() + "\n"), ("phrase", "  abc\n"), ("empty", "\n")):
        (tmp_path / name).write_text(content)
    (tmp_path / "binary").write_bytes(b"\xff\xfe\x00")
    for name in ("hex", "phrase", "empty", "binary"):
        os.chmod(tmp_path / name, 0o600)
    assert parse_signing_key(f"@{tmp_path / 'hex'}") == KEY == parse_signing_key(f"@{tmp_path / 'phrase'}")
    assert parse_signing_key("abc") == KEY
    for name, needle in (("empty", "empty"), ("binary", "not text"), ("missing", "cannot read")):
        with pytest.raises(SigningKeyError, match=needle):
            parse_signing_key(f"@{tmp_path / name}")
    with pytest.raises(SigningKeyError, match="passphrase is empty"):
        parse_signing_key("")


def test_a_key_file_others_may_read_is_refused_and_utf8_passphrases_are_read(tmp_path):
    words = tmp_path / "words.key"
    words.write_text("pass\u00e9 phrase\n", encoding="utf-8")
    os.chmod(words, 0o640)
    with pytest.raises(SigningKeyError, match=r"words.key: permissions 0640 are too open"):
        parse_signing_key(f"@{words}")
    os.chmod(words, 0o600)
    assert parse_signing_key(f"@{words}") == key_from_passphrase("pass\u00e9 phrase")
    assert key_from_passphrase("pass\u00e9 phrase") == hashlib.sha256("pass\u00e9 phrase".encode()).digest()


def packet(msg, key: bytes | None, stamp: int, link_id: int = 0, sysid: int = 255) -> bytes:
    enc = M.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if key is not None:
        enc.signing.secret_key, enc.signing.sign_outgoing = key, True
        enc.signing.timestamp, enc.signing.link_id = stamp, link_id
    return msg.pack(enc)


PING = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)


def kinds(parser: VerifyingParser, data: bytes) -> list[str]:
    return [m.get_type() for m in parser.parse_datagram(data)]


def test_spec_order_replays_stale_streams_and_a_forger_cannot_lock_a_stream():
    clock = [time.time()]
    signing = Signing(KEY, unix_now=lambda: clock[0])
    parser = VerifyingParser(signing)
    now = timestamp_of(clock[0])
    first = packet(PING, KEY, now + 10)
    assert kinds(parser, first) == ["COMMAND_LONG"]
    assert kinds(parser, first) == ["BAD_DATA"]  # replay
    assert kinds(parser, packet(PING, KEY, now + 10)) == ["BAD_DATA"]  # not newer
    assert kinds(parser, packet(PING, b"\x02" * 32, now + 10**9)) == ["BAD_DATA"]  # forged, far future
    assert kinds(parser, packet(PING, KEY, now + 11)) == ["COMMAND_LONG"]  # the stream was not moved by it
    assert kinds(parser, packet(PING, KEY, now - 61 * 100_000, link_id=7)) == ["BAD_DATA"]  # new, > 1 min old
    assert kinds(parser, packet(PING, KEY, now - 59 * 100_000, link_id=8)) == ["COMMAND_LONG"]  # new, < 1 min old


def test_unsigned_mavlink1_and_the_accept_list():
    parser = VerifyingParser(Signing(KEY))
    assert kinds(parser, packet(PING, None, 0)) == ["BAD_DATA"]
    v1 = PING.pack(M.MAVLink(None, srcSystem=255, srcComponent=190), force_mavlink1=True)
    assert kinds(parser, v1) == ["BAD_DATA"]
    radio = M.MAVLink_radio_status_message(100, 90, 50, 10, 10, 0, 0)
    assert kinds(parser, packet(radio, None, 0)) == ["RADIO_STATUS"]  # ArduPilot lets it through unsigned


def test_stream_table_is_bounded():
    signing = Signing(KEY)
    parser = VerifyingParser(signing)
    now = timestamp_of(time.time())
    accepted = [
        kinds(parser, packet(PING, KEY, now + 1, sysid=s)) == ["COMMAND_LONG"] for s in range(1, MAX_STREAMS + 5)
    ]
    assert sum(accepted) == MAX_STREAMS and accepted[:MAX_STREAMS] == [True] * MAX_STREAMS


def test_setup_signing_all_zero_turns_signing_off_and_unsigned_is_then_accepted():
    signing = Signing(KEY)
    parser = VerifyingParser(signing)
    assert signing.enabled
    off = M.MAVLink_setup_signing_message(1, 1, [0] * 32, 0)
    assert signing.setup_signing_effect(off) == "Signing disabled"
    signing.setup_signing(off)
    assert not signing.enabled and kinds(parser, packet(PING, None, 0)) == ["COMMAND_LONG"]
    on = M.MAVLink_setup_signing_message(1, 1, list(KEY), 0)  # a key with timestamp 0 still enables
    assert signing.setup_signing_effect(on) == "Signing enabled"
    signing.setup_signing(on)
    assert signing.enabled and signing.state.timestamp >= timestamp_of(time.time()) - 100_000


def test_a_partial_packet_never_spans_datagrams():
    parser = VerifyingParser(Signing())
    whole = packet(PING, None, 0)
    assert kinds(parser, whole[:20]) == []
    assert kinds(parser, whole) == ["COMMAND_LONG"]  # the leftover of the first datagram is gone
    assert kinds(parser, whole + whole[:5]) == ["COMMAND_LONG"]
    assert kinds(parser, whole[5:]) == ["BAD_DATA"]
