"""Sparse state rewards for many reward functions at once (one column per reward)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class SparseRewards:
    """``G`` state-reward functions, each nonzero on a few states.

    Column ``g`` is ``R_g(s) = sum_j values[g, j] * [s == states[g, j]]``. A
    subgoal reward (eq. 4) has one entry; Abbeel's linear reward over indicator
    features has one entry per feature. Also kept as a per-state CSR index
    (``ptr``, ``col``, ``val``) for the sweep kernels.
    """

    states: np.ndarray
    """(G, m) int64 states carrying reward."""
    values: np.ndarray
    """(G, m) float64 reward at those states."""
    n_states: int
    ptr: np.ndarray = field(init=False, repr=False, compare=False)
    col: np.ndarray = field(init=False, repr=False, compare=False)
    val: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        st = np.atleast_2d(np.asarray(self.states, dtype=np.int64))
        va = np.atleast_2d(np.asarray(self.values, dtype=np.float64))
        if st.shape != va.shape:
            raise ValueError(f"states {st.shape} and values {va.shape} must match")
        if st.size and (st.min() < 0 or st.max() >= self.n_states):
            raise ValueError(f"reward states must be in [0, {self.n_states})")
        if not np.all(np.isfinite(va)):
            raise ValueError("reward values must be finite")
        g, m = st.shape
        flat_s = st.ravel()
        flat_g = np.repeat(np.arange(g, dtype=np.int64), m)
        order = np.argsort(flat_s, kind="stable")
        ptr = np.zeros(self.n_states + 1, dtype=np.int64)
        np.add.at(ptr, flat_s + 1, 1)
        object.__setattr__(self, "states", st)
        object.__setattr__(self, "values", va)
        object.__setattr__(self, "ptr", np.cumsum(ptr))
        object.__setattr__(self, "col", flat_g[order])
        object.__setattr__(self, "val", va.ravel()[order])

    @property
    def n_rewards(self) -> int:
        """Number of reward functions G."""
        return int(self.states.shape[0])

    def at(self, states: np.ndarray) -> np.ndarray:
        """(len(states), G) dense reward values at the given states."""
        states = np.asarray(states, dtype=np.int64)
        out = np.zeros((states.shape[0], self.n_rewards))
        for i, s in enumerate(states):
            lo, hi = self.ptr[s], self.ptr[s + 1]
            np.add.at(out[i], self.col[lo:hi], self.val[lo:hi])
        return out

    def dense(self) -> np.ndarray:
        """(S, G) dense reward matrix (small worlds / tests only)."""
        return self.at(np.arange(self.n_states))


def subgoal_rewards(goals: ArrayLike, n_states: int, c: float = 1.0) -> SparseRewards:
    """One eq.-4 reward per goal state: ``c`` at the goal, 0 elsewhere."""
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 1)
    return SparseRewards(goals, np.full(goals.shape, float(c)), n_states)


def linear_indicator_reward(feature_states: np.ndarray, weights: np.ndarray, n_states: int) -> SparseRewards:
    """One reward ``w . phi(s)`` with indicator features ``phi_j(s) = [s == feature_states[j]]``."""
    fs = np.asarray(feature_states, dtype=np.int64).reshape(1, -1)
    w = np.asarray(weights, dtype=np.float64).reshape(1, -1)
    return SparseRewards(fs, w, n_states)
