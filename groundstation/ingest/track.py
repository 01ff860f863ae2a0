"""Demonstrations in any frame: samples as read (:class:`RawTrack`), the learner's :class:`Demonstration`, and the
one resampler between them.

Resampling (:func:`resample`): the raw track is cut into segments wherever two samples are more than
``max_gap_s`` apart (a telemetry drop-out is not interpolated across); each segment is put on a uniform grid at
its median source rate with the frame's angle unwrapped, smoothed with a quadratic Savitzky-Golay filter of
about ``smooth_window_s`` (at least 5 samples, odd, at most the segment), differentiated by the same filter
where the source holds no rates, and sampled at ``rate_hz``. Segments shorter than ``min_segment_s`` are
dropped. A planar demonstration is one segment (its readers refuse gaps); a flight log may have several.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from groundstation.frames import Frame, frame_of_width
from groundstation.ingest.errors import MIN_SAMPLES, DemoFormatError
from groundstation.ingest.savgol import savgol
from vehicle_sim.protocol.geodesy import Home

if TYPE_CHECKING:
    from groundstation.ingest.log_mission import FlightMission

MAX_GRID_SAMPLES = 20_000_000
"""Resampling grid size past which the time column cannot be seconds of one demonstration."""


@dataclass(frozen=True)
class RawTrack:
    """Samples of one track as read (strictly increasing times), before resampling."""

    t_s: np.ndarray
    """(M,) sample times, seconds."""
    pose: np.ndarray
    """(M, D) poses in the frame's columns; the angle wrapped or not."""
    vel: np.ndarray | None
    """(M, D) measured rates of the pose columns (NaN in a column the source does not measure), or None."""
    source: str
    """Where the samples came from (file path), for messages."""
    roll_pitch: np.ndarray | None = None
    """(M, 2) roll and pitch, radians, when a 3-D source has them (smoothed along with the pose)."""
    frame: Frame = field(default=None)  # type: ignore[assignment]
    """The frame of ``pose``; by default the one whose poses have D columns."""

    def __post_init__(self) -> None:
        if self.frame is None:
            object.__setattr__(self, "frame", frame_of_width(self.pose.shape[1]))
        m, d = self.t_s.shape[0], self.frame.dim
        for name, value, shape in (
            ("pose", self.pose, (m, d)),
            ("vel", self.vel, (m, d)),
            ("roll_pitch", self.roll_pitch, (m, 2)),
        ):
            if value is not None and value.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {value.shape}")


@dataclass(frozen=True)
class Demonstration:
    """Poses and actions of one demonstration (one flight) at the learning rate."""

    t_s: np.ndarray
    """(N,) sample times, seconds from the first sample; uniform at ``rate_hz`` within a segment."""
    pose: np.ndarray
    """(N, D) poses in the frame's columns; the angle unwrapped (continuous) within a segment."""
    vel: np.ndarray
    """(N, D) the demonstrated actions: the rates of the pose columns."""
    rate_hz: float
    """Sample rate within segments."""
    source: str = ""
    """Where it came from (file path), for messages and reports."""
    frame: Frame = field(default=None)  # type: ignore[assignment]
    """The frame of ``pose``; by default the one whose poses have D columns."""
    segment: np.ndarray = field(default=None)  # type: ignore[arg-type]  # None: filled in __post_init__
    """(N,) index of the continuous segment each sample belongs to (all 0 without gaps)."""
    roll_pitch: np.ndarray | None = None
    """(N, 2) roll and pitch, radians, when a 3-D source has them."""
    flight: int | None = None
    """1-based index of the flight in its log (None for a file that is one demonstration, e.g. a CSV)."""
    home: Home | None = None
    """The log's home (the origin of ``pose``), when the log holds one."""
    home_source: str = ""
    """Where ``home`` came from: ``"log"`` (a home message) or ``"arming position"``."""
    t0_s: float = 0.0
    """Source time of the first sample (the autopilot's boot time for a log), to line the flight up with it."""
    mission: FlightMission | None = None
    """The mission the log holds for this flight (items and those reported reached), when it holds one."""

    def __post_init__(self) -> None:
        if self.frame is None:
            object.__setattr__(self, "frame", frame_of_width(self.pose.shape[1] if self.pose.ndim == 2 else 0))
        n, d = self.t_s.shape[0], self.frame.dim
        if self.segment is None:
            object.__setattr__(self, "segment", np.zeros(n, dtype=np.int64))
        if self.pose.shape != (n, d) or self.vel.shape != (n, d) or self.segment.shape != (n,):
            raise ValueError(
                f"pose and vel must be ({n}, {d}), segment ({n},); got {self.pose.shape}, {self.vel.shape}, "
                f"{self.segment.shape}"
            )
        if self.roll_pitch is not None and self.roll_pitch.shape != (n, 2):
            raise ValueError(f"roll_pitch must be ({n}, 2), got {self.roll_pitch.shape}")

    @property
    def n(self) -> int:
        """Number of samples (observations)."""
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        """Time from first to last sample."""
        return float(self.t_s[-1] - self.t_s[0]) if self.n else 0.0


