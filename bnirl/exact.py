"""Exact BNIRL posterior by enumeration, for tiny problems (the sampler's oracle).

Enumerates every set partition of the N observations (restricted-growth
strings, Bell(N) of them) and every assignment of candidate subgoals to its
partitions (G^K), and normalises the joint of :func:`bnirl.sampler.log_joint`.
Feasible for N <= 7 and G <= 4 or so.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
from scipy.special import logsumexp

from bnirl.sampler import log_joint


def set_partitions(n: int) -> Iterator[tuple[int, ...]]:
    """All partitions of ``range(n)`` as restricted-growth label tuples."""
    if n == 0:
        yield ()
        return

    def extend(prefix: list[int], k: int) -> Iterator[tuple[int, ...]]:
        if len(prefix) == n:
            yield tuple(prefix)
            return
        for label in range(k + 1):
            prefix.append(label)
            yield from extend(prefix, max(k, label + 1))
            prefix.pop()

    yield from extend([0], 1)


def exact_posterior(
    loglik: np.ndarray, eta: float, log_prior: np.ndarray | None = None
) -> dict[tuple[tuple[int, ...], tuple[int, ...]], float]:
    """Posterior probability of every (labels, subgoals) state.

    Keys are ``(labels, subgoals)`` with labels in first-appearance order, the
    same canonical form :class:`bnirl.sampler.Posterior` uses.
    """
    loglik = np.asarray(loglik, dtype=np.float64)
    n, g = loglik.shape
    keys: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
    values: list[float] = []
    for labels in set_partitions(n):
        k = max(labels) + 1
        lab = np.array(labels)
        for goals in itertools.product(range(g), repeat=k):
            keys.append((labels, goals))
            values.append(log_joint(lab, np.array(goals), loglik, eta, log_prior))
    lv = np.array(values)
    probs = np.exp(lv - logsumexp(lv))
    return dict(zip(keys, probs.tolist(), strict=True))


def marginal_subgoal_of_observation(
    posterior: dict[tuple[tuple[int, ...], tuple[int, ...]], float], n: int, g: int
) -> np.ndarray:
    """(N, G) posterior probability that observation i's partition has subgoal g."""
    out = np.zeros((n, g))
    for (labels, goals), p in posterior.items():
        for i, lab in enumerate(labels):
            out[i, goals[lab]] += p
    return out
