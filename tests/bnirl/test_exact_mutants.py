"""The enumeration oracle against closed forms: Bell numbers, the two-observation CRP posterior, marginals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bnirl.exact import exact_posterior, marginal_subgoal_of_observation, set_partitions

BELL = [1, 1, 2, 5, 15, 52, 203, 877]


@pytest.mark.parametrize("n", range(8))
def test_set_partitions_are_the_bell_number_of_restricted_growth_strings(n: int):
    parts = list(set_partitions(n))
    assert len(parts) == BELL[n] and len(set(parts)) == BELL[n]
    for p in parts:
        assert len(p) == n
        assert all(p[i] <= max(p[:i], default=-1) + 1 for i in range(n))  # restricted growth
        assert n == 0 or p[0] == 0
    assert list(set_partitions(0)) == [()]


def test_one_observation_is_the_softmax_of_its_likelihoods():
    ll = np.array([[0.0, 1.0, -2.0]])
    post = exact_posterior(ll, eta=0.7)
    w = np.exp(ll[0]) / np.exp(ll[0]).sum()
    assert set(post) == {((0,), (g,)) for g in range(3)}
    for g in range(3):
        assert post[((0,), (g,))] == pytest.approx(w[g], rel=1e-12)


def test_two_observations_match_the_crp_closed_form():
    ll = np.array([[0.3, -1.0], [0.0, 0.5]])
    eta, g = 1.7, 2
    joint = {}
    for a in range(g):  # same partition: CRP 1 / (1 + eta), one subgoal of prior 1 / G
        joint[((0, 0), (a,))] = 1 / (1 + eta) / g * math.exp(ll[0, a] + ll[1, a])
    for a in range(g):
        for b in range(g):  # two partitions: eta / (1 + eta), two subgoals
            joint[((0, 1), (a, b))] = eta / (1 + eta) / g**2 * math.exp(ll[0, a] + ll[1, b])
    z = sum(joint.values())
    post = exact_posterior(ll, eta)
    assert set(post) == set(joint) and len(post) == g + g * g
    for key, value in joint.items():
        assert post[key] == pytest.approx(value / z, rel=1e-10)
    marg = marginal_subgoal_of_observation(post, 2, g)
    assert marg.sum(axis=1) == pytest.approx([1.0, 1.0])
    expect_1_on_0 = sum(v for (labels, goals), v in joint.items() if goals[labels[1]] == 0) / z
    assert marg[1, 0] == pytest.approx(expect_1_on_0, rel=1e-10)


def test_a_log_prior_weights_the_subgoals():
    ll = np.zeros((1, 2))
    post = exact_posterior(ll, eta=1.0, log_prior=np.log([0.25, 0.75]))
    assert post[((0,), (1,))] == pytest.approx(0.75, rel=1e-12)
