"""Abbeel & Ng's projection method: feature expectations by definition, projection invariants."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.abbeel import (
    UNIFORM,
    PropagationWorkspace,
    _feature_expectations,
    expert_feature_expectations,
    learn_abbeel,
)
from bnirl.gridworld.demos import demonstrate, random_demonstration
from bnirl.gridworld.mdp import GridWorld


def test_expert_feature_expectations_are_discounted_visit_counts():
    w = GridWorld(10, 10)
    d = demonstrate(w, int(w.state(1, 1)), np.array([int(w.state(6, 2))]), np.random.default_rng(0))
    feats = np.unique(d.states)
    mu = expert_feature_expectations(d, feats, 0.9)
    for j, s in enumerate(feats):
        assert mu[j] == pytest.approx(sum(0.9 ** t for t, x in enumerate(d.states) if x == s))


def test_propagated_feature_expectations_match_a_dense_forward_pass():
    w = GridWorld(7, 6)
    p = w.dense_transitions()
    rng = np.random.default_rng(1)
    policy = rng.integers(0, 9, w.n_states).astype(np.int8)
    feats = np.sort(rng.choice(w.n_states, 8, replace=False))
    start, horizon = 10, 25
    pw = PropagationWorkspace(w.n_states)
    mu, dropped = _feature_expectations(w, start, horizon, feats, policy, pw)
    d = np.zeros(w.n_states)
    d[start] = 1.0
    expect = np.zeros(feats.size)
    p_pi = p[policy.astype(int), np.arange(w.n_states), :]
    for t in range(horizon):
        expect += w.gamma ** t * d[feats]
        d = d @ p_pi
    assert np.allclose(mu, expect, atol=1e-8 + dropped)
    # uniformly random policy: average of the nine actions
    mu_u, _ = _feature_expectations(w, start, horizon, feats,
                                    np.full(w.n_states, UNIFORM, np.int8), pw)
    d = np.zeros(w.n_states)
    d[start] = 1.0
    p_u = p.mean(axis=0)
    expect = np.zeros(feats.size)
    for t in range(horizon):
        expect += w.gamma ** t * d[feats]
        d = d @ p_u
    assert np.allclose(mu_u, expect, atol=1e-8)
    assert not pw.d.any() and not pw.nd.any() and (pw.feat_of == -1).all()


@pytest.mark.parametrize("planner", ["vi", "rtdp"])
def test_projection_invariants(planner):
    w = GridWorld(30, 30)
    d = random_demonstration(w, np.random.default_rng(3))
    res = learn_abbeel(w, d, planner=planner, max_iter=12)
    assert res.mixture.shape == (res.iterations + 1,)
    assert res.mixture.sum() == pytest.approx(1.0) and np.all(res.mixture >= 0)
    assert np.all(np.diff(res.margins) <= 1e-12)  # ||mu_E - mu_bar|| never grows
    assert res.component_losses[0] == pytest.approx(8 / 9)
    assert res.policy_loss == pytest.approx(res.mixture @ res.component_losses)
    assert 0.0 <= res.loss_closest <= 1.0
    assert res.learned_q.shape == (res.iterations, d.n_observations, 9)

