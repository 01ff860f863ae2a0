"""Far-field RTDP: exact where it must be, certified bounds, agreement with exact value iteration."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.demos import random_demonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import greedy_sets
from bnirl.gridworld.planners.rewards import subgoal_rewards
from bnirl.gridworld.planners.rtdp_farfield import (
    FarFieldConfig,
    farfield_rtdp,
    farfield_subgoal_q,
    heuristic_params,
)
from bnirl.gridworld.planners.sample_set import Workspace
from bnirl.gridworld.planners.value_iteration import q_values, value_iteration


def _exact(w: GridWorld, goals, c: float = 1.0, tol: float = 1e-9):
    rewards = subgoal_rewards(goals, w.n_states, c)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=tol)
    return rewards, vi.values


@pytest.mark.parametrize("outside", ["estimate", "bound"])
def test_without_noise_rtdp_values_are_the_closed_form(outside):
    w = GridWorld(40, 30, p_success=1.0)
    d = random_demonstration(w, np.random.default_rng(2))
    g = int(d.states[-1])
    res = farfield_rtdp(
        w.next_state,
        w.outcome_prob,
        w.gamma,
        w.width,
        [g],
        [1.0],
        d.states,
        config=FarFieldConfig(outside=outside, tol=1e-9, seed_radius=1),
    )
    assert res.converged
    closed = w.gamma ** w.chebyshev(res.states, g) / (1 - w.gamma)
    assert np.max(np.abs(res.values - closed)) <= 1e-8


def test_sample_set_contains_the_demonstration_and_its_neighbours():
    w = GridWorld(50, 50)
    d = random_demonstration(w, np.random.default_rng(4))
    res = farfield_rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, [int(d.states[5])], [1.0], d.states)
    need = np.unique(np.concatenate([d.states, w.next_state[d.states].ravel()]))
    assert np.isin(need, res.states).all()
    assert res.states.size < w.n_states  # it does not solve the whole grid


@pytest.mark.parametrize("goal_xy", [(12, 12), (0, 0), (24, 3)])
def test_admissible_heuristic_is_a_super_solution(goal_xy):
    w = GridWorld(25, 25)
    g = int(w.state(*goal_xy))
    scale, beta = heuristic_params(w.next_state, w.p_success, w.p_slip, w.gamma, [g], [1.0])
    h = scale * beta ** w.chebyshev(np.arange(w.n_states), g)
    _, v = _exact(w, [g])
    assert np.all(h >= v[:, 0] - 1e-9)
    # T h <= h: one Bellman backup cannot raise the heuristic (which is why h >= V*)
    th = q_values(
        w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([g], w.n_states), h[:, None], np.arange(w.n_states)
    )[0].max(axis=1)
    assert np.all(th <= h + 1e-9)


def test_certified_bounds_contain_the_exact_values_and_solved_states_agree():
    w = GridWorld(30, 30)
    d = random_demonstration(w, np.random.default_rng(7))
    g = int(d.states[-1])
    res = farfield_rtdp(
        w.next_state,
        w.outcome_prob,
        w.gamma,
        w.width,
        [g],
        [1.0],
        d.states,
        config=FarFieldConfig(bounds=True, seed_radius=8),
    )
    _, v = _exact(w, [g])
    exact = v[res.states, 0]
    assert np.all(res.lower <= exact + 1e-9) and np.all(exact <= res.upper + 1e-9)
    # the box around the subgoal is certified to a few thousandths of ~66
    solved = res.solved(0.05)
    assert g in solved and solved.size >= 9
    idx = np.isin(res.states, solved)
    assert np.max(np.abs(res.values[idx] - exact[idx])) <= 0.05


def test_rtdp_q_agrees_with_exact_value_iteration_on_the_demonstration():
    w = GridWorld(60, 45)
    work = Workspace(w.n_states)
    agree = []
    for seed in range(4):
        d = random_demonstration(w, np.random.default_rng(seed), n_subgoals=2)
        goals = np.unique(d.states)
        obs = d.observed_states
        rewards, v = _exact(w, goals, tol=1e-7)
        qe = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, v, obs)
        qr, stats = farfield_subgoal_q(
            w.next_state, w.outcome_prob, w.gamma, w.width, goals, d.states, obs, workspace=work
        )
        assert np.all(stats[:, 0] < w.n_states)
        a = qe.shape[2]
        se = greedy_sets(qe.reshape(-1, a))
        best = qr.reshape(-1, a).argmax(axis=1)
        agree.append(se[np.arange(best.size), best].mean())
        rel = np.abs(qr - qe) / np.abs(qe).max(axis=2, keepdims=True)
        assert np.median(rel) < 1e-3
    assert min(agree) >= 0.98
    assert work.is_clean()


def test_whole_grid_sample_set_reproduces_value_iteration():
    w = GridWorld(9, 8)
    d = random_demonstration(w, np.random.default_rng(1))
    goals = np.unique(d.states)
    obs = d.observed_states
    rewards, v = _exact(w, goals, tol=1e-9)
    qe = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, v, obs)
    qr, stats = farfield_subgoal_q(
        w.next_state,
        w.outcome_prob,
        w.gamma,
        w.width,
        goals,
        d.states,
        obs,
        config=FarFieldConfig(tol=1e-9, seed_radius=8),
    )
    assert np.all(stats[:, 0] == w.n_states)
    assert np.max(np.abs(qr - qe)) <= 1e-7


def test_rtdp_rejects_non_slip_models_and_bad_states():
    w = GridWorld(5, 5)
    m = np.full((9, 9), 1 / 9)
    m[0] = np.eye(9)[0]
    with pytest.raises(ValueError, match="slip"):
        farfield_rtdp(w.next_state, m, w.gamma, w.width, [0], [1.0], [3])
    with pytest.raises(ValueError):
        farfield_rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, [99], [1.0], [3])


def test_linear_reward_over_many_states_agrees_with_exact_value_iteration():
    """Abbeel's rewards: hundreds of weighted indicator states, mostly positive."""
    from bnirl.gridworld.planners.rewards import linear_indicator_reward

    w = GridWorld(70, 50)
    d = random_demonstration(w, np.random.default_rng(21))
    feats = np.unique(d.states)
    rng = np.random.default_rng(0)
    weights = rng.random(feats.size) - 0.2
    rewards = linear_indicator_reward(feats, weights, w.n_states)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=1e-7)
    obs = d.observed_states
    qe = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, vi.values, obs)[0]
    res = farfield_rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, feats, weights, d.states, obs)
    assert res.converged and res.states.size < w.n_states
    se = greedy_sets(qe)
    assert se[np.arange(obs.size), res.q.argmax(axis=1)].mean() >= 0.98
    assert np.max(np.abs(res.q - qe) / np.abs(qe).max(axis=1, keepdims=True)) < 0.03
