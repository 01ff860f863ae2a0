"""The Gibbs sampler against the exact posterior obtained by enumeration (the definition of right)."""

from __future__ import annotations

import collections
import math

import numpy as np
import pytest
from scipy import stats

from bnirl.exact import exact_posterior, marginal_subgoal_of_observation, set_partitions
from bnirl.sampler import (
    SamplerSettings,
    _canonical,
    best_of,
    gibbs_sample,
    log_crp,
    log_joint,
    sample_chains,
)

SWEEPS = 60_000
BURN_IN = 500
THIN = 3


def run_chain(loglik, *, rng, init="sequential", log_prior=None, near=None, **settings):
    """One chain with these sampler settings (``eta``, ``sweeps``, ``split_merge``, ... as keywords)."""
    return gibbs_sample(loglik, SamplerSettings(**settings), rng=rng, init=init, log_prior=log_prior, near=near)


def empirical_states(post, burn_in: int = BURN_IN, thin: int = THIN) -> collections.Counter:
    counts: collections.Counter = collections.Counter()
    for s in range(burn_in, post.state_labels.shape[0], thin):
        labels, goals = _canonical(post.state_labels[s], post.state_subgoals[s])
        counts[(tuple(labels.tolist()), tuple(goals.tolist()))] += 1
    return counts


def chi_square_p(counts: collections.Counter, exact: dict) -> float:
    """Goodness of fit of sampled state counts to the exact posterior, cells pooled to expected >= 5."""
    total = sum(counts.values())
    keys = sorted(exact, key=exact.__getitem__, reverse=True)
    obs, exp = [], []
    acc_o = acc_e = 0.0
    for k in keys:
        acc_o += counts.get(k, 0)
        acc_e += exact[k] * total
        if acc_e >= 5:
            obs.append(acc_o)
            exp.append(acc_e)
            acc_o = acc_e = 0.0
    if acc_e > 0:
        obs[-1] += acc_o
        exp[-1] += acc_e
    return float(stats.chisquare(obs, exp).pvalue)


def test_set_partitions_counts_are_bell_numbers():
    assert [sum(1 for _ in set_partitions(n)) for n in range(1, 7)] == [1, 2, 5, 15, 52, 203]


def test_log_crp_matches_sequential_seating_probability():
    eta = 0.7
    # seating 0, 0, 1, 0, 2: eta/eta * 1/(1+eta) * eta/(2+eta) * 2/(3+eta) * eta/(4+eta)
    p = 1.0 * (1 / (1 + eta)) * (eta / (2 + eta)) * (2 / (3 + eta)) * (eta / (4 + eta))
    assert log_crp(np.array([0, 0, 1, 0, 2]), eta) == pytest.approx(math.log(p), rel=1e-12)


