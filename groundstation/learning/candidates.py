"""Candidate subgoals: a bounded set of observed poses (ICRA 2013 eq. 5).

Every observed pose could be a subgoal, but N candidates would make the
likelihood matrix N x N. Poses are binned on a grid of ``position_res_m`` in y
and z and ``roll_res_rad`` in wrapped roll; each occupied cell contributes the
observed pose nearest the mean of the cell's poses (so every candidate is still
an observed state). If more than ``max_candidates`` cells are occupied, the
resolution is coarsened by a factor 1.5 until they fit, so memory stays
``O(N * max_candidates)`` however long the demonstration is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle_sim.protocol.angles import wrap_angle

DEFAULT_POSITION_RES_M = 0.05
DEFAULT_ROLL_RES_RAD = math.radians(15.0)
DEFAULT_MAX_CANDIDATES = 400


@dataclass(frozen=True)
class Candidates:
    """Candidate subgoals chosen among the observations."""

    index: np.ndarray
    """(G,) observation index of each candidate, increasing."""
    pose: np.ndarray
    """(G, 3) candidate poses ``(y, z, theta)`` with theta wrapped."""
    position_res_m: float
    """Grid resolution in y and z finally used."""
    roll_res_rad: float
    """Grid resolution in roll finally used."""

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


def _representatives(pose: np.ndarray, pos_res: float, roll_res: float) -> np.ndarray:
    roll = wrap_angle(pose[:, 2])
    keys = np.column_stack(
        [np.floor(pose[:, 0] / pos_res), np.floor(pose[:, 1] / pos_res), np.floor((roll + math.pi) / roll_res)]
    ).astype(np.int64)
    # roll as a unit vector, so the mean of a cell respects wrapping
    features = np.column_stack([pose[:, 0], pose[:, 1], np.cos(roll), np.sin(roll)])
    scale = np.array([1.0 / pos_res, 1.0 / pos_res, 1.0 / roll_res, 1.0 / roll_res])
    return cell_representatives(features, keys, scale)


def reduce_candidates(
    pose: np.ndarray,
    position_res_m: float = DEFAULT_POSITION_RES_M,
    roll_res_rad: float = DEFAULT_ROLL_RES_RAD,
    max_candidates: int = DEFAULT_MAX_CANDIDATES,
) -> Candidates:
    """Choose at most ``max_candidates`` observed poses covering the demonstration."""
    if position_res_m <= 0 or roll_res_rad <= 0:
        raise ValueError("candidate resolutions must be positive")
    if max_candidates < 1:
        raise ValueError("max_candidates must be at least 1")
    pos_res, roll_res = position_res_m, roll_res_rad
    while True:
        idx = _representatives(pose, pos_res, roll_res)
        if idx.shape[0] <= max_candidates:
            break
        pos_res *= 1.5
        roll_res = min(roll_res * 1.5, 2 * math.pi)
    cand = pose[idx].copy()
    cand[:, 2] = wrap_angle(cand[:, 2])
    return Candidates(index=idx, pose=cand, position_res_m=pos_res, roll_res_rad=roll_res)


NEAR_POSITION_M = 0.15
NEAR_ROLL_RAD = math.radians(30.0)


def near_matrix(pose: np.ndarray, position_m: float = NEAR_POSITION_M, roll_rad: float = NEAR_ROLL_RAD) -> np.ndarray:
    """(G, G) booleans: candidates within ``position_m`` in position and ``roll_rad`` in wrapped roll.

    The sampler's partition-targeted merge-split moves propose merging two partitions whose most probable
    subgoals are near (the posterior decides whether to accept), so a duplicate subgoal is found however
    little of the demonstration it holds.
    """
    pose = np.asarray(pose, dtype=np.float64)
    dpos = np.hypot(pose[:, None, 0] - pose[None, :, 0], pose[:, None, 1] - pose[None, :, 1])
    droll = np.abs(wrap_angle(pose[:, None, 2] - pose[None, :, 2]))
    return (dpos <= position_m) & (droll <= roll_rad)
