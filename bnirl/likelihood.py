"""Observation likelihoods as a matrix ``loglik[N, G]`` over candidate subgoals.

Two forms from the papers, both computed once, up front, before sampling:

* Q-value likelihood (ECML 2012 eq. 8), exponential rationality over actions::

      P(a_i | s_i, g) = exp(alpha Q*(s_i, a_i; g)) / sum_a exp(alpha Q*(s_i, a; g))

* Action comparison (ICRA 2013 eq. 9), for continuous demonstrations::

      P(a_i | s_i, g) proportional to exp(-alpha ||a_i - a_CL(s_i, g)||^2)

  The proportionality constant of this Gaussian in ``a_i`` does not depend on
  ``g``, so dropping it leaves the posterior over partitions and subgoals
  unchanged; the matrix returned is the unnormalised log density.

* With an outlier floor (:func:`with_outliers`), a demonstrator who is rational
  only most of the time: with a small probability an action is unrelated to
  any subgoal (a gust, a stumble, the autopilot's own transient), so
  ``P(a_i | s_i, g) = exp(loglik[i, g]) + exp(-floor)``. An action no subgoal
  explains then costs the same under every subgoal, and a few of them gain
  nothing from a partition of their own.
"""

from __future__ import annotations

import numpy as np


def q_value_loglik(q_obs: np.ndarray, actions: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. 8 log-likelihood from Q-values at the observed states.

    ``q_obs[g, i, a]`` is ``Q*(s_i, a)`` under the reward of candidate subgoal
    ``g``; ``actions[i]`` is the demonstrated action index. Returns ``(N, G)``.
    """
    q_obs = np.asarray(q_obs, dtype=np.float64)
    actions = np.asarray(actions, dtype=np.int64)
    if q_obs.ndim != 3:
        raise ValueError(f"q_obs must be (G, N, A), got shape {q_obs.shape}")
    g, n, a = q_obs.shape
    if actions.shape != (n,):
        raise ValueError(f"actions must have shape ({n},), got {actions.shape}")
    if np.any((actions < 0) | (actions >= a)):
        raise ValueError(f"actions must be in [0, {a})")
    scaled = alpha * q_obs  # the one (G, N, A) temporary; everything below works in place
    chosen = scaled[:, np.arange(n), actions]  # (G, N)
    top = scaled.max(axis=2)
    np.subtract(scaled, top[:, :, None], out=scaled)
    np.exp(scaled, out=scaled)
    log_norm = np.log(scaled.sum(axis=2)) + top
    return np.ascontiguousarray((chosen - log_norm).T)


def action_comparison_loglik(sq_dist: np.ndarray, alpha: float, out: np.ndarray | None = None) -> np.ndarray:
    """Eq. 9 log-likelihood ``-alpha * ||a_i - a_CL(s_i, g)||^2`` from squared distances ``(N, G)``.

    ``out`` (may be ``sq_dist`` itself) receives the result, so long demonstrations need one N x G array.
    """
    sq_dist = np.asarray(sq_dist, dtype=np.float64)
    if sq_dist.ndim != 2:
        raise ValueError(f"sq_dist must be (N, G), got shape {sq_dist.shape}")
    if alpha <= 0:
        raise ValueError(f"alpha must be positive, got {alpha}")
    return np.multiply(sq_dist, -alpha, out=out)


def with_outliers(loglik: np.ndarray, floor_nats: float, out: np.ndarray | None = None) -> np.ndarray:
    """``log(exp(loglik) + exp(-floor_nats))`` elementwise: the likelihood of a demonstrator whose actions are,
    with probability ``exp(-floor_nats)`` relative to a perfect one, unrelated to the subgoal (module docstring).
    ``out`` (may be ``loglik`` itself) receives the result."""
    loglik = np.asarray(loglik, dtype=np.float64)
    if not floor_nats > 0:
        raise ValueError(f"the outlier floor must be positive, got {floor_nats}")
    return np.logaddexp(loglik, -floor_nats, out=out)
