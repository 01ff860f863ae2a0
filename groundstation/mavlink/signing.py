"""MAVLink 2 message signing on the ground station's link: keys, key files and the pymavlink set-up.

* ``--signing-key PASSPHRASE``: the 32-byte secret key is SHA-256 of the passphrase, as MAVProxy's
  ``signing setup PASSPHRASE`` derives it (``sha256(passphrase.encode("ascii"))``; a passphrase outside ASCII,
  which MAVProxy cannot take, is hashed as UTF-8), so both ends can be given the same words.
* ``--signing-key @KEYFILE``: the key read from a file holding it as 64 hexadecimal digits (one line), or holding
  a passphrase (hashed as above), the two forms ``vehicle-sim --signing-key @KEYFILE`` reads too.
  ``gcs signing-key PASSPHRASE --out KEYFILE`` writes one: created atomically with permissions 0600. A key file
  that others may read (group or world permission bits) is refused, as ssh refuses such private keys.
* On the link (:func:`apply`): every packet we send is signed (pymavlink's ``mav.signing``) with link id
  ``link_id`` and timestamps in 10 us units since 2015-01-01 that never go backwards: they start at the wall
  clock and advance with the monotonic clock (and at least by one per packet), so a wall-clock step does not
  make the vehicle reject us as a replay. Received packets must carry a good signature with a timestamp newer
  than the last one of their (link id, sysid, compid) stream (pymavlink checks both); unsigned or badly signed
  packets are dropped, except RADIO_STATUS and RADIO, which a local telemetry radio inserts unsigned (as MAVProxy
  and ArduPilot allow). Dropped packets are counted (:func:`stats`). A forged packet cannot poison a stream's
  timestamp (a bad signature leaves the stream as it was; pymavlink alone would keep the forged timestamp).

Signing needs MAVLink 2, which is all this ground station speaks.
"""

from __future__ import annotations

import hashlib
import os
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from groundstation.atomic_file import atomic_write_text
from groundstation.mavlink.dialect import mavlink

KEY_BYTES = 32
SIGNING_EPOCH_UNIX_S = 1420070400
"""2015-01-01T00:00:00Z, the origin of MAVLink signing timestamps."""
TIMESTAMP_UNITS_PER_S = 100_000
"""Signing timestamps count 10 microsecond units."""
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})
"""Messages accepted unsigned: those a local telemetry radio inserts (MAVProxy's and ArduPilot's list)."""


class SigningKeyError(ValueError):
    """A --signing-key value or key file that cannot be used; the message names the file and the problem."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: SHA-256, as MAVProxy's ``signing setup`` computes it."""
    if not passphrase:
        raise SigningKeyError("the signing passphrase is empty")
    try:
        data = passphrase.encode("ascii")
    except UnicodeEncodeError:
        data = passphrase.encode("utf-8")
    return hashlib.sha256(data).digest()


def read_key_file(path: str | os.PathLike[str]) -> bytes:
    """The key in a key file (64 hex digits, or a passphrase); SigningKeyError if unreadable, empty or readable by
    others."""
    source = Path(path)
    try:
        mode = source.stat().st_mode
        text = source.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise SigningKeyError(f"{source}: cannot read key file: {getattr(exc, 'strerror', None) or exc}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningKeyError(
            f"{source}: permissions {stat.S_IMODE(mode):04o} are too open for a signing key (chmod 600 {source})"
        )
    content = text.strip()
    if not content:
        raise SigningKeyError(f"{source}:1: key file is empty")
    if len(content) == KEY_BYTES * 2:
        try:
            return bytes.fromhex(content)
        except ValueError:
            pass
    return key_from_passphrase(content)


def write_key_file(path: str | os.PathLike[str], key: bytes) -> None:
    """Write a key file atomically with permissions 0600 (the key as 64 hex digits and a newline)."""
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"a signing key has {KEY_BYTES} bytes, not {len(key)}")
    atomic_write_text(path, key.hex() + "\n", mode=0o600, encoding="ascii")


def parse_signing_key(value: str) -> bytes:
    """The key of a ``--signing-key`` value: ``@FILE`` reads a key file, anything else is a passphrase."""
    if value.startswith("@"):
        return read_key_file(value[1:])
    return key_from_passphrase(value)


def timestamp_now(unix_s: float | None = None) -> int:
    """Signing timestamp of a Unix time (default now): 10 us units since 2015-01-01."""
    now = time.time() if unix_s is None else unix_s
    return int(max(now - SIGNING_EPOCH_UNIX_S, 0.0) * TIMESTAMP_UNITS_PER_S)


@dataclass
class SigningConfig:
    """Signing of one link: the secret key, our link id, and the monotonic timestamp source."""

    key: bytes
    link_id: int = 0
    allow_unsigned: frozenset[int] = UNSIGNED_ALLOWED
    _wall0: int = field(default_factory=timestamp_now, repr=False)
    _mono0: float = field(default_factory=time.monotonic, repr=False)

    def __post_init__(self) -> None:
        if len(self.key) != KEY_BYTES:
            raise SigningKeyError(f"a signing key has {KEY_BYTES} bytes, not {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise SigningKeyError(f"signing link id must be 0..255, got {self.link_id}")

    def timestamp(self) -> int:
        """Now as a signing timestamp: the wall clock at set-up advanced by the monotonic clock."""
        return self._wall0 + int((time.monotonic() - self._mono0) * TIMESTAMP_UNITS_PER_S)


def apply(mav: Any, config: SigningConfig) -> None:
    """Turn signing on for a pymavlink ``MAVLink`` object: sign what we send, accept only signed packets
    (and the unsigned radio messages of ``config.allow_unsigned``)."""
    allowed = config.allow_unsigned

    def allow_unsigned(_mav: Any, msg_id: int) -> bool:
        return msg_id in allowed

    signing = mav.signing
    signing.secret_key = config.key
    signing.sign_outgoing = True
    signing.allow_unsigned_callback = allow_unsigned
    signing.link_id = config.link_id
    signing.timestamp = max(int(signing.timestamp or 0), config.timestamp())
    _guard_stream_timestamps(mav)


def _guard_stream_timestamps(mav: Any) -> None:
    """pymavlink records a stream's timestamp before it checks the signature, so one forged packet with a far
    future timestamp would make every genuine packet of that stream look like a replay. Undo the record when
    the signature turns out bad."""
    check = mav.check_signature

    def check_signature(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        streams = mav.signing.stream_timestamps  # looked up now: a re-opened link hands its signing state on
        key = (msgbuf[-13], src_system, src_component)
        before = streams.get(key)
        if check(msgbuf, src_system, src_component):
            return True
        if before is None:
            streams.pop(key, None)
        else:
            streams[key] = before
        return False

    mav.check_signature = check_signature


def advance(mav: Any, config: SigningConfig) -> None:
    """Before a send: move the signing timestamp up to now (pymavlink itself only adds one per packet)."""
    signing = mav.signing
    signing.timestamp = max(signing.timestamp, config.timestamp())


def stats(mav: Any) -> dict[str, int]:
    """Signing counters of a link: signed packets received, good and bad signatures, unsigned accepted, rejected."""
    s = mav.signing
    return {
        "signed": s.sig_count,
        "good": s.goodsig_count,
        "bad": s.badsig_count,
        "unsigned_accepted": s.unsigned_count,
        "rejected": s.reject_count,
    }
