"""Gibbs sampler for the BNIRL posterior (Michini & How 2012, Algorithm 1).

Model. Observations ``i = 0..N-1`` carry a partition label ``z_i``; partition
``j`` has a subgoal ``g_j`` drawn from a finite candidate set ``0..G-1`` with
prior ``P(g)``. The labels follow a Chinese restaurant process with
concentration ``eta`` (eq. 7) and each observation's likelihood given its
partition's subgoal is ``exp(loglik[i, g_j])`` (eqs. 6, 8, 9).

Sweep. For every observation, ``z_i`` is resampled over the existing
partitions (weight ``n_{-i,j} * P(O_i | g_j)``, counts excluding ``i``) and one
new partition. Because ``G`` is finite, the new partition's weight is the exact
marginal ``eta * sum_g P(g) P(O_i | g)`` and, when chosen, its subgoal is drawn
from ``P(g) P(O_i | g)`` normalised: this is Neal's (2000) Algorithm 2 with the
new table's parameter integrated out exactly, so no auxiliary draw and no
singleton special case is needed. Then every partition's subgoal is resampled
from ``P(g) * prod_{i in j} P(O_i | g)`` (a product of likelihoods, i.e. a sum
of log-likelihoods). Per-partition sums of log-likelihood rows are kept up to
date incrementally, so a sweep costs ``O(N K + K G + moves * G)``.

Randomness comes only from the ``numpy.random.Generator`` passed in: uniforms
are drawn from it in blocks and handed to the compiled kernel, so a fixed seed
gives identical results.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np
from scipy.special import gammaln

_CHUNK_SWEEPS = 10


@dataclass(frozen=True)
class Posterior:
    """The posterior mode found by :func:`gibbs_sample`, with its trace."""

    labels: np.ndarray
    """(N,) partition of each observation in the mode, numbered 0..K-1 by first appearance."""
    subgoals: np.ndarray
    """(K,) candidate index of each partition's subgoal in the mode."""
    log_posterior: float
    """Unnormalised log joint posterior ``log P(z, g, O)`` of the mode."""
    mode_sweep: int
    """Sweep (0-based) at which the mode was sampled."""
    trace_log_posterior: np.ndarray
    """(sweeps,) log joint posterior after each sweep."""
    trace_partitions: np.ndarray
    """(sweeps,) number of partitions after each sweep."""
    state_labels: np.ndarray | None = None
    """(sweeps, N) raw partition slot of each observation per sweep, if recorded."""
    state_subgoals: np.ndarray | None = None
    """(sweeps, N) subgoal of each observation's partition per sweep, if recorded."""

    @property
    def n_partitions(self) -> int:
        """Number of partitions in the mode."""
        return int(self.subgoals.shape[0])


def log_crp(labels: np.ndarray, eta: float) -> float:
    """Log probability of a partition under the Chinese restaurant process (eq. 7)."""
    _, counts = np.unique(labels, return_counts=True)
    n = labels.shape[0]
    return float(
        counts.shape[0] * math.log(eta) + gammaln(eta) - gammaln(eta + n) + np.sum(gammaln(counts))
    )


def log_joint(
    labels: np.ndarray,
    subgoals: np.ndarray,
    loglik: np.ndarray,
    eta: float,
    log_prior: np.ndarray | None = None,
) -> float:
    """Unnormalised log posterior ``log P(z) + sum_j log P(g_j) + sum_i loglik[i, g_{z_i}]``.

    ``labels`` must be 0..K-1 and ``subgoals[k]`` the candidate of partition ``k``.
    """
    loglik = np.asarray(loglik, dtype=np.float64)
    n, g = loglik.shape
    lp = _log_prior_or_uniform(log_prior, g)
    labels = np.asarray(labels)
    subgoals = np.asarray(subgoals)
    if labels.shape != (n,):
        raise ValueError(f"labels must have shape ({n},), got {labels.shape}")
    per_obs_goal = subgoals[labels]
    return float(
        log_crp(labels, eta) + np.sum(lp[subgoals]) + np.sum(loglik[np.arange(n), per_obs_goal])
    )


def _log_prior_or_uniform(log_prior: np.ndarray | None, g: int) -> np.ndarray:
    if log_prior is None:
        return np.full(g, -math.log(g))
    lp = np.asarray(log_prior, dtype=np.float64)
    if lp.shape != (g,):
        raise ValueError(f"log_prior must have shape ({g},), got {lp.shape}")
    return lp


