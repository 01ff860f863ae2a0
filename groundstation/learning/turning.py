"""Where a flight's motion changes: the 3-D learner's candidate subgoals are taken there (a waypoint is where an
autopilot turns, stops or changes its climb), not along straight legs."""

from __future__ import annotations

import math

import numpy as np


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