def segment_bounds(t_s: np.ndarray, max_gap_s: float) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` index ranges of ``t_s`` between gaps longer than ``max_gap_s``."""
    cuts = np.flatnonzero(np.diff(t_s) > max_gap_s) + 1
    edges = np.concatenate([[0], cuts, [t_s.shape[0]]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def savgol_window(window_s: float, dt_s: float, n: int) -> int:
    """Odd Savitzky-Golay window of about ``window_s`` (at least 5 samples, at most ``n``); 0 if ``n < 5``."""
    w = max(5, int(round(window_s / dt_s)) | 1)
    while w > n:
        w -= 2
    return w if w >= 5 else 0


def _smooth(values: np.ndarray, window: int, dt_s: float, deriv: int) -> np.ndarray:
    if window:
        return savgol(values, window, 2, deriv=deriv, delta=dt_s)  # scipy.signal's, without its 2-3 s import
    return np.gradient(values, dt_s, axis=0) if deriv else values


def _resample_segment(
    t: np.ndarray,
    cols: np.ndarray,
    measured: np.ndarray,
    rate_hz: float,
    smooth_window_s: float,
    source: str,
    source_dt_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One gap-free segment: ``cols`` (M, C) smoothed and the rates of its first ``measured.shape[1]`` columns
    (measured where a column of ``measured`` is all finite, else derived), at ``rate_hz``; the smoothing grid's
    step is the samples' median interval unless ``source_dt_s`` is given."""
    dt = float(np.median(np.diff(t))) if source_dt_s is None else source_dt_s
    span_steps = (t[-1] - t[0]) / dt
    if span_steps > MAX_GRID_SAMPLES:
        raise DemoFormatError(
            source,
            None,
            f"{t[-1] - t[0]:.6g} s of samples {dt:g} s apart is {span_steps:.3g} steps: not one demonstration in "
            "seconds",
        )
    n_src = int(math.floor(span_steps + 1e-6)) + 1
    t_src = t[0] + dt * np.arange(n_src)
    grid = np.column_stack([np.interp(t_src, t, c) for c in cols.T])
    window = savgol_window(smooth_window_s, dt, n_src)
    smooth = _smooth(grid, window, dt, 0)
    d = measured.shape[1]
    measured_cols = np.flatnonzero(np.all(np.isfinite(measured), axis=0))
    if measured_cols.shape[0] == d:
        rates = np.column_stack([np.interp(t_src, t, measured[:, k]) for k in range(d)])
    else:
        rates = _smooth(grid[:, :d], window, dt, 1)
        for k in measured_cols:
            rates[:, k] = np.interp(t_src, t, measured[:, k])
    t_out = t_src[0] + np.arange(int(math.floor((t_src[-1] - t_src[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    values = np.column_stack([np.interp(t_out, t_src, c) for c in smooth.T])
    rates_out = np.column_stack([np.interp(t_out, t_src, c) for c in rates.T])
    return t_out, values, rates_out


def resample(
    raw: RawTrack,
    rate_hz: float | None = None,
    smooth_window_s: float | None = None,
    max_gap_s: float | None = None,
    min_segment_s: float | None = None,
    source_dt_s: float | None = None,
    **meta,
) -> Demonstration:
    """Smooth, differentiate where needed and resample a raw track (module docstring; None: the frame's
    default); ``meta`` (``flight``, ``home``, ``home_source``, ``mission``) goes to the :class:`Demonstration`.
    ``source_dt_s`` fixes the smoothing grid's step (a stream holds it so that samples already seen keep their
    values). DemoFormatError when fewer than ``MIN_SAMPLES`` samples survive."""
    frame = raw.frame
    rate_hz = frame.rate_hz if rate_hz is None else rate_hz
    smooth_window_s = frame.smooth_window_s if smooth_window_s is None else smooth_window_s
    max_gap_s = frame.max_gap_s if max_gap_s is None else max_gap_s
    min_segment_s = frame.min_segment_s if min_segment_s is None else min_segment_s
    if not rate_hz > 0:
        raise ValueError(f"rate must be positive, got {rate_hz}")
    m, d = raw.t_s.shape[0], frame.dim
    extra = raw.roll_pitch if raw.roll_pitch is not None else np.empty((m, 0))
    measured = raw.vel if raw.vel is not None else np.full((m, d), np.nan)
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for start, stop in segment_bounds(raw.t_s, max_gap_s):
        t = raw.t_s[start:stop]
        if stop - start < 2 or t[-1] - t[0] < min_segment_s:
            continue
        cols = np.hstack([raw.pose[start:stop], extra[start:stop]])
        cols[:, frame.angle] = np.unwrap(cols[:, frame.angle])
        pieces.append(
            _resample_segment(t, cols, measured[start:stop], rate_hz, smooth_window_s, raw.source, source_dt_s)
        )
    n = sum(p[0].shape[0] for p in pieces)
    if n < MIN_SAMPLES:
        span = float(raw.t_s[-1] - raw.t_s[0]) if m else 0.0
        if len(pieces) == len(segment_bounds(raw.t_s, max_gap_s)) == 1:
            problem = f"{span:.3g} s of data gives only {n} samples at {rate_hz:g} Hz"
        else:
            problem = (
                f"only {n} samples at {rate_hz:g} Hz in segments of at least {min_segment_s:g} s; at least "
                f"{MIN_SAMPLES} are needed"
            )
        raise DemoFormatError(raw.source, None, problem)
    t_out = np.concatenate([p[0] for p in pieces])
    values = np.vstack([p[1] for p in pieces])
    rates = np.vstack([p[2] for p in pieces])
    segment = np.concatenate([np.full(p[0].shape[0], k, dtype=np.int64) for k, p in enumerate(pieces)])
    return Demonstration(
        t_s=t_out - t_out[0],
        pose=values[:, :d],
        vel=rates,
        rate_hz=rate_hz,
        source=raw.source,
        frame=frame,
        segment=segment,
        roll_pitch=values[:, d : d + 2] if extra.shape[1] else None,
        t0_s=float(t_out[0]),
        **meta,
    )
