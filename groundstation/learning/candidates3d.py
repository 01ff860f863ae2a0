"""Candidate 3-D subgoals: a bounded set of observed poses (ICRA 2013 eq. 5), at outdoor resolutions.

Poses are binned on a grid of ``horizontal_res_m`` north and east, ``vertical_res_m`` up and ``yaw_res_rad`` in
wrapped yaw; each occupied cell contributes the observed pose nearest the mean of its poses (so every candidate
is an observed state). Defaults suit metre-scale outdoor flight: 2 m horizontally (a GPS track's wander),
1 m vertically (barometric altitude is steadier), 30 degrees of heading. While more than ``max_candidates``
cells are occupied, the horizontal resolution is coarsened by 1.5, the vertical one too but no further than
``max_vertical_res_m`` (2 m: a waypoint must be matched within 3 m vertically), and the heading only once the
horizontal cells are 4 times their initial size (a leg flies at one heading, so headings add few cells), so
memory stays ``O(N * max_candidates)`` however long the flight is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from groundstation.learning.candidates import cell_representatives
from vehicle_sim.protocol.angles import wrap_angle

DEFAULT_HORIZONTAL_RES_M = 2.0
DEFAULT_VERTICAL_RES_M = 1.0
DEFAULT_YAW_RES_RAD = math.radians(30.0)
DEFAULT_MAX_CANDIDATES_3D = 300


@dataclass(frozen=True)
class Candidates3D:
    """Candidate subgoals chosen among the observations."""

    index: np.ndarray
    """(G,) observation index of each candidate, increasing."""
    pose: np.ndarray
    """(G, 4) candidate poses ``(north, east, up, yaw)`` with yaw wrapped."""
    resolution: tuple[float, float, float]
    """Grid finally used: horizontal metres, vertical metres, yaw radians."""

    @property
    def g(self) -> int:
        """Number of candidates."""
        return int(self.index.shape[0])


def turning_points(
    vel: np.ndarray,
    segment: np.ndarray,
    rate_hz: float,
    window_s: float = 2.0,
    turn_rad: float = math.radians(10.0),
    speed_change_m_s: float = 1.0,
    climb_change_m_s: float = 0.5,
    stop_m_s: float = 0.5,
) -> np.ndarray:
    """(N,) mask of the samples where the motion changes, comparing the mean velocity over the ``window_s``
    before a sample with the mean over the ``window_s`` after it: the heading turns by more than ``turn_rad``
    (while moving horizontally faster than ``speed_change_m_s``), the horizontal speed changes by more than
    ``speed_change_m_s`` or the vertical one by more than ``climb_change_m_s`` (a climb or descent starts or
    ends); and where the vehicle is slower than ``stop_m_s`` (a hover), and the ends of each segment.

    Horizontal and vertical motion are judged apart, as an autopilot limits them apart: the wobble of the
    horizontal velocity during a vertical climb is no turn.
    """
    n = vel.shape[0]
    w = max(1, int(round(window_s * rate_hz)))
    csum = np.vstack([np.zeros((1, 3)), np.cumsum(vel[:, :3], axis=0)])
    idx = np.arange(n)
    seg_start = np.searchsorted(segment, segment, side="left")
    seg_stop = np.searchsorted(segment, segment, side="right")
    lo, hi = np.maximum(idx - w, seg_start), np.minimum(idx + w, seg_stop)
    before = (csum[idx + 1] - csum[lo]) / (idx + 1 - lo)[:, None]
    after = (csum[hi] - csum[idx]) / (hi - idx)[:, None]
    h_before, h_after = np.hypot(before[:, 0], before[:, 1]), np.hypot(after[:, 0], after[:, 1])
    cos = np.sum(before[:, :2] * after[:, :2], axis=1) / np.maximum(h_before * h_after, 1e-12)
    moving = np.minimum(h_before, h_after) > speed_change_m_s
    mask = (moving & (cos < math.cos(turn_rad))) | (np.abs(h_after - h_before) > speed_change_m_s)
    mask |= np.abs(after[:, 2] - before[:, 2]) > climb_change_m_s
    mask |= np.linalg.norm(vel[:, :3], axis=1) < stop_m_s
    mask[seg_start == idx] = True
    mask[seg_stop - 1 == idx] = True
    return mask


def reduce_candidates_3d(
    pose: np.ndarray,
    horizontal_res_m: float = DEFAULT_HORIZONTAL_RES_M,
    vertical_res_m: float = DEFAULT_VERTICAL_RES_M,
    yaw_res_rad: float = DEFAULT_YAW_RES_RAD,
    max_candidates: int = DEFAULT_MAX_CANDIDATES_3D,
    max_vertical_res_m: float = 2.0,
    mask: np.ndarray | None = None,
) -> Candidates3D:
    """Choose at most ``max_candidates`` observed poses ``(N, 4)`` covering the flight (see module docstring);
    only among ``mask`` (e.g. :func:`turning_points`) when given."""
    if min(horizontal_res_m, vertical_res_m, yaw_res_rad) <= 0:
        raise ValueError("candidate resolutions must be positive")
    if max_candidates < 1:
        raise ValueError("max_candidates must be at least 1")
    among = np.flatnonzero(mask) if mask is not None else np.arange(pose.shape[0])
    pose_all, pose = pose, pose[among]
    yaw = wrap_angle(pose[:, 3])
    h, v, r = horizontal_res_m, vertical_res_m, yaw_res_rad
    while True:
        keys = np.floor(np.column_stack([pose[:, 0] / h, pose[:, 1] / h, pose[:, 2] / v, (yaw + math.pi) / r]))
        # yaw as a unit vector, so the mean of a cell respects wrapping
        features = np.column_stack([pose[:, 0] / h, pose[:, 1] / h, pose[:, 2] / v, np.cos(yaw) / r, np.sin(yaw) / r])
        idx = cell_representatives(features, keys.astype(np.int64))
        if idx.shape[0] <= max_candidates:
            break
        h, v = h * 1.5, min(v * 1.5, max(vertical_res_m, max_vertical_res_m))
        if h > 4.0 * horizontal_res_m:
            r = min(r * 1.5, 2 * math.pi)
    cand = pose[idx].copy()
    cand[:, 3] = wrap_angle(cand[:, 3])
    del pose_all
    return Candidates3D(index=among[idx], pose=cand, resolution=(h, v, r))
