"""MAVLink 2 message signing for both ends of a link: keys, key files, timestamps and the spec-order check.

* Keys: ``key_from_passphrase`` is SHA-256 of the passphrase's UTF-8 bytes (for an ASCII passphrase the bytes
  MAVProxy's ``signing setup PASSPHRASE`` hashes), so a ground station, MAVProxy and the vehicle can be given the
  same words. ``--signing-key @KEYFILE`` reads a key file (:func:`read_key_file`): 64 hexadecimal digits (the
  key) or a passphrase, UTF-8 text, surrounding whitespace stripped; a key file that others may read (group or
  world permission bits) is refused, as ssh refuses such private keys.
* Timestamps count 10 us units since 2015-01-01 (:data:`SIGNING_EPOCH_UNIX_S`). Ours follow the wall clock read
  once and advanced by the monotonic clock, so a wall-clock step never makes the peer reject us as a replay.
* :class:`Signing` is one signing state (pymavlink's ``MAVLinkSigning``: key, outgoing timestamp, stream table)
  installed on pymavlink ``MAVLink`` objects: they sign what they send with pymavlink's own code, and received
  packets are checked by :meth:`Signing.verify` in the spec's order: the signature first, then the stream's
  timestamp (newer than the last of its (link id, sysid, compid) stream; a new stream at most a minute behind
  our clock, at most :data:`MAX_STREAMS` of them). Only a packet passing both moves the timestamps, so a forged
  packet with a far-future timestamp cannot lock a real peer out (pymavlink alone records the timestamp before
  it checks the signature). Unsigned packets are refused, except :data:`UNSIGNED_ALLOWED` (RADIO_STATUS and
  RADIO, which a telemetry radio inserts unsigned: ArduPilot's and MAVProxy's list).
* SETUP_SIGNING (:meth:`Signing.setup_signing`) installs its key and initial timestamp; an all-zero key with
  timestamp 0 turns signing off (the message's definition).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import re
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

KEY_BYTES = 32
SIGNING_EPOCH_UNIX_S = 1420070400
"""2015-01-01T00:00:00Z, the origin of MAVLink signing timestamps."""
TIMESTAMP_UNITS_PER_S = 100_000
"""Signing timestamps count 10 microsecond units."""
NEW_STREAM_WINDOW = 60 * TIMESTAMP_UNITS_PER_S
"""A new stream's first timestamp may be this far behind our clock (spec: one minute)."""
MAX_STREAMS = 32
"""Signing streams tracked; a packet opening one more is rejected (the C library's rule)."""
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})
"""Messages accepted without a valid signature (ArduPilot's GCS_Signing.cpp and MAVProxy's list)."""
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


