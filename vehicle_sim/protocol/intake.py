"""MAVLink intake bounded by work, not by datagrams: count the frames a datagram holds before parsing it.

Parsing costs per frame (the CRC, the unpacking; ~0.05-0.1 ms each in Python), and one UDP datagram may pack
thousands of frames, so a budget of datagrams does not bound the work: 58 datagrams a second of 2,500 frames
each stalled the vehicle's single-threaded loop. :func:`scan_frames` walks a datagram's frame headers (the
length byte of each, MAVLink 1 and 2, signature included) without checking anything, so a receiver can parse
only the first ``limit`` frames (the datagram cut there) and charge exactly those to the sender's budget.
ArduPilot bounds its MAVLink processing per loop by time (``GCS::update_receive``); both ends here bound it by
frames per second per source and by time per loop (:mod:`vehicle_sim.mavlink.endpoint`,
``groundstation.mavlink.link``).
"""

from __future__ import annotations

MAGIC_V1, MAGIC_V2 = 0xFE, 0xFD
V1_OVERHEAD = 8
"""MAVLink 1: magic, length, seq, sysid, compid, msgid, and the 2-byte CRC."""
V2_OVERHEAD = 12
"""MAVLink 2: magic, length, incompat and compat flags, seq, sysid, compid, 3-byte msgid, 2-byte CRC."""
V2_SIGNATURE = 13
INCOMPAT_SIGNED = 0x01


def scan_frames(data: bytes, limit: int) -> tuple[int, int]:
    """(frames, end): how many frames (at most ``limit``) begin in ``data``, and the byte offset just after the
    last of them (what to parse). Bytes before a magic byte are skipped, as a robust parser skips them; a frame
    cut off by the datagram's end counts (it costs a parse attempt) and ends the scan."""
    n = len(data)
    i = 0
    frames = 0
    while i < n and frames < limit:
        b = data[i]
        if b == MAGIC_V2:
            if i + 3 > n:
                return frames + 1, n
            i += V2_OVERHEAD + data[i + 1] + (V2_SIGNATURE if data[i + 2] & INCOMPAT_SIGNED else 0)
        elif b == MAGIC_V1:
            if i + 2 > n:
                return frames + 1, n
            i += V1_OVERHEAD + data[i + 1]
        else:
            i = _next_magic(data, i + 1)
            continue
        frames += 1
    return frames, min(i, n)


def _next_magic(data: bytes, start: int) -> int:
    """Index of the next MAVLink magic byte at or after ``start`` (len(data) if none)."""
    v2, v1 = data.find(b"\xfd", start), data.find(b"\xfe", start)
    if v2 < 0:
        return v1 if v1 >= 0 else len(data)
    return v2 if v1 < 0 else min(v1, v2)


class FrameBucket:
    """``rate_hz`` frames a second, at most ``burst`` at once: :meth:`grant` hands out what is there."""

    def __init__(self, rate_hz: float, burst: float) -> None:
        self.rate_hz = rate_hz
        self.burst = burst
        self.tokens = burst
        self.last_s: float | None = None

    def level(self, now_s: float) -> float:
        """Frames available at ``now_s``."""
        if self.last_s is None:
            return self.burst
        return min(self.burst, self.tokens + max(0.0, now_s - self.last_s) * self.rate_hz)

    def available(self, now_s: float) -> int:
        """Whole frames that may be parsed now."""
        return int(self.level(now_s))

    def spend(self, frames: int, now_s: float) -> None:
        """Charge ``frames`` parsed at ``now_s``."""
        self.tokens, self.last_s = self.level(now_s) - frames, now_s
