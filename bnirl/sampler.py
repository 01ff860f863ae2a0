"""Sampler for the BNIRL posterior (Michini & How 2012, Algorithm 1), with optional split-merge moves.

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
singleton special case is needed. With ``split_merge=M``, M merge-split
proposals follow (:mod:`bnirl.split_merge`): they merge two partitions that
hold the same subgoal, which single-site moves almost never do. Then every
partition's subgoal is resampled from ``P(g) * prod_{i in j} P(O_i | g)`` (a
product of likelihoods, i.e. a sum of log-likelihoods). Per-partition sums of
log-likelihood rows are kept up to date incrementally, so a Gibbs sweep costs
``O(N K + K G + moves * G)``. The compiled kernels are in
:mod:`bnirl.gibbs_kernels`, :mod:`bnirl.split_merge` and :mod:`bnirl.sweeps`,
imported on the first call (numba's import is the slow part of a cold start).

Randomness comes only from the ``numpy.random.Generator`` passed in: uniforms
are drawn from it in blocks and handed to the compiled kernel (and, with
split-merge moves, a seed for numba's generator per block), so a fixed seed
gives identical results. Without split-merge moves the random stream is the
one of earlier versions, so their results are reproduced bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

_CHUNK_SWEEPS = 10
DEFAULT_NEIGHBOUR_NATS = 4.0
"""Targeted split-merge pairs: ``j``'s best candidate explains ``i`` within this many nats of ``i``'s best."""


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
    split_merge_stats: tuple[int, int, int] = (0, 0, 0)
    """Split-merge proposals made, splits accepted, merges accepted (all zero without split-merge)."""
    sampled_partitions: int = -1
    """Partitions of the best sample before ``polish`` (equal to :attr:`n_partitions` without it)."""
    chain_log_posteriors: tuple[float, ...] = ()
    """Log posterior of each chain's mode (:func:`sample_chains`), the first chain first."""

    @property
    def n_partitions(self) -> int:
        """Number of partitions in the mode."""
        return int(self.subgoals.shape[0])


