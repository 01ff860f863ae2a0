"""Candidate subgoals: a bounded set of observed poses (ICRA 2013 eq. 5), in any frame.

Every observed pose could be a subgoal, but N candidates would make the likelihood matrix N x N. Poses are
binned on a grid with one cell size per axis of the frame (:class:`~groundstation.frames.Axis`: a position's
columns each get cells of its size, an angle is binned wrapped); each occupied cell contributes the observed
pose nearest the mean of the cell's poses, an angle averaged as a unit vector (so every candidate is still an
observed state). While more than ``max_candidates`` cells are occupied the grid is coarsened: each axis' cell
grows by 1.5 per step up to its cap, after its delay (:class:`~groundstation.frames.Axis`). The frames'
defaults: planar 5 cm and 15 degrees of roll, at most 400; 3-D 2 m horizontally (a GPS track's wander), 1 m
vertically (barometric altitude is steadier, and it grows no further than 2 m: a waypoint must be matched within
3 m vertically), 30 degrees of heading (only once the horizontal cells are 4 times their size: a leg flies at
one heading, so headings add few cells), at most 300, and only where the motion changes
(:func:`~groundstation.learning.turning.turning_points`). Memory stays ``O(N * max_candidates)`` however long
the demonstration is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.frames import Frame
from vehicle_sim.protocol.angles import wrap_angle

COARSEN = 1.5
"""Growth of a cell per coarsening step."""


@dataclass(frozen=True)
class Candidates:
    """Candidate subgoals chosen among the observations."""

    index: np.ndarray
    """(G,) observation index of each candidate, increasing."""
    pose: np.ndarray
    """(G, D) candidate poses in the frame's columns, the angle wrapped."""
    resolution: tuple[float, ...]
    """Cell size per axis of the frame finally used."""

    @property
    def g(self) -> int:
        """Number of candidates."""
        return int(self.index.shape[0])


def cell_representatives(features: np.ndarray, keys: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """For each distinct row of ``keys`` (N, K) integers, the index of the row of ``features`` (N, F) nearest
    the cell's mean; the indices come back sorted. Distances are of ``(feature - mean) * scale`` (``scale``
    (F,), default 1), so that a unit is one cell. A cell of two observations has both at the same distance:
    the rounding of that arithmetic picks one, so keep it as it is where results must stay bit for bit."""
    key = np.zeros(keys.shape[0], dtype=np.int64)
    span = 1
    for d in keys.T:  # one mixed-radix integer per cell, ordered as the cells' rows
        d = d - d.min()
        radix = int(d.max()) + 1
        span *= radix
        key = key * radix + d
    if span >= 2**62:  # too many cells for one integer (huge ranges): compare the rows themselves
        _, cell, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    else:
        _, cell, counts = np.unique(key, return_inverse=True, return_counts=True)
    cell = cell.ravel()
    n_cells = counts.shape[0]
    sums = np.column_stack(
        [np.bincount(cell, weights=features[:, k], minlength=n_cells) for k in range(features.shape[1])]
    )
    dev = features - sums[cell] / counts[cell, None]
    dist = np.sum((dev if scale is None else dev * scale) ** 2, axis=1)
    order = np.lexsort((dist, cell))  # within each cell, the observation nearest its mean first
    first = np.ones(order.shape[0], dtype=bool)
    first[1:] = cell[order[1:]] != cell[order[:-1]]
    return np.sort(order[first])


def _cells(pose: np.ndarray, frame: Frame, resolution: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(keys, features, scale) of the grid: one key per column, positions as they are and angles as unit
    vectors (so a cell's mean respects wrapping), each scaled to cells."""
    keys, features, scale = [], [], []
    for axis, res in zip(frame.axes, resolution, strict=True):
        for c in axis.columns:
            if axis.angle:
                a = wrap_angle(pose[:, c])
                keys.append(np.floor((a + np.pi) / res))
                features += [np.cos(a), np.sin(a)]
                scale += [1.0 / res, 1.0 / res]
            else:
                keys.append(np.floor(pose[:, c] / res))
                features.append(pose[:, c])
                scale.append(1.0 / res)
    return np.column_stack(keys).astype(np.int64), np.column_stack(features), np.array(scale)


def coarsened(frame: Frame, initial: tuple[float, ...], current: tuple[float, ...], step: int) -> tuple[float, ...]:
    """The grid after coarsening step ``step`` (1, 2, ...): each axis past its delay grows by :data:`COARSEN` up
    to its cap (or its initial size, if larger)."""
    return tuple(
        res if step <= axis.coarsen_delay else min(res * COARSEN, max(res0, axis.coarsen_cap))
        for axis, res0, res in zip(frame.axes, initial, current, strict=True)
    )


def reduce_candidates(
    pose: np.ndarray,
    frame: Frame,
    resolution: tuple[float, ...] | None = None,
    max_candidates: int | None = None,
    mask: np.ndarray | None = None,
) -> Candidates:
    """At most ``max_candidates`` observed poses (N, D) covering the demonstration (module docstring); only
    among ``mask`` (e.g. :func:`~groundstation.learning.turning.turning_points`) when given. Defaults: the
    frame's."""
    initial = frame.per_axis(resolution, "candidate resolution") or frame.candidate_resolution
    limit = frame.max_candidates if max_candidates is None else max_candidates
    if min(initial) <= 0:
        raise ValueError("candidate resolutions must be positive")
    if limit < 1:
        raise ValueError("max_candidates must be at least 1")
    among = np.flatnonzero(mask) if mask is not None else None
    chosen = pose if among is None else pose[among]
    res, step = initial, 0
    while True:
        keys, features, scale = _cells(chosen, frame, res)
        idx = cell_representatives(features, keys, scale)
        if idx.shape[0] <= limit:
            break
        step += 1
        res = coarsened(frame, initial, res, step)
    cand = chosen[idx].copy()
    cand[:, frame.angle] = wrap_angle(cand[:, frame.angle])
    return Candidates(index=idx if among is None else among[idx], pose=cand, resolution=res)


def within(a: np.ndarray, b: np.ndarray, frame: Frame, tolerance: tuple[float, ...]) -> np.ndarray:
    """``(A, B)`` booleans: poses ``a`` (A, D) and ``b`` (B, D) within ``tolerance`` of each other on every axis
    (a position's Euclidean distance over its columns, an angle's wrapped difference)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    out = np.ones((a.shape[0], b.shape[0]), dtype=bool)
    for axis, tol in zip(frame.axes, tolerance, strict=True):
        if axis.angle:
            (c,) = axis.columns
            d = np.abs(wrap_angle(a[:, None, c] - b[None, :, c]))
        elif len(axis.columns) == 2:
            c0, c1 = axis.columns
            d = np.hypot(a[:, None, c0] - b[None, :, c0], a[:, None, c1] - b[None, :, c1])
        else:
            cols = list(axis.columns)
            d = np.sqrt(np.sum((a[:, None, cols] - b[None, :, cols]) ** 2, axis=2))
        out &= d <= tol
    return out


def near_matrix(pose: np.ndarray, frame: Frame, tolerance: tuple[float, ...]) -> np.ndarray:
    """(G, G) booleans: candidates within ``tolerance`` of each other (:func:`within`).

    The sampler's partition-targeted merge-split moves propose merging two partitions whose most probable
    subgoals are near (the posterior decides whether to accept), so a duplicate subgoal is found however
    little of the demonstration it holds.
    """
    return within(pose, pose, frame, tolerance)
