"""Planar demonstration files: CSV (``t,y,z,theta``) and a planar vehicle's telemetry log, parsed and checked.

CSV format: a header row naming the columns (any order, case-insensitive),
``t,y,z,theta`` required (seconds, metres, radians; theta wrapped or
unwrapped), ``vy,vz,omega`` optional (all three or none). Lines starting with
``#`` and blank lines are ignored, so are other columns, quotes around fields
and trailing commas. Any sample rate of 2 Hz or more and jittered time stamps
are accepted; time (seconds) must strictly increase, with no gap over 3 s.

Telemetry logs (``.tlog``, as any ground station records them): poses from
the vehicle's LOCAL_POSITION_NED with the roll of ATTITUDE, or from
ATT_POS_MOCAP (see :mod:`groundstation.wire.telemetry`).

Both give a :class:`~groundstation.ingest.track.RawTrack` in the planar frame, resampled to the learning
rate (20 Hz by default, as in the paper) by :func:`~groundstation.ingest.track.resample`.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from groundstation.frames import PLANAR
from groundstation.ingest.errors import MAX_GAP_S, MIN_SAMPLES, DemoFormatError
from groundstation.ingest.track import Demonstration, RawTrack, resample

REQUIRED_COLUMNS = ("t", "y", "z", "theta")
VELOCITY_COLUMNS = ("vy", "vz", "omega")
MAX_MEDIAN_STEP_S = 0.5
"""Samples further apart than this (median) cannot show a maneuver; it is also how t in ms, us or ns looks."""


def read_csv(path: str | Path) -> RawTrack:
    """Parse and check a demonstration CSV; raise :class:`DemoFormatError` on any problem."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DemoFormatError(path, None, f"cannot read file: {exc.strerror or exc}") from exc
    if not data.strip():
        raise DemoFormatError(path, None, "file is empty")
    if b"\x00" in data[:65536]:
        raise DemoFormatError(path, None, "binary file, not a CSV demonstration")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise DemoFormatError(path, line, "not UTF-8 text (binary file?)") from exc
    return parse_csv_text(text, str(path))