def log_crp(labels: np.ndarray, eta: float) -> float:
    """Log probability of a partition under the Chinese restaurant process (eq. 7)."""
    _, counts = np.unique(labels, return_counts=True)
    n = labels.shape[0]
    return float(
        counts.shape[0] * math.log(eta)
        + math.lgamma(eta)
        - math.lgamma(eta + n)
        + sum(math.lgamma(c) for c in counts.tolist())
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
    return float(log_crp(labels, eta) + np.sum(lp[subgoals]) + np.sum(loglik[np.arange(n), per_obs_goal]))


def _log_prior_or_uniform(log_prior: np.ndarray | None, g: int) -> np.ndarray:
    if log_prior is None:
        return np.full(g, -math.log(g))
    lp = np.asarray(log_prior, dtype=np.float64)
    if lp.shape != (g,):
        raise ValueError(f"log_prior must have shape ({g},), got {lp.shape}")
    return lp


@dataclass(frozen=True)
class SamplerSettings:
    """How the chain runs (everything but the data and the seed)."""

    eta: float = 1.0
    """Concentration of the Chinese restaurant process prior (eq. 7)."""
    sweeps: int = 100
    """Gibbs sweeps over all observations."""
    split_merge: int = 0
    """Merge-split proposals per sweep on pairs of observations (:mod:`bnirl.split_merge`); 0: plain Gibbs."""
    partition_moves: int = 0
    """Merge-split proposals per sweep on pairs of partitions whose keys are ``near`` (see :func:`gibbs_sample`)."""
    neighbour_nats: float = DEFAULT_NEIGHBOUR_NATS
    """Targeted observation pairs: ``j``'s best candidate explains ``i`` within this many nats of ``i``'s best."""
    polish: int = 0
    """At most this many sweeps of iterated conditional modes from the best sample to the mode (0: none)."""
    chains: int = 1
    """Independent chains :func:`sample_chains` runs (seeds ``seed``, then ``[seed, k]``); the best mode is kept."""
    record_states: bool = False
    """Keep every sweep's partition of the observations (for tests against the exact posterior)."""

    def __post_init__(self) -> None:
        if not (self.eta > 0 and math.isfinite(self.eta)):
            raise ValueError(f"eta must be positive, got {self.eta}")
        if self.sweeps < 1:
            raise ValueError(f"sweeps must be at least 1, got {self.sweeps}")
        if self.chains < 1:
            raise ValueError(f"chains must be at least 1, got {self.chains}")
        if min(self.split_merge, self.partition_moves, self.polish) < 0:
            raise ValueError("split_merge, partition_moves and polish must be non-negative")


def gibbs_sample(
    loglik: np.ndarray,
    settings: SamplerSettings = SamplerSettings(),
    *,
    rng: np.random.Generator,
    log_prior: np.ndarray | None = None,
    init: str | np.ndarray = "sequential",
    near: np.ndarray | None = None,
    progress: Callable[[int, int, float], None] | None = None,
) -> Posterior:
    """Run one chain of the BNIRL posterior and return its mode (highest joint among samples); ``settings.chains``
    is :func:`sample_chains`' business.

    ``init`` chooses where the chain starts: ``"sequential"`` (default) starts
    empty and the first sweep seats observations one after another (a
    sequential CRP pass); ``"single"`` starts with every observation in one
    partition; an ``(N,)`` integer array gives the starting partition. Started
    from a partition, each partition's subgoal starts at the maximum of its
    posterior. ``settings.split_merge`` is the number of merge-split proposals per sweep
    (0: plain Gibbs, as in earlier versions); without them single-site moves
    merge large partitions slowly, so chains from different starts can find
    different modes (:func:`best_of` keeps the better). ``settings.neighbour_nats`` sets
    the targeted pairs of the split-merge moves (:mod:`bnirl.split_merge`).
    ``settings.partition_moves`` more proposals per sweep pick two partitions whose
    keys (most probable subgoals) are ``near`` (a symmetric (G, G) boolean
    matrix, true on the diagonal; None: the keys must coincide) and merge
    them, or split one (:func:`bnirl.split_merge.partition_move`): they find
    a duplicate however small its share of the data.
    ``settings.polish`` sweeps of iterated conditional modes then climb from the best
    sample to the nearest local maximum of the joint, which is the mode
    returned if it is higher (0: the best sample itself, as in earlier
    versions): a sample almost always holds a few observations the sweep has
    just seated alone, which the mode would not. ``progress(sweep, partitions,
    log_posterior)`` is called after every block of sweeps, for progress display.
    """
    st = settings
    L = _checked(loglik)
    n, g = L.shape
    lp = _log_prior_or_uniform(log_prior, g)
    data = _chain_data(L, lp, st.eta)
    state = _initial_state(L, lp, init)
    trace = _empty_trace(st.sweeps, n, st.record_states)
    sm = _split_merge_settings(
        L, data[4], st.split_merge, st.neighbour_nats, st.partition_moves, _checked_near(near, g)
    )
    stats = np.zeros(3, dtype=np.int64)
    _run_sweeps(data, state, trace, sm, stats, rng, st.sweeps, progress)
    trace_lp, trace_k, best, best_z, best_sg_of_obs, _, rec_z, rec_g = trace
    labels, subgoals = _canonical(best_z, best_sg_of_obs)
    sampled_partitions = int(subgoals.shape[0])
    if st.polish:
        labels, subgoals = _polished(data, L, lp, labels, subgoals, float(best[0]), st.polish)
    log_posterior = log_joint(labels, subgoals, L, st.eta, lp)
    return Posterior(
        labels=labels,
        subgoals=subgoals,
        log_posterior=log_posterior,
        mode_sweep=int(best[1]),
        trace_log_posterior=trace_lp,
        trace_partitions=trace_k,
        state_labels=rec_z if st.record_states else None,
        state_subgoals=rec_g if st.record_states else None,
        split_merge_stats=(int(stats[0]), int(stats[1]), int(stats[2])),
        sampled_partitions=sampled_partitions,
        chain_log_posteriors=(log_posterior,),
    )


def chain_seed(seed: int, k: int) -> int | list[int]:
    """Seed of chain ``k``: ``seed`` for the first, ``[seed, k]`` for the others (independent streams)."""
    return seed if k == 0 else [seed, k]


def sample_chains(
    loglik: np.ndarray,
    settings: SamplerSettings = SamplerSettings(),
    *,
    seed: int = 0,
    log_prior: np.ndarray | None = None,
    near: np.ndarray | None = None,
    progress: Callable[[int, int, float], None] | None = None,
    chains: Sequence[int] | None = None,
) -> Posterior:
    """``settings.chains`` independent chains (:func:`chain_seed`), run in threads (the compiled sweeps release
    the GIL, and numba's generator is per thread: the same results as in turn); the most probable mode, with
    every chain's mode log posterior in ``chain_log_posteriors``. ``chains`` runs only those chain numbers (for
    comparisons); ``progress`` follows the first chain."""
    numbers = list(range(settings.chains)) if chains is None else list(chains)

    def run(k: int) -> Posterior:
        rng = np.random.default_rng(chain_seed(seed, k))
        return gibbs_sample(
            loglik, settings, rng=rng, log_prior=log_prior, near=near, progress=progress if k == numbers[0] else None
        )

    if len(numbers) == 1:
        return run(numbers[0])
    with ThreadPoolExecutor(min(len(numbers), os.cpu_count() or 1)) as pool:
        posteriors = list(pool.map(run, numbers))
    best = best_of(posteriors)
    return dataclasses.replace(best, chain_log_posteriors=tuple(p.log_posterior for p in posteriors))


def _checked(loglik: np.ndarray) -> np.ndarray:
    """The log-likelihood matrix as a C-contiguous float64 array, checked non-empty and finite."""
    L = np.ascontiguousarray(loglik, dtype=np.float64)
    if L.ndim != 2 or L.shape[0] < 1 or L.shape[1] < 1:
        raise ValueError(f"loglik must be a non-empty (N, G) matrix, got shape {L.shape}")
    if not np.all(np.isfinite(L)):
        raise ValueError("loglik must be finite")
    return L


def _chain_data(L: np.ndarray, lp: np.ndarray, eta: float) -> tuple:
    """(L, E, lp, new-partition weights, row maxima, log eta, CRP constant) for the kernels.

    ``E`` holds the likelihoods relative to each row's maximum, so the reassignment needs no exp or log:
    the weight of partition j is ``n_{-i,j} E[i, g_j]``, of a new one ``eta sum_g P(g) E[i, g]``.
    """
    n = L.shape[0]
    rowmax = L.max(axis=1)
    E = np.subtract(L, rowmax[:, None])
    np.exp(E, out=E)
    marg_new = eta * (E @ np.exp(lp))
    return L, E, lp, marg_new, rowmax, math.log(eta), math.lgamma(eta) - math.lgamma(eta + n)


def _empty_trace(sweeps: int, n: int, record_states: bool) -> tuple:
    """(log posterior and partitions per sweep, best [log posterior, sweep], best state, record flag, records)."""
    rows = sweeps if record_states else 0
    return (
        np.empty(sweeps),
        np.empty(sweeps, dtype=np.int64),
        np.array([-np.inf, -1.0]),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        record_states,
        np.zeros((rows, n), dtype=np.int64),
        np.zeros((rows, n), dtype=np.int64),
    )


def _run_sweeps(data, state, trace, sm, stats, rng: np.random.Generator, sweeps: int, progress) -> None:
    """All sweeps, in blocks of uniforms drawn from ``rng`` (and a seed for the split-merge moves)."""
    from bnirl.sweeps import run_block  # numba: imported where it is used

    n = data[0].shape[0]
    done = 0
    while done < sweeps:
        block = min(_CHUNK_SWEEPS, sweeps - done)
        u = rng.random((block, 3, n))
        if sm[0] or sm[5]:
            from bnirl.split_merge import seed

            seed(int(rng.integers(2**31)))
        state = run_block(data, state, u, done, trace, sm, stats)
        done += block
        if progress is not None:
            progress(done, int(trace[1][done - 1]), float(trace[0][done - 1]))


def _polished(data, L, lp, labels, subgoals, best_log_posterior: float, max_sweeps: int):
    """Labels and subgoals after climbing from the best sample (kept if the climb is higher)."""
    from bnirl.sweeps import polish as climb

    state, total, _ = climb(data, _initial_state(L, lp, labels), max_sweeps)
    if total > best_log_posterior:
        z = state[0]
        return _canonical(z, state[2][z])
    return labels, subgoals


def _checked_near(near: np.ndarray | None, g: int) -> np.ndarray:
    """The near-keys matrix of the partition-targeted moves: the identity by default; checked symmetric."""
    if near is None:
        return np.eye(g, dtype=np.bool_)
    near = np.ascontiguousarray(near, dtype=np.bool_)
    if near.shape != (g, g) or not np.array_equal(near, near.T) or not near.diagonal().all():
        raise ValueError(f"near must be a symmetric ({g}, {g}) boolean matrix, true on its diagonal")
    return near


def _split_merge_settings(
    L: np.ndarray,
    rowmax: np.ndarray,
    moves: int,
    neighbour_nats: float,
    partition_moves: int = 0,
    near: np.ndarray | None = None,
) -> tuple:
    """(moves, best_start, best_obs, neighbour_nats, work arrays, partition_moves, near) for
    :func:`bnirl.sweeps.run_block`.

    ``best_obs[best_start[g]:best_start[g + 1]]`` are the observations whose best candidate is ``g``.
    """
    n, g = L.shape
    near = np.eye(g, dtype=np.bool_) if near is None else near
    if moves or partition_moves:
        best = np.argmax(L, axis=1)
        best_obs = np.argsort(best, kind="stable").astype(np.int64)
        best_start = np.concatenate([[0], np.cumsum(np.bincount(best, minlength=g))]).astype(np.int64)
        m, sides = n, g
    else:
        best_obs = np.zeros(0, dtype=np.int64)
        best_start = np.zeros(g + 1, dtype=np.int64)
        m, sides = 0, 0
    work = (
        np.zeros(m, dtype=np.int64),  # members of the two partitions
        np.zeros(m, dtype=np.int64),  # side of each member
        np.zeros((2, sides)),  # each side's sum of log-likelihood rows
        np.zeros(2),  # each side's best log weight
        np.zeros((2, sides), dtype=np.int64),  # each side's supported candidates
        np.zeros(2, dtype=np.int64),  # how many
        np.zeros((2, sides)),  # their weights
        np.zeros(2),  # log of each side's total weight
        np.zeros(2, dtype=np.int64),  # each side's size
    )
    return moves, best_start, best_obs, float(neighbour_nats), work, int(partition_moves), near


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
        from bnirl.gibbs_kernels import add_rows  # numba: imported where it is used

        add_rows(sums, labels, L)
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