def gibbs_sample(
    loglik: np.ndarray,
    *,
    rng: np.random.Generator,
    eta: float = 1.0,
    sweeps: int = 100,
    log_prior: np.ndarray | None = None,
    record_states: bool = False,
    progress: Callable[[int, int, float], None] | None = None,
    init: str | np.ndarray = "sequential",
) -> Posterior:
    """Sample the BNIRL posterior and return its mode (highest joint among samples).

    ``init`` chooses where the chain starts: ``"sequential"`` (default) starts
    empty and the first sweep seats observations one after another (a
    sequential CRP pass); ``"single"`` starts with every observation in one
    partition; an ``(N,)`` integer array gives the starting partition. Started
    from a partition, each partition's subgoal starts at the maximum of its
    posterior. Single-site Gibbs moves merge large partitions slowly, so on long
    demonstrations chains started from ``"single"`` and ``"sequential"`` can
    find different modes: run both and keep the better (:func:`best_of`).
    ``progress(sweep, partitions, log_posterior)`` is called after every block
    of sweeps, for progress display.
    """
    if eta <= 0:
        raise ValueError(f"eta must be positive, got {eta}")
    if sweeps < 1:
        raise ValueError(f"sweeps must be at least 1, got {sweeps}")
    L = np.ascontiguousarray(loglik, dtype=np.float64)
    if L.ndim != 2 or L.shape[0] < 1 or L.shape[1] < 1:
        raise ValueError(f"loglik must be a non-empty (N, G) matrix, got shape {L.shape}")
    if not np.all(np.isfinite(L)):
        raise ValueError("loglik must be finite")
    n, g = L.shape
    lp = _log_prior_or_uniform(log_prior, g)
    # Per-row likelihoods relative to the row maximum, so the reassignment step needs no exp/log:
    # weight of partition j = n_{-i,j} * E[i, g_j]; of a new one = eta * sum_g P(g) E[i, g].
    E = np.exp(L - L.max(axis=1, keepdims=True))
    marg_new = eta * (E @ np.exp(lp))

    z, counts, sg, sums, act, free, meta = _initial_state(L, lp, init)

    trace_lp = np.empty(sweeps)
    trace_k = np.empty(sweeps, dtype=np.int64)
    best_z = np.zeros(n, dtype=np.int64)
    best_sg_of_obs = np.zeros(n, dtype=np.int64)
    best = np.array([-np.inf, -1.0])  # log posterior, sweep
    rec_z = np.zeros((sweeps if record_states else 0, n), dtype=np.int64)
    rec_g = np.zeros((sweeps if record_states else 0, n), dtype=np.int64)
    const = math.lgamma(eta) - math.lgamma(eta + n)

    done = 0
    while done < sweeps:
        block = min(_CHUNK_SWEEPS, sweeps - done)
        u = rng.random((block, 3, n))
        counts, sg, sums, act, free = _gibbs_block(
            L, E, lp, marg_new, math.log(eta), const, z, counts, sg, sums, act, free, meta, u,
            done, trace_lp, trace_k, best, best_z, best_sg_of_obs, record_states, rec_z, rec_g,
        )
        done += block
        if progress is not None:
            progress(done, int(trace_k[done - 1]), float(trace_lp[done - 1]))

    labels, subgoals = _canonical(best_z, best_sg_of_obs)
    return Posterior(
        labels=labels,
        subgoals=subgoals,
        log_posterior=log_joint(labels, subgoals, L, eta, lp),
        mode_sweep=int(best[1]),
        trace_log_posterior=trace_lp,
        trace_partitions=trace_k,
        state_labels=rec_z if record_states else None,
        state_subgoals=rec_g if record_states else None,
    )


def _initial_state(L: np.ndarray, lp: np.ndarray, init: str | np.ndarray):
    """Sampler state arrays (z, counts, subgoal, sums, active, free, meta) for an initialisation."""
    n, g = L.shape
    if isinstance(init, str):
        if init == "sequential":
            labels = None
        elif init == "single":
            labels = np.zeros(n, dtype=np.int64)
        else:
            raise ValueError(f"init must be 'sequential', 'single' or an array of labels, got {init!r}")
    else:
        labels = np.asarray(init)
        if labels.shape != (n,) or not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0:
            raise ValueError(f"init labels must be {n} non-negative integers")
        labels = np.unique(labels, return_inverse=True)[1].ravel().astype(np.int64)
    k = 0 if labels is None else int(labels.max()) + 1
    cap = max(min(n, 64), k)
    z = np.full(n, -1, dtype=np.int64)
    counts = np.zeros(cap, dtype=np.int64)
    sg = np.zeros(cap, dtype=np.int64)
    sums = np.zeros((cap, g), dtype=np.float64)
    act = np.zeros(cap, dtype=np.int64)
    if labels is not None:
        z[:] = labels
        counts[:k] = np.bincount(labels, minlength=k)
        np.add.at(sums, labels, L)
        sg[:k] = np.argmax(sums[:k] + lp[None, :], axis=1)
        act[:k] = np.arange(k)
    free = np.arange(cap - 1, k - 1, -1, dtype=np.int64)
    free = np.concatenate([free, np.zeros(k, dtype=np.int64)])
    meta = np.array([k, cap - k], dtype=np.int64)  # n_active, n_free
    return z, counts, sg, sums, act, free, meta


def best_of(posteriors: Sequence[Posterior]) -> Posterior:
    """The posterior with the highest mode among several chains."""
    return max(posteriors, key=lambda p: p.log_posterior)