def parse_csv_text(text: str, source: str) -> RawTrack:
    """Parse demonstration CSV text; ``source`` names it in error messages."""
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    line_numbers: list[int] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = split_fields(line)
        if header is None:
            header = [f.lower() for f in fields]
            header_line = number
            _check_header(header, source, number)
            continue
        if len(fields) != len(header):
            raise DemoFormatError(source, number, f"expected {len(header)} fields, found {len(fields)}")
        rows.append(fields)
        line_numbers.append(number)
    if header is None:
        raise DemoFormatError(source, None, "file is empty")
    if len(rows) < MIN_SAMPLES:
        raise DemoFormatError(source, header_line, f"only {len(rows)} samples; at least {MIN_SAMPLES} are needed")
    used = [c for c, name in enumerate(header) if name in REQUIRED_COLUMNS + VELOCITY_COLUMNS]
    if len(used) < len(header):  # other columns (labels, extra sensors) are not read
        rows = [[fields[c] for c in used] for fields in rows]
    names = [header[c] for c in used]
    values = _to_floats(rows, line_numbers, names, source)
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise DemoFormatError(source, line_numbers[r], f"non-finite value {rows[r][c]!r} in column {names[c]!r}")
    col = {name: values[:, k] for k, name in enumerate(names)}
    t = col["t"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        r = int(np.argmax(dt <= 0)) + 1
        raise DemoFormatError(source, line_numbers[r], f"time does not increase ({t[r - 1]:g} s then {t[r]:g} s)")
    _check_time_steps(t, dt, line_numbers, source, header_line)
    pose = np.column_stack([col["y"], col["z"], col["theta"]])
    vel = np.column_stack([col[c] for c in VELOCITY_COLUMNS]) if "vy" in col else None
    return RawTrack(t_s=t, pose=pose, vel=vel, source=source)


def _check_time_steps(t: np.ndarray, dt: np.ndarray, line_numbers: list[int], source: str, header_line: int) -> None:
    """The time column must be seconds of one continuous recording (not ms/us/ns, no long drop-out)."""
    step = float(np.median(dt))
    if step > MAX_MEDIAN_STEP_S:
        raise DemoFormatError(
            source,
            header_line,
            f"samples are {step:g} s apart (median); column t must be in seconds "
            f"at {1 / MAX_MEDIAN_STEP_S:g} Hz or more (milli- or microseconds look like this)",
        )
    r = int(np.argmax(dt))
    if dt[r] > MAX_GAP_S:
        raise DemoFormatError(
            source,
            line_numbers[r + 1],
            f"gap of {dt[r]:g} s in the recording ({t[r]:g} s then "
            f"{t[r + 1]:g} s); gaps up to {MAX_GAP_S:g} s are interpolated: split the file at it",
        )


def split_fields(line: str) -> list[str]:
    """The comma-separated fields of a line, quotes removed ("t","y" as spreadsheets write it), without the
    empty fields of trailing commas."""
    if '"' in line:
        fields = [f.strip() for f in next(csv.reader([line], skipinitialspace=True))]
    else:
        fields = [f.strip() for f in line.split(",")]
    while fields and not fields[-1]:
        fields.pop()
    return fields


def _check_header(header: list[str], source: str, line: int) -> None:
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise DemoFormatError(source, line, f"missing column(s) {', '.join(missing)}; header must name t,y,z,theta")
    present = [c for c in VELOCITY_COLUMNS if c in header]
    if present and len(present) != len(VELOCITY_COLUMNS):
        raise DemoFormatError(source, line, "columns vy,vz,omega must be given together (or not at all)")
    dupes = sorted({c for c in header if header.count(c) > 1})
    if dupes:
        raise DemoFormatError(source, line, f"duplicate column(s) {', '.join(dupes)}")


def _to_floats(rows: list[list[str]], line_numbers: list[int], header: list[str], source: str) -> np.ndarray:
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        pass
    for r, fields in enumerate(rows):
        for c, value in enumerate(fields):
            try:
                float(value)
            except ValueError:
                raise DemoFormatError(
                    source, line_numbers[r], f"non-numeric value {value!r} in column {header[c]!r}"
                ) from None
    raise AssertionError("unreachable: numpy rejected values that Python accepts")


def read_tlog(path: str | Path) -> RawTrack:
    """Poses of the vehicle in a telemetry log; raise :class:`DemoFormatError` if there are none."""
    from groundstation.wire import tlog
    from groundstation.wire.telemetry import POSE_MESSAGES, PoseAssembler, is_vehicle_heartbeat, samples_to_arrays

    path = Path(path)
    vehicle: int | None = None
    local, mocap = PoseAssembler(), PoseAssembler()
    local_samples, mocap_samples = [], []
    try:
        for _, msg in tlog.read_tlog(path):
            kind = msg.get_type()
            if vehicle is None and is_vehicle_heartbeat(msg):
                vehicle = msg.get_srcSystem()
            if kind not in POSE_MESSAGES:
                continue
            if kind == "ATT_POS_MOCAP":
                mocap_samples.append(mocap.add(msg))
            elif vehicle is None or msg.get_srcSystem() == vehicle:
                sample = local.add(msg)
                if sample is not None:
                    local_samples.append(sample)
    except (OSError, ValueError) as exc:
        raise DemoFormatError(path, None, f"cannot read telemetry log: {exc}") from exc
    samples = _longest_boot(local_samples) or mocap_samples
    if not samples:
        raise DemoFormatError(path, None, "no LOCAL_POSITION_NED + ATTITUDE or ATT_POS_MOCAP poses in this log")
    t, pose, vel = samples_to_arrays(samples)
    if t.shape[0] < MIN_SAMPLES:
        raise DemoFormatError(path, None, f"only {t.shape[0]} poses; at least {MIN_SAMPLES} are needed")
    return RawTrack(t_s=t, pose=pose, vel=vel, source=str(path))


def _longest_boot(samples: list) -> list:
    """The poses of the boot with the most of them: time since boot restarts at a reboot, and two boots
    sorted together would interleave two recordings (boots numbered as the 3-D reader numbers them)."""
    from groundstation.ingest.logstreams import boot_numbers  # the 3-D reader imports this module

    if not samples:
        return []
    boots = boot_numbers(np.array([s.t_s for s in samples]))
    largest = int(np.argmax(np.bincount(boots)))
    return [s for s, b in zip(samples, boots, strict=True) if b == largest]


def read_raw(path: str | Path) -> RawTrack:
    """Read a demonstration: ``.tlog`` as a telemetry log, anything else as CSV."""
    if Path(path).suffix.lower() == ".tlog":
        return read_tlog(path)
    return read_csv(path)


def load_demonstration(
    path: str | Path, rate_hz: float = PLANAR.rate_hz, smooth_window_s: float = PLANAR.smooth_window_s
) -> Demonstration:
    """Read a demonstration file (CSV or .tlog) and resample it to ``rate_hz``."""
    return resample(read_raw(path), rate_hz=rate_hz, smooth_window_s=smooth_window_s)
