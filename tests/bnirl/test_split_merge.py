"""Split-merge moves: exact against enumeration (alone and with Gibbs), and they merge what Gibbs cannot."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from bnirl import gibbs_kernels, split_merge, sweeps
from bnirl.exact import exact_posterior
from bnirl.sampler import _canonical, _initial_state, _split_merge_settings, log_joint
from tests.bnirl.test_sampler import SWEEPS, chi_square_p, empirical_states, run_chain

CASES = [
    (5, 3, 0.8, 1.5, 1, None),
    (4, 3, 2.0, 3.0, 2, None),
    (6, 2, 0.5, 1.0, 3, None),
    (4, 3, 1.0, 2.0, 4, np.log([0.6, 0.3, 0.1])),
    (6, 3, 0.3, 4.0, 5, None),
]


@pytest.mark.parametrize(("n", "g", "eta", "scale", "seed", "prior"), CASES)
def test_gibbs_with_split_merge_matches_exact_posterior(n, g, eta, scale, seed, prior):
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(n, g)) * scale
    post = run_chain(
        L,
        rng=np.random.default_rng(100 + seed),
        eta=eta,
        sweeps=SWEEPS,
        log_prior=prior,
        record_states=True,
        split_merge=3,
    )
    assert post.split_merge_stats[1] > 1000 and post.split_merge_stats[2] > 1000  # the moves did happen
    assert chi_square_p(empirical_states(post), exact_posterior(L, eta, prior)) > 1e-3


@pytest.mark.parametrize(("n", "g", "eta", "scale", "seed", "prior"), CASES)
@pytest.mark.parametrize("near", ["identity", "all"])
def test_gibbs_with_partition_moves_matches_exact_posterior(n, g, eta, scale, seed, prior, near):
    """The partition-targeted moves (pairs chosen from the current partition, reverse probability in the
    ratio) with Gibbs: keys must coincide, or any two partitions are near."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(n, g)) * scale
    near_matrix = None if near == "identity" else np.ones((g, g), dtype=bool)
    post = run_chain(
        L,
        rng=np.random.default_rng(200 + seed),
        eta=eta,
        sweeps=SWEEPS,
        log_prior=prior,
        record_states=True,
        partition_moves=3,
        near=near_matrix,
    )
    assert post.split_merge_stats[1] > 1000 and post.split_merge_stats[2] > 1000
    assert chi_square_p(empirical_states(post), exact_posterior(L, eta, prior)) > 1e-3


def split_merge_only_chain(L, eta, n_steps, seed, prior=None, neighbour_nats=4.0, partition_moves=0):
    """A chain of split-merge moves and subgoal draws only (no single-site moves): its stationary
    distribution must still be the posterior, since every merge-split proposal is its own MH step.
    With ``partition_moves`` the chain makes only partition-targeted moves, every pair of partitions near
    (6 per recorded step: a chain of rejected moves is strongly autocorrelated, which the chi-square test
    does not allow for)."""
    n, g = L.shape
    lp = np.full(g, -np.log(g)) if prior is None else prior
    rowmax = L.max(axis=1)
    E = np.exp(L - rowmax[:, None])
    data = (L, E, lp, eta * (E @ np.exp(lp)), rowmax, float(np.log(eta)), 0.0)
    state = _initial_state(L, lp, "single")
    sm = _split_merge_settings(
        L, rowmax, 0 if partition_moves else 2, neighbour_nats, partition_moves, np.ones((g, g), dtype=bool)
    )
    stats = np.zeros(3, dtype=np.int64)
    scratch = np.empty(g)
    rng = np.random.default_rng(seed)
    split_merge.seed(seed)
    counts: collections.Counter = collections.Counter()
    for step in range(n_steps):
        state = sweeps._split_merge_moves(data, state, sm, stats, scratch)
        z, _, sg, _, act, _, meta = state
        gibbs_kernels.resample_subgoals(lp, sg, state[3], act, meta[0], rng.random(n), scratch)
        if step >= 200:
            labels, goals = _canonical(z, sg[z])
            counts[(tuple(labels.tolist()), tuple(goals.tolist()))] += 1
    return counts, stats


@pytest.mark.parametrize(("n", "g", "eta", "scale", "seed", "prior"), CASES[:4])
def test_split_merge_alone_leaves_the_posterior_invariant(n, g, eta, scale, seed, prior):
    L = np.random.default_rng(seed).normal(size=(n, g)) * scale
    counts, stats = split_merge_only_chain(L, eta, 40_000, seed, prior)
    assert stats[1] > 1000 and stats[2] > 1000
    assert chi_square_p(counts, exact_posterior(L, eta, prior)) > 1e-3


@pytest.mark.parametrize(("n", "g", "eta", "scale", "seed", "prior"), CASES[:4])
def test_partition_moves_alone_leave_the_posterior_invariant(n, g, eta, scale, seed, prior):
    L = np.random.default_rng(seed).normal(size=(n, g)) * scale
    counts, stats = split_merge_only_chain(L, eta, 40_000, seed, prior, partition_moves=6)
    assert stats[1] > 1000 and stats[2] > 1000
    assert chi_square_p(counts, exact_posterior(L, eta, prior)) > 1e-3


def test_partition_moves_alone_are_checked_with_power():
    """A wrong concentration is rejected: the test above can fail."""
    L = np.random.default_rng(1).normal(size=(5, 3)) * 1.5
    counts, _ = split_merge_only_chain(L, 0.8, 40_000, 1, partition_moves=6)
    assert chi_square_p(counts, exact_posterior(L, 0.8)) > 1e-3
    assert chi_square_p(counts, exact_posterior(L, 1.6)) < 1e-6


