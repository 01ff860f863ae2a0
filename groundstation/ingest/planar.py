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

from pathlib import Path

import numpy as np

from groundstation.frames import PLANAR
from groundstation.ingest.csvtable import Columns, parse_table, read_text
from groundstation.ingest.errors import MAX_GAP_S, MIN_SAMPLES, DemoFormatError
from groundstation.ingest.track import Demonstration, RawTrack, resample

REQUIRED_COLUMNS = ("t", "y", "z", "theta")
VELOCITY_COLUMNS = ("vy", "vz", "omega")
MAX_MEDIAN_STEP_S = 0.5
"""Samples further apart than this (median) cannot show a maneuver; it is also how t in ms, us or ns looks."""


PLANAR_COLUMNS = Columns(required=REQUIRED_COLUMNS, groups=(VELOCITY_COLUMNS,), needs="header must name t,y,z,theta")


def read_csv(path: str | Path) -> RawTrack:
    """Parse and check a demonstration CSV; raise :class:`DemoFormatError` on any problem."""
    return parse_csv_text(read_text(path), str(Path(path)))


def parse_csv_text(text: str, source: str) -> RawTrack:
    """Parse planar demonstration CSV text; ``source`` names it in error messages."""
    table = parse_table(text, source, PLANAR_COLUMNS)
    col = table.columns
    t = col["t"]
    _check_time_steps(t, np.diff(t), table.lines, source, table.header_line)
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


def read_tlog(path: str | Path) -> RawTrack:
    """Poses of the vehicle in a telemetry log; raise :class:`DemoFormatError` if there are none."""
    from groundstation.wire import tlog
    from groundstation.wire.telemetry import (
        POSE_MESSAGES,
        PoseAssembler,
        PoseSample,
        is_vehicle_heartbeat,
        samples_to_arrays,
    )

    path = Path(path)
    vehicle: int | None = None
    local, mocap = PoseAssembler(), PoseAssembler()
    local_samples: list[PoseSample] = []
    mocap_samples: list[PoseSample] = []
    try:
        for _, msg in tlog.read_tlog(path):
            kind = msg.get_type()
            if vehicle is None and is_vehicle_heartbeat(msg):
                vehicle = msg.get_srcSystem()
            if kind not in POSE_MESSAGES:
                continue
            if kind == "ATT_POS_MOCAP":
                sample = mocap.add(msg)
                if sample is not None:  # (a message its decoder refuses gives none)
                    mocap_samples.append(sample)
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
