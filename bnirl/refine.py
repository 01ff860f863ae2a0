"""Greedy refinement of a BNIRL posterior mode: merge partitions while the joint posterior improves.

Single-site Gibbs moves (:mod:`bnirl.sampler`) reassign one observation at a time. Two partitions that a single
subgoal would explain almost as well (the same subgoal reached on two passes of a repeated route, say) stay
apart, because moving any one observation between them gains nothing. :func:`merge_partitions` takes the mode and
repeatedly merges the pair of partitions whose union, with its best subgoal, raises the joint

    log P(z) + sum_j log P(g_j) + sum_i loglik[i, g_{z_i}]

the most (the CRP term favours the merge by ``lgamma(n_a + n_b) - lgamma(n_a) - lgamma(n_b) - log eta``), until
no merge raises it. It also moves every partition's subgoal to the maximum of its posterior. Each step raises the
joint, so the result is a mode at least as probable as the one given.
"""

from __future__ import annotations

import math

import numpy as np

from bnirl.sampler import _canonical, _log_prior_or_uniform


def partition_sums(labels: np.ndarray, loglik: np.ndarray) -> np.ndarray:
    """``S[k, g] = sum_{i: z_i = k} loglik[i, g]`` for labels ``0..K-1``."""
    k = int(labels.max()) + 1
    onehot = np.zeros((k, labels.shape[0]))
    onehot[labels, np.arange(labels.shape[0])] = 1.0
    return onehot @ loglik


def merge_partitions(
    labels: np.ndarray, loglik: np.ndarray, eta: float, log_prior: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Merge partitions greedily while the joint posterior rises; ``(labels, subgoals, gain of the merges)``.

    ``labels`` (N,) are 0..K-1; the returned labels are renumbered by first appearance and ``subgoals[k]`` is
    the candidate maximising partition ``k``'s posterior.
    """
    loglik = np.asarray(loglik, dtype=np.float64)
    lp = _log_prior_or_uniform(log_prior, loglik.shape[1])
    labels = np.asarray(labels, dtype=np.int64)
    sums = partition_sums(labels, loglik) + lp[None, :]  # (K, G) partition log posterior per subgoal
    counts = np.bincount(labels)
    # log_gamma[n] = lgamma(n) = log((n - 1)!) up to twice N (the diagonal); scipy.special takes 0.3 s to import
    log_gamma = np.concatenate([[np.inf], np.cumsum(np.log(np.maximum(np.arange(2 * labels.size + 1), 1)))[:-1]])
    best = sums.max(axis=1)
    alive = np.ones(sums.shape[0], dtype=bool)
    parent = np.arange(sums.shape[0])
    gain_total = 0.0
    while alive.sum() > 1:
        idx = np.flatnonzero(alive)
        merged = (sums[idx, None, :] + sums[None, idx, :] - lp[None, None, :]).max(axis=2)
        crp = (
            log_gamma[counts[idx, None] + counts[None, idx]]
            - log_gamma[counts[idx, None]]
            - log_gamma[counts[None, idx]]
            - math.log(eta)
        )
        gain = merged - best[idx, None] - best[None, idx] + crp
        np.fill_diagonal(gain, -np.inf)
        a, b = np.unravel_index(np.argmax(gain), gain.shape)
        if not gain[a, b] > 0:
            break
        ka, kb = int(idx[a]), int(idx[b])
        gain_total += float(gain[a, b])
        sums[ka] += sums[kb] - lp
        counts[ka] += counts[kb]
        best[ka] = sums[ka].max()
        alive[kb] = False
        parent[kb] = ka
    while not np.array_equal(parent, parent[parent]):
        parent = parent[parent]
    slot = parent[labels]
    goal = np.argmax(sums, axis=1)[slot]
    new_labels, subgoals = _canonical(slot, goal)
    return new_labels, subgoals, gain_total
