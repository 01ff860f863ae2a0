"""MAVLink 2 signing, vehicle side: the key from ``--signing-key``, SETUP_SIGNING, and a spec-order signature check.

* ``--signing-key PASSPHRASE``: the 32-byte secret key is SHA-256 of the passphrase (UTF-8; for ASCII the same
  bytes as MAVProxy's ``signing setup PASSPHRASE`` / ``signing key PASSPHRASE``).
  ``--signing-key @KEYFILE``: the file holds either the key itself as 64 hexadecimal digits, or a passphrase
  (surrounding whitespace and the trailing newline stripped) that is hashed as above.
* With a key, every packet the vehicle sends is signed (link id 0, timestamps in 10 us units since
  2015-01-01 from the wall clock, never going backwards) and every packet received must carry a valid
  signature, except RADIO_STATUS and RADIO, the two messages ArduPilot lets through unsigned (ArduPilot also
  accepts anything on its first serial port, USB, assumed secure; the SITL has no such port). MAVLink 1
  packets cannot be signed and are rejected like unsigned ones.
* Replays are rejected as the spec says: one timestamp per stream (link id, system id, component id), shared by
  all sockets as ArduPilot shares it across channels; a packet whose timestamp is not newer than its stream's
  last is dropped, and a new stream is accepted only if its timestamp is at most one minute behind the
  vehicle's clock. At most ``MAX_STREAMS`` streams are tracked (the C library's rule: more are rejected).
  The signature is checked *before* the timestamp is recorded (pymavlink records it first, which would let a
  forged packet with a far-future timestamp lock a real ground station out; :class:`VerifyingParser` fixes that).
* SETUP_SIGNING (addressed to this vehicle) installs its key and initial timestamp, as ArduPilot does; an
  all-zero key with timestamp 0 turns signing off. While signing is on, SETUP_SIGNING itself must be signed
  with the current key; while it is off, anyone may set a key (as on ArduPilot). The key is kept for the life
  of the process (the SITL stores nothing on disk).
"""

from __future__ import annotations

import hashlib
import hmac
import re
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

EPOCH_OFFSET_S = 1420070400
"""2015-01-01T00:00:00Z, the origin of MAVLink signing timestamps."""
TIMESTAMP_UNITS_PER_S = 100_000
"""Signing timestamps count 10 microsecond units."""
NEW_STREAM_WINDOW = 60 * TIMESTAMP_UNITS_PER_S
"""A new stream's first timestamp may be this far behind the vehicle's clock (spec: one minute)."""
MAX_STREAMS = 32
"""Signing streams tracked; a packet opening one more is rejected."""
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})
"""Messages accepted without a valid signature (ArduPilot's accept list, GCS_Signing.cpp)."""
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


class SigningKeyError(ValueError):
    """A ``--signing-key`` that cannot be used; the message names the problem (and the file)."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte signing key of a passphrase: SHA-256 of its UTF-8 bytes (MAVProxy's ``signing setup``)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key(spec: str) -> bytes:
    """The key for ``--signing-key``: a passphrase, or ``@KEYFILE`` holding 64 hex digits or a passphrase."""
    if not spec.startswith("@"):
        if not spec:
            raise SigningKeyError("--signing-key: empty passphrase")
        return key_from_passphrase(spec)
    path = spec[1:]
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read().strip()
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot read signing key: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise SigningKeyError(f"{path}:1: signing key file is not text (want 64 hex digits or a passphrase)") from None
    if not text:
        raise SigningKeyError(f"{path}:1: signing key file is empty")
    if _HEX_KEY.fullmatch(text):
        return bytes.fromhex(text)
    return key_from_passphrase(text)


def timestamp_now(unix_s: float) -> int:
    """Signing timestamp (10 us units since 2015) of a Unix time."""
    return max(0, int((unix_s - EPOCH_OFFSET_S) * TIMESTAMP_UNITS_PER_S))


def _allow_unsigned(mav, msg_id: int) -> bool:  # noqa: ARG001 - pymavlink's callback signature
    return msg_id in UNSIGNED_ALLOWED


class Signing:
    """The vehicle's one signing state (key, outgoing timestamp, stream table), shared by its sender and parser."""

    def __init__(self, key: bytes | None = None, unix_now: Callable[[], float] = time.time) -> None:
        self._unix_now = unix_now
        self.state = mavlink.MAVLinkSigning()
        self.state.allow_unsigned_callback = _allow_unsigned
        if key is not None:
            self.set_key(key, timestamp_now(unix_now()))

    @property
    def enabled(self) -> bool:
        """True while packets are signed and unsigned ones refused."""
        return self.state.secret_key is not None

    def install(self, mav) -> None:
        """Make a pymavlink MAVLink object (sender or parser) use this state."""
        mav.signing = self.state

    def set_key(self, key: bytes, initial_timestamp: int) -> None:
        """Install a 32-byte key; an all-zero key with timestamp 0 turns signing off (SETUP_SIGNING rule)."""
        if len(key) != 32:
            raise SigningKeyError(f"signing key must be 32 bytes, got {len(key)}")
        if not any(key) and initial_timestamp == 0:
            self.state.secret_key = None
            self.state.sign_outgoing = False
            return
        self.state.secret_key = bytes(key)
        self.state.sign_outgoing = True
        self.state.timestamp = max(self.state.timestamp, int(initial_timestamp), timestamp_now(self._unix_now()))

    @staticmethod
    def setup_signing_effect(msg) -> str:
        """What a SETUP_SIGNING will do: "Signing enabled" or "Signing disabled" (announced before it is applied,
        so the ground stations on the old key or on none can still read it)."""
        off = not any(msg.secret_key) and int(msg.initial_timestamp) == 0
        return "Signing disabled" if off else "Signing enabled"

    def setup_signing(self, msg) -> None:
        """Handle SETUP_SIGNING: install its key and initial timestamp (all zero: signing off)."""
        self.set_key(bytes(msg.secret_key), int(msg.initial_timestamp))

    def keep_time(self) -> None:
        """Outgoing timestamps follow the wall clock (pymavlink only counts one per packet sent)."""
        if self.enabled:
            self.state.timestamp = max(self.state.timestamp, timestamp_now(self._unix_now()))

    def verify(self, msgbuf: bytes, src_system: int, src_component: int) -> bool:
        """Spec order: the signature first, then the stream's timestamp (newer than its last; new streams at
        most a minute old and at most MAX_STREAMS of them); only a packet passing both moves the timestamps."""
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


class VerifyingParser(mavlink.MAVLink):
    """pymavlink's MAVLink 2 parser with :meth:`Signing.verify` as its signature check."""

    def __init__(self, signing: Signing) -> None:
        super().__init__(None)
        self.robust_parsing = True
        self._verifier = signing
        signing.install(self)

    def check_signature(self, msgbuf, srcSystem, srcComponent):  # noqa: N803 - pymavlink's names
        """Called by pymavlink's decoder for every signed packet while a key is set."""
        return self._verifier.verify(msgbuf, srcSystem, srcComponent)

    def parse_datagram(self, data: bytes) -> list:
        """Every packet of one UDP datagram; a partial packet at its end is discarded (packets never span datagrams)."""
        self.buf = bytearray()
        self.buf_index = 0
        self.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.have_prefix_error = False
        return self.parse_buffer(data) or []
