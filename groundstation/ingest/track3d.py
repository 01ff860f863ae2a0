"""Three-dimensional demonstrations: the type the 3-D learner reads, and resampling to the learning rate.

Frame: ``north_m``, ``east_m``, ``up_m`` of home (metres on the local tangent plane; home is the log's home
when it has one, else the first position of the track), ``yaw_rad`` from north toward east (MAVLink ATTITUDE's
yaw). The actions are the matching velocities ``(v_north, v_east, v_up, yaw_rate)``.

Resampling (:func:`resample_track`): the raw track is cut into segments wherever two samples are more than
``max_gap_s`` apart (a telemetry drop-out is not interpolated across); each segment is put on a uniform grid at
its median source rate, yaw unwrapped, smoothed with a quadratic Savitzky-Golay filter of ``smooth_window_s``,
differentiated by the same filter where the log holds no velocities, and sampled at ``rate_hz``. Segments
shorter than ``min_segment_s`` are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from groundstation.ingest.errors import MAX_GAP_S, MIN_SAMPLES, DemoFormatError
from groundstation.ingest.savgol import savgol
from vehicle_sim.protocol.geodesy import Home

DEFAULT_RATE_HZ_3D = 5.0
"""Learning rate of 3-D demonstrations: a metre between samples at 5 m/s; outdoor flight gains nothing from more
(on generated mission flights 5 Hz and 10 Hz learn the same subgoals; 5 Hz costs half)."""
DEFAULT_SMOOTH_WINDOW_S_3D = 1.0
"""Savitzky-Golay window: about a second suppresses a GPS track's metre-scale jitter without cutting corners."""
DEFAULT_MAX_GAP_S = MAX_GAP_S
"""Longest gap between samples that is interpolated (the planar reader's limit too); longer gaps split the track
into segments."""
DEFAULT_MIN_SEGMENT_S = 2.0


@dataclass(frozen=True)
class RawTrack3D:
    """Samples of one track as read (time-ordered, strictly increasing times), before resampling."""

    t_s: np.ndarray
    """(M,) sample times, seconds."""
    pose: np.ndarray
    """(M, 4) ``(north_m, east_m, up_m, yaw_rad)`` of home; yaw wrapped or not."""
    source: str
    """File the samples came from, for messages."""
    vel_m_s: np.ndarray | None = None
    """(M, 3) measured ``(v_north, v_east, v_up)``, or None to differentiate the positions."""
    yaw_rate_rad_s: np.ndarray | None = None
    """(M,) measured yaw rate, or None to differentiate the yaw."""
    roll_pitch_rad: np.ndarray | None = None
    """(M, 2) roll and pitch, if the source has them."""

    def __post_init__(self) -> None:
        m = self.t_s.shape[0]
        shapes = {
            "pose": (self.pose, (m, 4)),
            "vel_m_s": (self.vel_m_s, (m, 3)),
            "yaw_rate_rad_s": (self.yaw_rate_rad_s, (m,)),
            "roll_pitch_rad": (self.roll_pitch_rad, (m, 2)),
        }
        for name, (value, shape) in shapes.items():
            if value is not None and value.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {value.shape}")


@dataclass(frozen=True)
class Demonstration3D:
    """Poses and actions of one 3-D demonstration (one flight) at the learning rate."""

    t_s: np.ndarray
    """(N,) sample times, seconds from the first sample; uniform at ``rate_hz`` within a segment."""
    pose: np.ndarray
    """(N, 4) ``(north_m, east_m, up_m, yaw_rad)`` of home; yaw unwrapped (continuous) within a segment."""
    vel: np.ndarray
    """(N, 4) ``(v_north_m_s, v_east_m_s, v_up_m_s, yaw_rate_rad_s)``: the demonstrated actions."""
    rate_hz: float
    """Sample rate within segments."""
    segment: np.ndarray
    """(N,) index of the continuous segment each sample belongs to (segments are separated by gaps)."""
    roll_pitch: np.ndarray | None = None
    """(N, 2) roll and pitch, radians, when the source has them."""
    source: str = ""
    """File it came from."""
    flight: int | None = None
    """1-based index of the flight in its log (None for a file that is one demonstration, e.g. a CSV)."""
    home: Home | None = None
    """The log's home (the origin of ``pose``), when the log holds one."""
    home_source: str = ""
    """Where ``home`` came from: ``"log"`` (a home message) or ``"arming position"``."""
    t0_s: float = 0.0
    """Source time of the first sample (the autopilot's boot time for a log), to line the flight up with it."""

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        if self.pose.shape != (n, 4) or self.vel.shape != (n, 4) or self.segment.shape != (n,):
            raise ValueError(
                f"pose and vel must be ({n}, 4), segment ({n},); got "
                f"{self.pose.shape}, {self.vel.shape}, {self.segment.shape}"
            )
        if self.roll_pitch is not None and self.roll_pitch.shape != (n, 2):
            raise ValueError(f"roll_pitch must be ({n}, 2), got {self.roll_pitch.shape}")

    @property
    def n(self) -> int:
        """Number of samples (observations)."""
        return int(self.t_s.shape[0])


