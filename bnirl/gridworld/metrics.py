"""The 0-1 policy loss of the ICRA 2013 paper (Fig. 3b), with documented tie handling.

Definition: over the observed state-action pairs ``(s_i, a_i)``, the number
where the learned policy's action differs from the demonstrator's (the paper's
count, :func:`policy_mismatches`) and that number divided by the number of
pairs (:func:`policy_loss`, comparable across demonstration lengths). The learned
policy at ``s_i`` is greedy in the learned Q-values ``q[i, :]`` (for BNIRL the Q
of the subgoal of observation i's partition in the posterior mode; for Abbeel
the Q of the learned reward).

Ties. Grid-world Q-values have exact and near ties: with king moves the three
moves that bring the agent one step closer to the subgoal differ by ~1e-6 of
the value far from walls and diagonals, while a step of distance is worth about
half of the Q range at a state. A learner that recovered the right reward must
not be penalised for taking another of the equally good moves, nor for a
planner error on such a near-tie. So the learned policy's action set at
``s_i`` is every action within ``tie_tol`` (default 1 %) of the state's Q range
from the best,

    A(s_i) = {a : q[i, a] >= max q[i] - tie_tol * (max q[i] - min q[i])},

and observation i counts as a match when ``a_i`` is in ``A(s_i)``. When all
actions are (numerically) equal -- the learned reward says nothing at ``s_i`` --
the learned policy is its deterministic greedy choice (lowest index), so an
uninformative reward is not rewarded with a perfect score.
"""

from __future__ import annotations

import numpy as np

DEFAULT_TIE_TOL = 0.01
"""Fraction of a state's Q range within which actions count as equally good."""
FLAT_REL = 1e-12
"""Q range (relative to the largest |Q|) below which a state's Q is treated as flat."""


def greedy_sets(q: np.ndarray, tie_tol: float = DEFAULT_TIE_TOL) -> np.ndarray:
    """(N, A) boolean: the learned policy's equally good actions at each observation."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2:
        raise ValueError(f"q must be (N, A), got shape {q.shape}")
    if not 0.0 <= tie_tol < 1.0:
        raise ValueError(f"tie_tol must be in [0, 1), got {tie_tol}")
    hi = q.max(axis=1, keepdims=True)
    lo = q.min(axis=1, keepdims=True)
    span = hi - lo
    flat = span <= FLAT_REL * np.maximum(np.abs(hi), np.abs(lo))
    sets = q >= hi - tie_tol * span
    first = np.zeros_like(sets)
    first[np.arange(q.shape[0]), np.argmax(q, axis=1)] = True
    return np.where(flat, first, sets)


def policy_matches(q: np.ndarray, actions: np.ndarray, tie_tol: float = DEFAULT_TIE_TOL) -> np.ndarray:
    """(N,) True where the demonstrated action is among the learned policy's actions."""
    actions = np.asarray(actions, dtype=np.int64)
    sets = greedy_sets(q, tie_tol)
    if actions.shape != (sets.shape[0],):
        raise ValueError(f"actions must have shape ({sets.shape[0]},), got {actions.shape}")
    if np.any((actions < 0) | (actions >= sets.shape[1])):
        raise ValueError(f"actions must be in [0, {sets.shape[1]})")
    return sets[np.arange(actions.shape[0]), actions]


def policy_loss(q: np.ndarray, actions: np.ndarray, tie_tol: float = DEFAULT_TIE_TOL) -> float:
    """0-1 policy loss: fraction of observations whose demonstrated action is not greedy."""
    m = policy_matches(q, actions, tie_tol)
    return float(1.0 - m.mean()) if m.size else 0.0


def policy_mismatches(q: np.ndarray, actions: np.ndarray, tie_tol: float = DEFAULT_TIE_TOL) -> int:
    """0-1 policy loss as the paper counts it: observations whose demonstrated action is not greedy."""
    return int(np.count_nonzero(~policy_matches(q, actions, tie_tol)))