def test_log_joint_is_prior_times_likelihood():
    rng = np.random.default_rng(3)
    L = rng.normal(size=(4, 3))
    labels, goals = np.array([0, 1, 0, 1]), np.array([2, 0])
    expected = log_crp(labels, 1.3) + 2 * math.log(1 / 3) + L[0, 2] + L[1, 0] + L[2, 2] + L[3, 0]
    assert log_joint(labels, goals, L, 1.3) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("n", "g", "eta", "scale", "seed", "prior"),
    [
        (5, 3, 0.8, 1.5, 1, None),
        (4, 3, 2.0, 3.0, 2, None),
        (6, 2, 0.5, 1.0, 3, None),
        (4, 3, 1.0, 2.0, 4, np.log([0.6, 0.3, 0.1])),
    ],
)
def test_long_run_frequencies_match_exact_posterior(n, g, eta, scale, seed, prior):
    """Chi-square goodness of fit at significance 0.001 over all (partition, subgoals) states."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(n, g)) * scale
    exact = exact_posterior(L, eta, prior)
    post = run_chain(
        L, rng=np.random.default_rng(100 + seed), eta=eta, sweeps=SWEEPS, log_prior=prior, record_states=True
    )
    counts = empirical_states(post)
    assert chi_square_p(counts, exact) > 1e-3
    # per-observation subgoal marginals within 0.02
    emp = np.zeros((n, g))
    for (labels, goals), c in counts.items():
        for i, lab in enumerate(labels):
            emp[i, goals[lab]] += c
    emp /= sum(counts.values())
    assert np.max(np.abs(emp - marginal_subgoal_of_observation(exact, n, g))) < 0.02


@pytest.mark.parametrize("init", ["single", np.array([0, 1, 2, 0, 1])])
def test_long_run_frequencies_do_not_depend_on_the_start(init):
    rng = np.random.default_rng(7)
    L = rng.normal(size=(5, 3)) * 1.5
    exact = exact_posterior(L, 1.0)
    post = run_chain(L, rng=np.random.default_rng(8), eta=1.0, sweeps=SWEEPS, record_states=True, init=init)
    assert chi_square_p(empirical_states(post), exact) > 1e-3


def test_start_from_one_partition_escapes_a_many_partition_trap():
    """Two well-separated groups; a sequential start seats them apart, one partition each; from one partition
    the chain must split it, and from a planted wrong partition it must repair it."""
    L = np.full((40, 3), -30.0)
    L[:20, 0] = 0.0
    L[20:, 2] = 0.0
    for init in ("sequential", "single", np.arange(40) % 4):
        post = run_chain(L, rng=np.random.default_rng(0), eta=1.0, sweeps=10, init=init)
        assert post.labels.tolist() == [0] * 20 + [1] * 20 and post.subgoals.tolist() == [0, 2]


def test_best_of_keeps_the_highest_mode():
    L = np.random.default_rng(4).normal(size=(50, 6)) * 2
    chains = [
        run_chain(L, rng=np.random.default_rng(s), sweeps=5, init=i) for s, i in [(0, "sequential"), (1, "single")]
    ]
    assert best_of(chains).log_posterior == max(c.log_posterior for c in chains)


def test_fit_statistic_rejects_a_wrong_posterior():
    """The exactness test has power: samples of one model are rejected against a different eta."""
    rng = np.random.default_rng(1)
    L = rng.normal(size=(5, 3)) * 1.5
    post = run_chain(L, rng=np.random.default_rng(101), eta=0.8, sweeps=SWEEPS, record_states=True)
    counts = empirical_states(post)
    assert chi_square_p(counts, exact_posterior(L, 0.8)) > 1e-3
    assert chi_square_p(counts, exact_posterior(L, 1.6)) < 1e-6


def test_same_seed_same_result_and_different_seed_different_trace():
    L = np.random.default_rng(0).normal(size=(60, 8)) * 2
    a = run_chain(L, rng=np.random.default_rng(5), sweeps=30)
    b = run_chain(L, rng=np.random.default_rng(5), sweeps=30)
    c = run_chain(L, rng=np.random.default_rng(6), sweeps=30)
    assert np.array_equal(a.labels, b.labels) and np.array_equal(a.subgoals, b.subgoals)
    assert np.array_equal(a.trace_log_posterior, b.trace_log_posterior)
    assert not np.array_equal(a.trace_log_posterior, c.trace_log_posterior)


def test_mode_is_the_best_sample_and_its_log_posterior_is_exact():
    L = np.random.default_rng(2).normal(size=(40, 6)) * 3
    post = run_chain(L, rng=np.random.default_rng(0), eta=1.0, sweeps=40)
    assert post.trace_log_posterior[post.mode_sweep] == pytest.approx(post.trace_log_posterior.max())
    assert post.log_posterior == pytest.approx(post.trace_log_posterior.max(), abs=1e-8)
    assert post.log_posterior == pytest.approx(log_joint(post.labels, post.subgoals, L, 1.0))
    # labels are numbered by first appearance
    firsts = [int(np.argmax(post.labels == k)) for k in range(post.n_partitions)]
    assert firsts == sorted(firsts)


def test_many_partitions_grow_capacity_and_stay_consistent():
    """200 observations each explained only by its own candidate: needs more than the initial 64 slots."""
    n = 200
    L = np.full((n, n), -50.0)
    np.fill_diagonal(L, 0.0)
    post = run_chain(L, rng=np.random.default_rng(0), eta=1.0, sweeps=5)
    assert post.n_partitions == n
    assert sorted(post.subgoals.tolist()) == list(range(n))
    assert post.log_posterior == pytest.approx(post.trace_log_posterior.max(), rel=1e-9)


def test_concentrated_likelihood_recovers_two_clusters():
    L = np.full((30, 4), -20.0)
    L[:15, 1] = 0.0
    L[15:, 3] = 0.0
    post = run_chain(L, rng=np.random.default_rng(0), eta=1.0, sweeps=20)
    assert post.n_partitions == 2
    assert post.subgoals.tolist() == [1, 3]
    assert post.labels.tolist() == [0] * 15 + [1] * 15


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"loglik": np.zeros((0, 3))}, "non-empty"),
        ({"loglik": np.array([[0.0, np.nan]])}, "finite"),
        ({"loglik": np.zeros((3, 2)), "eta": 0.0}, "eta"),
        ({"loglik": np.zeros((3, 2)), "sweeps": 0}, "sweeps"),
        ({"loglik": np.zeros((3, 2)), "log_prior": np.zeros(3)}, "log_prior"),
        ({"loglik": np.zeros((3, 2)), "init": "random"}, "init must be"),
        ({"loglik": np.zeros((3, 2)), "init": np.array([0, 1])}, "init labels"),
    ],
)
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        run_chain(rng=np.random.default_rng(0), **kwargs)


def test_polish_climbs_to_a_mode_without_the_sweeps_stray_singletons():
    """Two clear groups with weak, broad likelihoods: samples keep seating a few observations alone; the
    polished mode has the two groups, its joint is at least the best sample's and a local maximum."""
    rng = np.random.default_rng(5)
    L = np.full((300, 40), -3.0) + rng.normal(0, 0.5, (300, 40))
    L[:150, 0] += 3.0
    L[150:, 1] += 3.0
    raw = run_chain(L, rng=np.random.default_rng(0), eta=5.0, sweeps=30)
    polished = run_chain(L, rng=np.random.default_rng(0), eta=5.0, sweeps=30, polish=10)
    assert raw.n_partitions > 2 and polished.sampled_partitions == raw.n_partitions
    assert polished.n_partitions == 2 and sorted(polished.subgoals.tolist()) == [0, 1]
    assert polished.log_posterior >= raw.log_posterior
    assert polished.log_posterior == pytest.approx(log_joint(polished.labels, polished.subgoals, L, 5.0))
    # a local maximum: moving any one observation to the other partition lowers the joint
    for i in range(0, 300, 37):
        moved = polished.labels.copy()
        moved[i] = 1 - moved[i]
        assert log_joint(moved, polished.subgoals, L, 5.0) < polished.log_posterior


def test_chains_keep_the_best_mode_and_report_every_chain():
    """``sample_chains`` runs chains seeded ``seed`` and ``[seed, k]`` (in threads) and returns the most probable
    mode: the same as running each chain alone."""
    L = np.random.default_rng(3).normal(size=(40, 5)) * 3.0
    settings = SamplerSettings(eta=0.5, sweeps=3, chains=3)
    alone = [gibbs_sample(L, settings, rng=np.random.default_rng(s)) for s in (7, [7, 1], [7, 2])]
    both = sample_chains(L, settings, seed=7)
    assert both.chain_log_posteriors == tuple(p.log_posterior for p in alone)
    assert both.log_posterior == max(p.log_posterior for p in alone)
    assert len(set(both.chain_log_posteriors)) > 1  # the chains differ: the choice is real
    one = sample_chains(L, settings, seed=7, chains=(2,))
    assert one.log_posterior == alone[2].log_posterior
    with pytest.raises(ValueError, match="chains"):
        SamplerSettings(chains=0)