def segment_bounds(t_s: np.ndarray, max_gap_s: float) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` index ranges of ``t_s`` between gaps longer than ``max_gap_s``."""
    cuts = np.flatnonzero(np.diff(t_s) > max_gap_s) + 1
    edges = np.concatenate([[0], cuts, [t_s.shape[0]]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _savgol_window(window_s: float, dt_s: float, n: int) -> int:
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
    t: np.ndarray, cols: np.ndarray, measured_rates: np.ndarray, rate_hz: float, smooth_window_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One gap-free segment: ``cols`` (M, C) smoothed, their rates (measured where finite, else derived)."""
    dt = float(np.median(np.diff(t)))
    n_src = int(math.floor((t[-1] - t[0]) / dt + 1e-6)) + 1
    t_src = t[0] + dt * np.arange(n_src)
    grid = np.column_stack([np.interp(t_src, t, c) for c in cols.T])
    window = _savgol_window(smooth_window_s, dt, n_src)
    smooth = _smooth(grid, window, dt, 0)
    rates = _smooth(grid, window, dt, 1)
    for k in np.flatnonzero(np.all(np.isfinite(measured_rates), axis=0)):
        rates[:, k] = np.interp(t_src, t, measured_rates[:, k])
    t_out = t[0] + np.arange(int(math.floor((t_src[-1] - t[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    pick = [np.interp(t_out, t_src, c) for c in np.hstack([smooth, rates]).T]
    out = np.column_stack(pick)
    c = cols.shape[1]
    return t_out, out[:, :c], out[:, c:]


def resample_track(
    raw: RawTrack3D,
    rate_hz: float = DEFAULT_RATE_HZ_3D,
    smooth_window_s: float = DEFAULT_SMOOTH_WINDOW_S_3D,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    min_segment_s: float = DEFAULT_MIN_SEGMENT_S,
    **meta,
) -> Demonstration3D:
    """Smooth, differentiate where needed and resample a raw track (see the module docstring).

    ``meta`` (``flight``, ``home``, ``home_source``) is passed to the :class:`Demonstration3D`. Raises
    :class:`DemoFormatError` when fewer than ``MIN_SAMPLES`` samples survive.
    """
    if rate_hz <= 0:
        raise ValueError(f"rate must be positive, got {rate_hz}")
    m = raw.t_s.shape[0]
    nan = np.full((m, 1), np.nan)
    pose = raw.pose.copy()
    extra = raw.roll_pitch_rad if raw.roll_pitch_rad is not None else np.empty((m, 0))
    measured = np.hstack(
        [
            raw.vel_m_s if raw.vel_m_s is not None else np.repeat(nan, 3, axis=1),
            raw.yaw_rate_rad_s[:, None] if raw.yaw_rate_rad_s is not None else nan,
            np.repeat(nan, extra.shape[1], axis=1),
        ]
    )
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for start, stop in segment_bounds(raw.t_s, max_gap_s):
        t = raw.t_s[start:stop]
        if stop - start < 2 or t[-1] - t[0] < min_segment_s:
            continue
        cols = np.hstack([pose[start:stop, :3], np.unwrap(pose[start:stop, 3])[:, None], extra[start:stop]])
        pieces.append(_resample_segment(t, cols, measured[start:stop], rate_hz, smooth_window_s))
    n = sum(p[0].shape[0] for p in pieces)
    if n < MIN_SAMPLES:
        raise DemoFormatError(
            raw.source,
            None,
            f"only {n} samples at {rate_hz:g} Hz in segments of at least "
            f"{min_segment_s:g} s; at least {MIN_SAMPLES} are needed",
        )
    t_out = np.concatenate([p[0] for p in pieces])
    values = np.vstack([p[1] for p in pieces])
    rates = np.vstack([p[2] for p in pieces])
    segment = np.concatenate([np.full(p[0].shape[0], k) for k, p in enumerate(pieces)])
    return Demonstration3D(
        t0_s=float(t_out[0]),
        t_s=t_out - t_out[0],
        pose=values[:, :4],
        vel=rates[:, :4],
        rate_hz=rate_hz,
        segment=segment,
        roll_pitch=values[:, 4:6] if extra.shape[1] else None,
        source=raw.source,
        **meta,
    )
