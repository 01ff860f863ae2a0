"""Abbeel & Ng's projection method: feature expectations by definition, projection invariants."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.abbeel import (
    UNIFORM,
    PropagationWorkspace,
    expert_feature_expectations,
    feature_expectations,
    learn_abbeel,
)
from bnirl.gridworld.demos import demonstrate, random_demonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import policy_mismatches


def test_expert_feature_expectations_are_discounted_visit_counts():
    w = GridWorld(10, 10)
    d = demonstrate(w, int(w.state(1, 1)), np.array([int(w.state(6, 2))]), np.random.default_rng(0))
    feats = np.unique(d.states)
    mu = expert_feature_expectations(d, feats, 0.9)
    for j, s in enumerate(feats):
        assert mu[j] == pytest.approx(sum(0.9**t for t, x in enumerate(d.states) if x == s))


def test_propagated_feature_expectations_match_a_dense_forward_pass():
    w = GridWorld(7, 6)
    p = w.dense_transitions()
    rng = np.random.default_rng(1)
    policy = rng.integers(0, 9, w.n_states).astype(np.int8)
    feats = np.sort(rng.choice(w.n_states, 8, replace=False))
    start, horizon = 10, 25
    pw = PropagationWorkspace(w.n_states)
    mu, dropped = feature_expectations(w, start, horizon, feats, policy, workspace=pw)
    d = np.zeros(w.n_states)
    d[start] = 1.0
    expect = np.zeros(feats.size)
    p_pi = p[policy.astype(int), np.arange(w.n_states), :]
    for t in range(horizon):
        expect += w.gamma**t * d[feats]
        d = d @ p_pi
    assert np.allclose(mu, expect, atol=1e-8 + dropped)
    # uniformly random policy: average of the nine actions
    mu_u, _ = feature_expectations(w, start, horizon, feats, np.full(w.n_states, UNIFORM, np.int8), workspace=pw)
    d = np.zeros(w.n_states)
    d[start] = 1.0
    p_u = p.mean(axis=0)
    expect = np.zeros(feats.size)
    for t in range(horizon):
        expect += w.gamma**t * d[feats]
        d = d @ p_u
    assert np.allclose(mu_u, expect, atol=1e-8)
    a = pw.arrays
    assert not a.d.any() and not a.nd.any() and (a.feat_of == -1).all()


@pytest.mark.parametrize("planner", ["vi", "rtdp", "rtdp-farfield"])
def test_projection_invariants_and_the_output_policy(planner):
    w = GridWorld(30, 30)
    d = random_demonstration(w, np.random.default_rng(3))
    res = learn_abbeel(w, d, planner=planner, max_iter=12)
    assert res.mixture.shape == (res.iterations + 1,)
    assert res.mixture.sum() == pytest.approx(1.0) and np.all(res.mixture >= 0)
    assert np.all(np.diff(res.margins) <= 1e-12)  # ||mu_E - mu_bar|| never grows
    assert res.component_losses[0] == pytest.approx(8 / 9)
    assert res.policy_loss_mixture == pytest.approx(res.mixture @ res.component_losses)
    # the output policy is the component closest to mu_E, its loss counted and as a fraction
    assert res.output_component == 1 + int(np.argmin(res.distances))
    out_q = res.learned_q[res.output_component - 1]
    assert res.policy_loss_count == policy_mismatches(out_q, d.actions)
    assert res.policy_loss == pytest.approx(res.policy_loss_count / d.n_observations)
    assert res.learned_q.shape == (res.iterations, d.n_observations, 9)
    assert np.all(res.planner_stats[:, 0] <= w.n_states) and np.all(res.planner_stats[:, 1] >= 1)
