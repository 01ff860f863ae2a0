"""The demonstration on the flight's clock: re-timed so its subgoal arrivals line up with the flight's.

The demonstrator and the vehicle visit the same subgoals in the same order, at different speeds. Each
visit gives an anchor: the demonstration's closest approach to the subgoal (:func:`visit_times`) and
the flight's MISSION_ITEM_REACHED of the waypoint flown for that visit (:func:`flight_visit_times`).
Between anchors demonstration time is stretched linearly; before the first and after the last it runs
at its own pace (:func:`retime`). Then altitude and roll of both can be read on one time axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from groundstation.review.labels import PlanarItemLike, subgoal_of_item

VISIT_RADIUS_M = 0.15
"""A pass within this distance of a subgoal counts as a visit of it."""
CMD_NAV_WAYPOINT = 16


def visit_times(
    t_s: np.ndarray, yz_m: np.ndarray, targets_yz_m: np.ndarray, radius_m: float = VISIT_RADIUS_M
) -> np.ndarray:
    """Time of the closest approach to each target in turn, each visit after the previous one; NaN for
    a target the path never comes within ``radius_m`` of (later visits are still looked for)."""
    t = np.asarray(t_s, dtype=np.float64)
    yz = np.asarray(yz_m, dtype=np.float64)
    out = np.full(len(targets_yz_m), np.nan)
    cursor = 0
    for j, target in enumerate(np.asarray(targets_yz_m, dtype=np.float64).reshape(-1, 2)):
        d = np.linalg.norm(yz[cursor:] - target, axis=1)
        inside = np.flatnonzero(d < radius_m)
        if inside.size == 0:
            continue
        start = int(inside[0])
        leaves = np.flatnonzero(d[start:] >= radius_m)
        end = start + (int(leaves[0]) if leaves.size else d.shape[0] - start)
        best = start + int(np.argmin(d[start:end]))
        out[j] = t[cursor + best]
        cursor += best + 1
    return out


def flight_visit_times(
    sequence: Sequence[int],
    items: Sequence[PlanarItemLike],
    subgoals: Sequence,
    reached: Sequence[tuple[float, float, int]],
) -> np.ndarray:
    """Vehicle boot time at which the waypoint flown for each visit of ``sequence`` was reached (NaN if
    no waypoint of the mission is at that subgoal in turn, or it was never reported reached)."""
    reached_at = {seq: t_boot for t_boot, _, seq in reached}
    waypoints = [(i.seq, subgoal_of_item(i, subgoals)) for i in items if i.command == CMD_NAV_WAYPOINT]
    out = np.full(len(sequence), np.nan)
    cursor = 0
    for j, k in enumerate(sequence):
        for w in range(cursor, len(waypoints)):
            if waypoints[w][1] == k:
                out[j] = reached_at.get(waypoints[w][0], np.nan)
                cursor = w + 1
                break
    return out


def anchors(demo_visit_s: np.ndarray, flight_visit_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The visits known on both clocks, kept only while both clocks increase."""
    d_out: list[float] = []
    f_out: list[float] = []
    for d, f in zip(
        np.asarray(demo_visit_s, dtype=np.float64), np.asarray(flight_visit_s, dtype=np.float64), strict=True
    ):
        if np.isfinite(d) and np.isfinite(f) and (not d_out or (d > d_out[-1] and f > f_out[-1])):
            d_out.append(float(d))
            f_out.append(float(f))
    return np.array(d_out), np.array(f_out)


def retime(t_demo_s: np.ndarray, demo_anchor_s: np.ndarray, flight_anchor_s: np.ndarray) -> np.ndarray:
    """Demonstration times mapped to flight times through the anchors (piecewise linear, the
    demonstration's own pace outside them). Needs at least one anchor."""
    t = np.asarray(t_demo_s, dtype=np.float64)
    d, f = np.asarray(demo_anchor_s, dtype=np.float64), np.asarray(flight_anchor_s, dtype=np.float64)
    if d.size == 0:
        raise ValueError("retime needs at least one anchor")
    out = np.interp(t, d, f)
    out = np.where(t < d[0], t - d[0] + f[0], out)
    return np.where(t > d[-1], t - d[-1] + f[-1], out)


def on_branch_of(angle_deg: np.ndarray, reference_deg: np.ndarray) -> np.ndarray:
    """``angle_deg`` shifted by whole turns to lie within half a turn of ``reference_deg`` sample by sample,
    NaN where the shift changes, so a plot breaks there instead of drawing a 360-degree jump. (Two flips
    the opposite way round, +180 and -180 degrees, are then drawn on top of each other.)"""
    angle = np.asarray(angle_deg, dtype=np.float64)
    turns = np.round((np.asarray(reference_deg, dtype=np.float64) - angle) / 360.0)
    out = angle + 360.0 * turns
    out[np.flatnonzero(np.diff(turns) != 0) + 1] = np.nan
    return out
