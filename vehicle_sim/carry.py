"""Carried mode: the disarmed vehicle follows a demonstration file, as if hand-carried under motion capture.

The CSV needs a header row with ``t,y,z,theta`` (seconds, metres, radians;
other columns are ignored). The pose is interpolated linearly in sim time
(theta unwrapped first, so a flip is carried through, not jumped across).
The reported rates are a central difference over +-``RATE_HALF_WINDOW_S``, the
kind of smoothed velocity a vehicle's estimator reports, not the raw difference
of consecutive (noisy) capture samples.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass

import numpy as np

from vehicle_sim.model.planar import N_STATE

REQUIRED = ("t", "y", "z", "theta")
RATE_HALF_WINDOW_S = 0.05


class CarryFileError(ValueError):
    """A demonstration file that cannot be carried; the message names file, line and problem."""


@dataclass(frozen=True)
class CarryTrack:
    """A demonstration as sample arrays, times starting at 0."""

    t_s: np.ndarray
    y_m: np.ndarray
    z_m: np.ndarray
    theta_rad: np.ndarray

    @property
    def duration_s(self) -> float:
        """Length of the track in seconds."""
        return float(self.t_s[-1])

    def pose_at(self, t_s: float) -> tuple[float, float, float]:
        """Interpolated ``(y, z, theta)`` at ``t_s`` clamped to the track."""
        t = min(max(t_s, 0.0), self.duration_s)
        return (
            float(np.interp(t, self.t_s, self.y_m)),
            float(np.interp(t, self.t_s, self.z_m)),
            float(np.interp(t, self.t_s, self.theta_rad)),
        )

    def state_at(self, t_s: float) -> np.ndarray:
        """Full state at ``t_s`` (clamped to the track): pose interpolated, rates by central difference."""
        x = np.zeros(N_STATE)
        x[0:3] = self.pose_at(t_s)
        if len(self.t_s) > 1 and t_s < self.duration_s:
            lo = max(0.0, t_s - RATE_HALF_WINDOW_S)
            hi = min(self.duration_s, t_s + RATE_HALF_WINDOW_S)
            if hi > lo:
                x[3:6] = (np.array(self.pose_at(hi)) - np.array(self.pose_at(lo))) / (hi - lo)
        return x


def load_track(path: str) -> CarryTrack:
    """Read a demonstration CSV; CarryFileError naming file and line on any problem."""
    try:
        f = open(path, newline="")
    except OSError as exc:
        raise CarryFileError(f"{path}: cannot open: {exc.strerror}") from exc
    with f:
        # blank lines and '#' comment lines are skipped anywhere (the ground station's format allows them)
        numbered = (
            (n, line) for n, line in enumerate(f, start=1) if line.strip() and not line.lstrip().startswith("#")
        )
        try:
            header_line, header_text = next(numbered)
        except StopIteration:
            raise CarryFileError(f"{path}:1: empty file, expected a header with t,y,z,theta") from None
        names = [h.strip().lower() for h in next(csv.reader([header_text]))]
        missing = [n for n in REQUIRED if n not in names]
        if missing:
            raise CarryFileError(f"{path}:{header_line}: header lacks column(s) {','.join(missing)} (need t,y,z,theta)")
        idx = [names.index(n) for n in REQUIRED]
        rows: list[tuple[float, float, float, float]] = []
        for lineno, text in numbered:
            row = next(csv.reader([text]))
            try:
                vals = tuple(float(row[i]) for i in idx)
            except IndexError:
                raise CarryFileError(f"{path}:{lineno}: expected {len(names)} columns, got {len(row)}") from None
            except ValueError:
                raise CarryFileError(f"{path}:{lineno}: not a number in t,y,z,theta") from None
            if not all(math.isfinite(v) for v in vals):
                raise CarryFileError(f"{path}:{lineno}: non-finite value")
            if rows and vals[0] <= rows[-1][0]:
                raise CarryFileError(f"{path}:{lineno}: time {vals[0]} does not increase")
            rows.append(vals)  # type: ignore[arg-type]  # four values, one per REQUIRED column
    if len(rows) < 2:
        raise CarryFileError(f"{path}: needs at least two samples")
    a = np.array(rows)
    return CarryTrack(a[:, 0] - a[0, 0], a[:, 1], a[:, 2], np.unwrap(a[:, 3]))