def _canonical(slot_of_obs: np.ndarray, goal_of_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relabel partition slots 0..K-1 in order of first appearance."""
    _, first, inverse = np.unique(slot_of_obs, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.shape[0])
    labels = rank[inverse.ravel()]
    subgoals = goal_of_obs[first[order]]
    return labels.astype(np.int64), subgoals.astype(np.int64)


@numba.njit(cache=True)
def _categorical_row(row: np.ndarray, lp: np.ndarray, u: float, scratch: np.ndarray) -> int:
    """Index drawn from ``row + lp`` (unnormalised log weights) using uniform ``u``."""
    g = row.shape[0]
    m = -np.inf
    for k in range(g):
        v = row[k] + lp[k]
        scratch[k] = v
        if v > m:
            m = v
    total = 0.0
    for k in range(g):
        w = math.exp(scratch[k] - m)
        scratch[k] = w
        total += w
    target = u * total
    acc = 0.0
    for k in range(g):
        acc += scratch[k]
        if acc >= target:
            return k
    return g - 1


@numba.njit(cache=True)
def _grow(counts, sg, sums, act, free, meta):
    """Double the partition capacity; new slots go on the free stack."""
    cap = counts.shape[0]
    new_cap = 2 * cap
    counts2 = np.zeros(new_cap, dtype=np.int64)
    sg2 = np.zeros(new_cap, dtype=np.int64)
    sums2 = np.zeros((new_cap, sums.shape[1]), dtype=np.float64)
    act2 = np.zeros(new_cap, dtype=np.int64)
    free2 = np.zeros(new_cap, dtype=np.int64)
    counts2[:cap] = counts
    sg2[:cap] = sg
    sums2[:cap] = sums
    act2[:cap] = act
    n_free = meta[1]
    free2[:n_free] = free[:n_free]
    for s in range(new_cap - 1, cap - 1, -1):
        free2[n_free] = s
        n_free += 1
    meta[1] = n_free
    return counts2, sg2, sums2, act2, free2


@numba.njit(cache=True)
def _gibbs_block(
    L, E, lp, marg_new, log_eta, const, z, counts, sg, sums, act, free, meta, u,
    sweep0, trace_lp, trace_k, best, best_z, best_sg_of_obs, record, rec_z, rec_g,
):
    n, g = L.shape
    cum = np.empty(counts.shape[0] + 1)
    scratch = np.empty(g)
    for b in range(u.shape[0]):
        # --- reassign every z_i over existing partitions + one new partition ---
        for i in range(n):
            k = z[i]
            if k >= 0:
                counts[k] -= 1
                if counts[k] == 0:
                    # partition k vanishes: swap-remove from the active list
                    n_act = meta[0]
                    for r in range(n_act):
                        if act[r] == k:
                            act[r] = act[n_act - 1]
                            break
                    meta[0] = n_act - 1
                    free[meta[1]] = k
                    meta[1] += 1
            n_act = meta[0]
            total = 0.0
            for r in range(n_act):
                j = act[r]
                w = counts[j] * E[i, sg[j]]
                total += w
                cum[r] = total
            total += marg_new[i]
            target = u[b, 0, i] * total
            r = 0
            while r < n_act and cum[r] < target:
                r += 1
            if r == n_act:
                if meta[1] == 0:
                    counts, sg, sums, act, free = _grow(counts, sg, sums, act, free, meta)
                    cum = np.empty(counts.shape[0] + 1)
                meta[1] -= 1
                slot = free[meta[1]]
                sg[slot] = _categorical_row(L[i], lp, u[b, 1, i], scratch)
                counts[slot] = 1
                for c in range(g):
                    sums[slot, c] = L[i, c]
                act[meta[0]] = slot
                meta[0] += 1
                if k >= 0 and k != slot and counts[k] > 0:
                    for c in range(g):
                        sums[k, c] -= L[i, c]
            else:
                slot = act[r]
                counts[slot] += 1
                if slot != k:
                    if k >= 0 and counts[k] > 0:
                        for c in range(g):
                            sums[slot, c] += L[i, c]
                            sums[k, c] -= L[i, c]
                    else:
                        for c in range(g):
                            sums[slot, c] += L[i, c]
            z[i] = slot
        # --- resample every partition's subgoal from prior x product of likelihoods ---
        n_act = meta[0]
        for r in range(n_act):
            j = act[r]
            sg[j] = _categorical_row(sums[j], lp, u[b, 2, r], scratch)
        # --- joint log posterior of the new state ---
        total = const + n_act * log_eta
        for r in range(n_act):
            j = act[r]
            total += math.lgamma(counts[j]) + lp[sg[j]] + sums[j, sg[j]]
        s = sweep0 + b
        trace_lp[s] = total
        trace_k[s] = n_act
        if total > best[0]:
            best[0] = total
            best[1] = s
            for i in range(n):
                best_z[i] = z[i]
                best_sg_of_obs[i] = sg[z[i]]
        if record:
            for i in range(n):
                rec_z[s, i] = z[i]
                rec_g[s, i] = sg[z[i]]
    return counts, sg, sums, act, free
