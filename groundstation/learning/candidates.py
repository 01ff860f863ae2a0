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

from vehicle_sim.model.angles import wrap_angle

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


def _representatives(pose: np.ndarray, pos_res: float, roll_res: float) -> np.ndarray:
    roll = wrap_angle(pose[:, 2])
    digits = [
        np.floor(pose[:, 0] / pos_res).astype(np.int64),
        np.floor(pose[:, 1] / pos_res).astype(np.int64),
        np.floor((roll + math.pi) / roll_res).astype(np.int64),
    ]
    key = np.zeros(pose.shape[0], dtype=np.int64)
    for d in digits:  # one mixed-radix integer per cell, ordered as the (y, z, roll) cells
        d = d - d.min()
        key = key * (int(d.max()) + 1) + d
    _, cell, counts = np.unique(key, return_inverse=True, return_counts=True)
    n_cells = counts.shape[0]
    # Mean pose of each cell (roll as a unit vector so the mean respects wrapping).
    feats = np.column_stack([pose[:, 0], pose[:, 1], np.cos(roll), np.sin(roll)])
    sums = np.column_stack([np.bincount(cell, weights=feats[:, k], minlength=n_cells) for k in range(4)])
    means = sums / counts[:, None]
    scale = np.array([1.0 / pos_res, 1.0 / pos_res, 1.0 / roll_res, 1.0 / roll_res])
    dist = np.sum(((feats - means[cell]) * scale) ** 2, axis=1)
    # Within each cell, pick the observation with the smallest distance to the mean.
    order = np.lexsort((dist, cell))
    first = np.ones(order.shape[0], dtype=bool)
    first[1:] = cell[order[1:]] != cell[order[:-1]]
    return np.sort(order[first])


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