def test_partition_moves_merge_a_duplicate_the_data_pairs_rarely_propose():
    """Eight stations of 3,000 observations, station 0 held as two partitions of 1,500 with the same
    subgoal (plain Gibbs keeps them apart: their sizes drift neutrally), 24 near-duplicate candidates per
    station. A data pair lands in the two halves about 1 time in 16 (the targeted rule) or 60 (uniform),
    so two data-pair moves per sweep rarely merge them in 3 sweeps; two partition-targeted moves propose
    the merge half the time and do."""
    m, stations, per = 3000, 8, 24
    rng = np.random.default_rng(4)
    L = np.full((stations * m, stations * per), -80.0)
    for s in range(stations):
        L[s * m : (s + 1) * m, s * per : (s + 1) * per] = rng.normal(0.0, 0.05, (m, per)) - 0.1 * np.arange(per)
    init = np.repeat(np.arange(stations), m)
    init[: m // 2] = stations  # half of station 0: a duplicate partition
    near = np.kron(np.eye(stations), np.ones((per, per))).astype(bool)
    kwargs = dict(eta=0.1, sweeps=3, init=init, near=near)
    plain = run_chain(L, rng=np.random.default_rng(0), **kwargs)
    assert plain.trace_partitions.min() == stations + 1
    data_pairs = [run_chain(L, rng=np.random.default_rng(s), split_merge=2, **kwargs).n_partitions for s in range(10)]
    targeted = [run_chain(L, rng=np.random.default_rng(s), partition_moves=2, **kwargs).n_partitions for s in range(10)]
    assert data_pairs.count(stations) <= 3
    assert targeted.count(stations) >= 8


def test_split_merge_alone_is_checked_with_power():
    """A wrong concentration is rejected: the test above can fail."""
    L = np.random.default_rng(1).normal(size=(5, 3)) * 1.5
    counts, _ = split_merge_only_chain(L, 0.8, 40_000, 1)
    assert chi_square_p(counts, exact_posterior(L, 0.8)) > 1e-3
    assert chi_square_p(counts, exact_posterior(L, 1.6)) < 1e-6


def test_plain_gibbs_stays_split_where_split_merge_merges():
    """Two partitions of 2,000 observations holding the same subgoal. Merged is better by about 1,400 nats,
    but a single-site move only reseats one observation between two equally good partitions: their sizes
    drift neutrally and take far more than 100 sweeps to reach 0. One merge proposal per sweep merges them."""
    m = 2000
    L = np.full((2 * m, 4), -40.0)
    L[:, 0] = 0.0
    split = np.arange(2 * m) % 2
    eta = 0.01
    assert (
        log_joint(np.zeros(2 * m, dtype=int), np.array([0]), L, eta) > log_joint(split, np.array([0, 0]), L, eta) + 1000
    )
    plain = run_chain(L, rng=np.random.default_rng(0), eta=eta, sweeps=100, init=split)
    assert plain.trace_partitions.min() >= 2
    assert plain.n_partitions == 2
    with_sm = run_chain(L, rng=np.random.default_rng(0), eta=eta, sweeps=100, init=split, split_merge=1)
    assert with_sm.n_partitions == 1 and with_sm.subgoals.tolist() == [0]
    assert with_sm.split_merge_stats[2] >= 1


def test_duplicates_with_nearby_subgoals_merge_and_distinct_ones_stay():
    """Four stations visited twice (eight time-contiguous groups of 300); the visits of a station prefer two
    different candidates by 0.02 nats per observation, all others explain nothing. Started with one partition
    per visit, plain Gibbs is still split after 40 sweeps; with split-merge the mode is the four stations."""
    rng = np.random.default_rng(3)
    n_per, stations = 300, 4
    L = np.full((2 * stations * n_per, 100), -60.0)
    truth = []
    for visit in range(2):
        for s in range(stations):
            rows = slice((visit * stations + s) * n_per, (visit * stations + s + 1) * n_per)
            common = rng.normal(0.0, 0.3, n_per)
            L[rows, 2 * s + visit] = common
            L[rows, 2 * s + 1 - visit] = common - 0.02
            truth += [s] * n_per
    init = np.repeat(np.arange(2 * stations), n_per)  # each visit its own partition
    plain = run_chain(L, rng=np.random.default_rng(1), eta=0.1, sweeps=40, init=init)
    sm = run_chain(L, rng=np.random.default_rng(1), eta=0.1, sweeps=40, init=init, split_merge=8)
    assert plain.n_partitions > stations
    assert sm.n_partitions == stations
    assert len(set(zip(sm.labels.tolist(), truth, strict=True))) == stations  # the stations, up to numbering


def test_split_merge_settings_are_checked():
    with pytest.raises(ValueError, match="split_merge"):
        run_chain(np.zeros((3, 2)), rng=np.random.default_rng(0), split_merge=-1)


def test_split_merge_runs_are_reproducible():
    L = np.random.default_rng(0).normal(size=(80, 6)) * 2
    a = run_chain(L, rng=np.random.default_rng(5), sweeps=20, split_merge=4)
    b = run_chain(L, rng=np.random.default_rng(5), sweeps=20, split_merge=4)
    assert np.array_equal(a.trace_log_posterior, b.trace_log_posterior)
    assert a.split_merge_stats == b.split_merge_stats
