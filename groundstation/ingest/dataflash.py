"""3-D flight logs from ArduPilot DataFlash logs, binary (``.bin``) or text (``.log``), read with pymavlink's
``DFReader``, in the message layouts of ArduCopter 3.2 to 4.x.

Messages read, by what they mean rather than by one firmware's names:

* position: ``POS`` (latitude, longitude, altitude above mean sea level, and the height above home, called
  ``RelHomeAlt`` since 4.0 and ``RelAlt`` in 3.3-3.6); a log without ``POS`` (ArduCopter 3.2, or ``POS`` not
  logged) falls back to ``GPS`` (instance 0; ``Status`` >= 3, a 3-D fix; 3.2's ``GPS`` carries ``RelAlt`` too), then
  ``GPS2``. ``Lat = Lng = 0`` (no position yet) is dropped;
* velocity: EKF core 0's ``VN, VE, VD`` from ``XKF1`` (EKF3, field ``C`` = 0), else ``NKF1`` (EKF2, core 0 by its
  name), else ``EKF1`` (the first EKF of 3.2-3.4);
* attitude: ``ATT`` (roll, pitch, yaw in degrees);
* arming: ``EV`` (event ids ``ARMED`` 10, ``DISARMED`` 11, the same since 3.2) and ``ARM`` (``ArmState``, 3.6+);
* home: ``ORGN`` with ``Type`` 1 (the AHRS home; 0 is the EKF origin; older logs have none: the arming position);
* the mission: ``CMD`` (the whole mission is written when a log starts, items numbered 0, 1, 2, ...; afterwards one
  ``CMD`` each time a command starts) and ``MSG`` texts ``Reached command #N``.

Times: ``TimeUS`` (microseconds since boot, 3.3+), else ``TimeMS`` (milliseconds, 3.2), except 3.2's ``GPS``,
whose ``TimeMS`` is the GPS time of week and whose ``T`` is the boot time; a message without a time of its own
(3.2's ``EV``, ``MODE``, ``MSG``) takes the time of the last one before it. :func:`samples_from_dataflash` is the
message-to-sample mapping, pure and small. A text log is read by ``DFReader_text``, which needs the log's ``FMT``
lines: one without them is refused saying so.
"""

from __future__ import annotations

import io
import math
import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.log_mission import REACHED_TEXT, LoggedItem, MissionRecorder
from groundstation.ingest.logstreams import GLOBAL, LogStreams, Sample, assemble_streams, boot_numbers, require_file

POSITION_SOURCES = ("POS", "GPS", "GPS2")
"""Position messages in order of preference."""
VELOCITY_SOURCES = ("XKF1", "NKF1", "EKF1")
"""EKF velocity messages in order of preference (EKF3, EKF2, the first EKF)."""
WANTED = POSITION_SOURCES + VELOCITY_SOURCES + ("ATT", "EV", "ARM", "ORGN", "CMD", "MSG")
EV_ARMED, EV_DISARMED = 10, 11
"""ArduPilot's LogEvent ids (AP_Logger/LogStructure.h) for arming and disarming."""
ORGN_HOME = 1
"""ORGN.Type of the AHRS home (0 is the EKF origin)."""
GPS_3D_FIX = 3
TEXT_LINE = re.compile(rb"^[A-Z][A-Z0-9]{1,3}, ")
"""A record line of a text DataFlash log (``GPS, 3, 130040903, ...``)."""


def record_time_s(msg: Any, latest_s: float | None) -> float | None:
    """Seconds since boot of a DataFlash message (module docstring), or ``latest_s`` when it has no time."""
    names = msg._fieldnames
    if "TimeUS" in names:
        return msg.TimeUS * 1e-6
    if msg.get_type() in ("GPS", "GPS2") and "T" in names:  # 3.2: TimeMS is the GPS time of week
        return msg.T * 1e-3
    if "TimeMS" in names:
        return msg.TimeMS * 1e-3
    return latest_s


def _position(msg: Any, kind: str, t: float) -> tuple[Sample, ...]:
    if kind != "POS":
        if getattr(msg, "I", 0) != 0 or getattr(msg, "Status", GPS_3D_FIX) < GPS_3D_FIX:
            return () if getattr(msg, "I", 0) != 0 else (Sample("no_fix", t, ()),)
    if msg.Lat == 0 and msg.Lng == 0:
        return (Sample("no_fix", t, ()),)
    rel = getattr(msg, "RelHomeAlt", None)
    rel = getattr(msg, "RelAlt", math.nan) if rel is None else rel
    return (Sample(f"position_{kind}", t, (msg.Lat, msg.Lng, msg.Alt, rel)),)


def samples_from_dataflash(msg: Any, t: float) -> tuple[Sample, ...]:
    """The 3-D samples in one DataFlash message at boot time ``t`` (DFReader has applied the format's multipliers).

    Positions come as ``position_POS`` / ``position_GPS`` / ``position_GPS2`` and velocities as ``velocity_XKF1``
    etc.: :func:`preferred_sources` keeps one source of each."""
    kind = msg.get_type()
    if kind in POSITION_SOURCES:
        return _position(msg, kind, t)
    if kind in VELOCITY_SOURCES:
        if getattr(msg, "C", 0) != 0:
            return ()
        return (Sample(f"velocity_{kind}", t, (msg.VN, msg.VE, -msg.VD)),)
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


