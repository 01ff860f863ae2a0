"""3-D flight logs from ArduPilot DataFlash logs (``.bin``), read with pymavlink's ``DFReader``.

Messages read: ``POS`` (latitude, longitude, altitude above mean sea level, height above home; ``Lat = Lng = 0``
before the EKF has a position is dropped), ``XKF1`` (``NKF1`` in older logs; EKF core 0 only, whose ``VN, VE,
VD`` are the velocities), ``ATT`` (roll, pitch, yaw in degrees), ``EV`` (event ids ``ARMED`` 10, ``DISARMED``
11) and ``ARM`` (``ArmState``) to split flights, ``ORGN`` with ``Type`` 1 (the AHRS home; 0 is the EKF origin).
Times are ``TimeUS``, the autopilot's microseconds since boot. :func:`samples_from_dataflash` is the whole
message-to-sample mapping, pure and small.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.logstreams import LogStreams, Sample, assemble_streams, require_file

WANTED = ("POS", "XKF1", "NKF1", "ATT", "EV", "ARM", "ORGN")
EV_ARMED, EV_DISARMED = 10, 11
"""ArduPilot's LogEvent ids (AP_Logger/LogStructure.h) for arming and disarming."""
ORGN_HOME = 1
"""ORGN.Type of the AHRS home (0 is the EKF origin)."""


def samples_from_dataflash(msg: Any) -> tuple[Sample, ...]:
    """The 3-D samples in one DataFlash message (DFReader has already applied the format's multipliers)."""
    kind = msg.get_type()
    t = msg.TimeUS * 1e-6
    if kind == "POS":
        if msg.Lat == 0 and msg.Lng == 0:
            return (Sample("no_fix", t, ()),)
        return (Sample("global", t, (msg.Lat, msg.Lng, msg.Alt, msg.RelHomeAlt)),)
    if kind in ("XKF1", "NKF1"):
        if getattr(msg, "C", 0) != 0:
            return ()
        return (Sample("velocity_global", t, (msg.VN, msg.VE, -msg.VD)),)
    if kind == "ATT":
        yaw = math.remainder(math.radians(msg.Yaw), 2 * math.pi)
        return (Sample("attitude", t, (math.radians(msg.Roll), math.radians(msg.Pitch), yaw)),)
    if kind == "EV" and msg.Id in (EV_ARMED, EV_DISARMED):
        return (Sample("armed", t, (1.0 if msg.Id == EV_ARMED else 0.0,)),)
    if kind == "ARM":
        return (Sample("armed", t, (1.0 if msg.ArmState else 0.0,)),)
    if kind == "ORGN" and msg.Type == ORGN_HOME and not (msg.Lat == 0 and msg.Lng == 0):
        return (Sample("home", t, (msg.Lat, msg.Lng, msg.Alt, math.nan, math.nan, math.nan)),)
    return ()


def read_dataflash(path: str | Path) -> LogStreams:
    """Read the 3-D streams of a DataFlash log; :class:`DemoFormatError` when it has no usable poses."""
    from pymavlink import DFReader

    path = Path(path)
    require_file(path)
    samples: list[Sample] = []
    try:
        log = DFReader.DFReader_binary(str(path), zero_time_base=True)
    except Exception as exc:  # noqa: BLE001 - DFReader raises bare Exceptions on malformed formats
        raise DemoFormatError(path, None, f"cannot read DataFlash log: {exc}") from exc
    try:
        while (msg := log.recv_match(type=list(WANTED))) is not None:
            if getattr(msg, "TimeUS", None) is not None:
                samples.extend(samples_from_dataflash(msg))
    except Exception as exc:  # noqa: BLE001 - a truncated record surfaces as struct or index errors
        raise DemoFormatError(path, None, f"corrupt DataFlash log: {exc}") from exc
    finally:
        log.close()
    no_fix = sum(1 for s in samples if s.kind == "no_fix")
    notes = [f"{no_fix} POS message(s) before a position (Lat = Lng = 0) dropped"] if no_fix else []
    return assemble_streams(
        str(path), samples, notes, "POS messages", "ATT messages", "Lat = Lng = 0 throughout: never a position fix"
    )