class SigningKeyError(ValueError):
    """A signing key, passphrase or key file that cannot be used; the message names the file and the problem."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: SHA-256 of its UTF-8 bytes (MAVProxy's ``signing setup``)."""
    if not passphrase:
        raise SigningKeyError("the signing passphrase is empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def read_key_file(path: str | os.PathLike[str]) -> bytes:
    """The key in a key file (64 hex digits, or a passphrase); SigningKeyError if unreadable, not text, empty or
    readable by others."""
    source = Path(path)
    try:
        mode = source.stat().st_mode
        text = source.read_bytes().decode("utf-8")
    except OSError as exc:
        raise SigningKeyError(f"{source}: cannot read key file: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise SigningKeyError(f"{source}:1: key file is not text (want 64 hex digits or a passphrase)") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningKeyError(
            f"{source}: permissions {stat.S_IMODE(mode):04o} are too open for a signing key (chmod 600 {source})"
        )
    content = text.strip()
    if not content:
        raise SigningKeyError(f"{source}:1: key file is empty")
    if _HEX_KEY.fullmatch(content):
        return bytes.fromhex(content)
    return key_from_passphrase(content)


def parse_signing_key(value: str) -> bytes:
    """The key of a ``--signing-key`` value: ``@FILE`` reads a key file, anything else is a passphrase."""
    if value.startswith("@"):
        return read_key_file(value[1:])
    return key_from_passphrase(value)


def timestamp_of(unix_s: float) -> int:
    """Signing timestamp (10 us units since 2015-01-01) of a Unix time."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S))


def steady_wall_clock() -> Callable[[], float]:
    """A Unix-time clock that reads the wall clock once and then advances with the monotonic clock."""
    wall0, mono0 = time.time(), time.monotonic()
    return lambda: wall0 + (time.monotonic() - mono0)


class Signing:
    """One signing state (key, link id, outgoing timestamp, stream table), shared by every pymavlink ``MAVLink``
    object it is installed on (a sender and a parser, or a link re-opened)."""

    def __init__(
        self,
        key: bytes | None = None,
        *,
        link_id: int = 0,
        allow_unsigned: frozenset[int] = UNSIGNED_ALLOWED,
        unix_now: Callable[[], float] | None = None,
    ) -> None:
        if not 0 <= link_id <= 255:
            raise SigningKeyError(f"signing link id must be 0..255, got {link_id}")
        self._unix_now = unix_now if unix_now is not None else steady_wall_clock()
        self.allow_unsigned = allow_unsigned
        self.state = mavlink.MAVLinkSigning()
        self.state.link_id = link_id
        self.state.allow_unsigned_callback = self._unsigned_allowed
        if key is not None:
            self.set_key(key, self.now())

    def _unsigned_allowed(self, _mav: Any, msg_id: int) -> bool:
        return msg_id in self.allow_unsigned

    @property
    def enabled(self) -> bool:
        """True while packets are signed and unsigned ones refused."""
        return self.state.secret_key is not None

    def now(self) -> int:
        """Our clock as a signing timestamp."""
        return timestamp_of(self._unix_now())

    def install(self, mav: Any) -> None:
        """Make a pymavlink ``MAVLink`` object sign with this state and check signatures with :meth:`verify`."""
        mav.signing = self.state
        mav.check_signature = self.verify

    def set_key(self, key: bytes, initial_timestamp: int) -> None:
        """Install a 32-byte key; an all-zero key with timestamp 0 turns signing off (SETUP_SIGNING's rule)."""
        if len(key) != KEY_BYTES:
            raise SigningKeyError(f"a signing key has {KEY_BYTES} bytes, not {len(key)}")
        if not any(key) and initial_timestamp == 0:
            self.state.secret_key = None
            self.state.sign_outgoing = False
            return
        self.state.secret_key = bytes(key)
        self.state.sign_outgoing = True
        self.state.timestamp = max(int(self.state.timestamp or 0), int(initial_timestamp), self.now())

    @staticmethod
    def setup_signing_effect(msg: Any) -> str:
        """What a SETUP_SIGNING will do: "Signing enabled" or "Signing disabled"."""
        off = not any(msg.secret_key) and int(msg.initial_timestamp) == 0
        return "Signing disabled" if off else "Signing enabled"

    def setup_signing(self, msg: Any) -> None:
        """Handle SETUP_SIGNING: install its key and initial timestamp (all zero: signing off)."""
        self.set_key(bytes(msg.secret_key), int(msg.initial_timestamp))

    def keep_time(self) -> None:
        """Before a send: outgoing timestamps follow our clock (pymavlink only adds one per packet sent)."""
        if self.enabled:
            self.state.timestamp = max(self.state.timestamp, self.now())

    def verify(self, msgbuf: bytes | bytearray, src_system: int, src_component: int) -> bool:
        """Spec order: the signature first, then the stream's timestamp; only a packet passing both moves them."""
        st = self.state
        key = st.secret_key
        if key is None:
            return False
        expected = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            return False
        stamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        stream = (msgbuf[-13], src_system, src_component)
        last = st.stream_timestamps.get(stream)
        if last is None:
            if stamp + NEW_STREAM_WINDOW < st.timestamp or len(st.stream_timestamps) >= MAX_STREAMS:
                return False
        elif stamp <= last:
            return False
        st.stream_timestamps[stream] = stamp
        st.timestamp = max(st.timestamp, stamp)
        return True

    def stats(self) -> dict[str, int]:
        """Counters: signed packets received, good and bad signatures, unsigned accepted, rejected."""
        s = self.state
        return {
            "signed": s.sig_count,
            "good": s.goodsig_count,
            "bad": s.badsig_count,
            "unsigned_accepted": s.unsigned_count,
            "rejected": s.reject_count,
        }