def preferred_sources(samples: list[Sample]) -> tuple[list[Sample], list[str]]:
    """The samples with one position source (``global``) and one velocity source (``velocity_global``): the first
    of :data:`POSITION_SOURCES` / :data:`VELOCITY_SOURCES` the log has; notes saying which was used."""
    kinds = {s.kind for s in samples}
    position = next((k for k in POSITION_SOURCES if f"position_{k}" in kinds), None)
    velocity = next((k for k in VELOCITY_SOURCES if f"velocity_{k}" in kinds), None)
    rename = {f"position_{position}": GLOBAL, f"velocity_{velocity}": "velocity_global"}
    out = []
    for s in samples:
        if s.kind.startswith(("position_", "velocity_")):
            if s.kind in rename:
                out.append(Sample(rename[s.kind], s.t_s, s.values))
        else:
            out.append(s)
    notes = []
    if position is not None and position != "POS":
        notes.append(f"no POS messages: positions from {position} (3-D fixes only)")
    return out, notes


class _MissionReader:
    """CMD and MSG records into a :class:`MissionRecorder`: a run of CMD numbered 0, 1, 2, ... is the mission as
    stored; a CMD out of that run is a command starting."""

    def __init__(self) -> None:
        self.recorder = MissionRecorder()

    def cmd(self, msg: Any, t: float, boot: int) -> None:
        seq = int(msg.CNum)
        if seq == 0:
            self.recorder.count(int(msg.CTot), "CMD", t, boot)
        if seq == 0 or self.recorder.expects(seq):
            located = not (msg.Lat == 0 and msg.Lng == 0)
            frame = getattr(msg, "Frame", None)
            self.recorder.item(
                LoggedItem(
                    seq,
                    int(msg.CId),
                    float(msg.Lat) if located else None,
                    float(msg.Lng) if located else None,
                    float(msg.Alt),
                    int(frame) if frame is not None else (0 if seq == 0 else None),  # item 0 (home) is AMSL
                ),
                t,
                boot,
            )
        else:
            self.recorder.reached(seq, t, boot, started=True)

    def text(self, msg: Any, t: float, boot: int) -> None:
        found = REACHED_TEXT.search(str(msg.Message))
        if found:
            self.recorder.reached(int(found.group(1)), t, boot)


@contextmanager
def fd_stderr_captured() -> Iterator[io.StringIO]:
    """What is written to file descriptor 2 inside the block (pymavlink's compiled indexer writes there, past
    ``sys.stderr``), given back in the yielded buffer once the block ends."""
    buffer = io.StringIO()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to capture
        yield buffer
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield buffer
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            buffer.write(sink.read().decode("utf-8", "replace"))


def _open(path: Path, text: bool):
    from pymavlink import DFReader

    if text:
        with open(path, "rb") as f:
            head = f.read(65536)
        if b"FMT," not in head:
            raise DemoFormatError(
                path,
                None,
                "a text DataFlash log without FMT lines: its messages cannot be decoded without the formats "
                "(convert the .bin again keeping them)",
            )
        return DFReader.DFReader_text(str(path), zero_time_base=True)
    return DFReader.DFReader_binary(str(path), zero_time_base=True)


def _read_records(log: Any) -> tuple[list[Sample], MissionRecorder]:
    """Samples and the mission of every wanted record, in file order (boots numbered from the record times)."""
    samples: list[Sample] = []
    mission = _MissionReader()
    latest: float | None = None
    times: list[float] = []
    pending: list[tuple[Any, float]] = []
    while (msg := log.recv_match(type=list(WANTED))) is not None:
        t = record_time_s(msg, latest)
        if t is None:
            continue
        latest = t
        times.append(t)
        pending.append((msg, t))
    boots = boot_numbers(np.array(times))
    for (msg, t), boot in zip(pending, boots.tolist(), strict=True):
        kind = msg.get_type()
        if kind == "CMD":
            mission.cmd(msg, t, boot)
        elif kind == "MSG":
            mission.text(msg, t, boot)
        else:
            samples.extend(samples_from_dataflash(msg, t))
    return samples, mission.recorder


def read_dataflash(path: str | Path, text: bool = False) -> LogStreams:
    """Read the 3-D streams of a DataFlash log (``text``: a text ``.log``); :class:`DemoFormatError` when it has no
    usable poses or cannot be read."""
    path = Path(path)
    require_file(path)
    chatter = io.StringIO()  # DFReader prints every stretch of bad bytes: a refusal must stay one line
    with redirect_stdout(chatter), redirect_stderr(chatter), fd_stderr_captured() as native:
        try:
            log = _open(path, text)
        except DemoFormatError:
            raise
        except Exception as exc:  # noqa: BLE001 - DFReader raises bare Exceptions on malformed formats
            raise DemoFormatError(path, None, f"cannot read DataFlash log: {exc}") from exc
        try:
            samples, mission = _read_records(log)
        except Exception as exc:  # noqa: BLE001 - a truncated record surfaces as struct, index or attribute errors
            raise DemoFormatError(path, None, f"corrupt DataFlash log ({type(exc).__name__}: {exc})") from exc
        finally:
            log.close()
    samples, notes = preferred_sources(samples)
    skipped = chatter.getvalue().count("Skipped ") + native.getvalue().count("Skipped ")
    if skipped:
        notes.append(f"{skipped} stretch(es) of bytes that are no DataFlash record skipped")
    no_fix = sum(1 for s in samples if s.kind == "no_fix")
    if no_fix:
        notes.append(f"{no_fix} position message(s) before a fix (Lat = Lng = 0, or no 3-D GPS fix) dropped")
    return assemble_streams(
        str(path),
        samples,
        notes,
        "POS or GPS messages",
        "ATT messages",
        "Lat = Lng = 0 or no 3-D fix throughout: never a position fix",
        mission=mission.finish(),
    )
