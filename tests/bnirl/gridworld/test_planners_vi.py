"""Value iteration against closed forms, the pymdptoolbox oracle and brute force (dense solves)."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.mdp import GridWorld, slip_outcome_matrix
from bnirl.gridworld.planners.rewards import SparseRewards, linear_indicator_reward, subgoal_rewards
from bnirl.gridworld.planners.value_iteration import (
    chunk_columns,
    dense_policy_values,
    dense_value_iteration,
    greedy_policy,
    is_slip_matrix,
    q_values,
    subgoal_q_streamed,
    value_iteration,
    value_iteration_single,
)

# pymdptoolbox example.small(): P (A, S, S), R (S, A), gamma 0.9 (reference/irl.md 3.1)
SMALL_P = np.array([[[0.5, 0.5], [0.8, 0.2]], [[0.0, 1.0], [0.1, 0.9]]])
SMALL_R = np.array([[5.0, 10.0], [-1.0, 2.0]])


def test_pymdptoolbox_small_example_with_its_stopping_rule():
    v, policy, sweeps = dense_value_iteration(SMALL_P, SMALL_R, 0.9, tol=0.01, stop="span")
    assert v == pytest.approx([40.048625392716822, 33.65371175967546], abs=1e-12)
    assert policy.tolist() == [1, 0]
    assert sweeps == 26


def test_pymdptoolbox_small_example_converged_values_are_the_policy_solve():
    exact = dense_policy_values(SMALL_P, SMALL_R, 0.9, np.array([1, 0]))
    for tol in (1e-2, 1e-5, 1e-9):
        v, policy, _ = dense_value_iteration(SMALL_P, SMALL_R, 0.9, tol=tol)
        assert policy.tolist() == [1, 0]
        assert np.max(np.abs(v - exact)) <= tol


def test_corridor_without_noise_is_c_gamma_to_the_distance():
    width, goal, c = 25, 7, 2.5
    w = GridWorld(width, 1, p_success=1.0, gamma=0.95)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([goal], w.n_states, c), tol=1e-9)
    d = np.abs(np.arange(width) - goal)
    assert np.max(np.abs(vi.values[:, 0] - c * w.gamma**d / (1 - w.gamma))) <= 1e-9


def test_single_goal_without_noise_in_2d_is_c_gamma_to_the_king_distance():
    w = GridWorld(13, 9, p_success=1.0)
    goal = int(w.state(4, 6))
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([goal], w.n_states), tol=1e-8)
    d = w.chebyshev(np.arange(w.n_states), goal)
    assert np.max(np.abs(vi.values[:, 0] - w.gamma**d / (1 - w.gamma))) <= 1e-8


@pytest.mark.parametrize("extrapolate", [True, False])
@pytest.mark.parametrize("tol", [1e-2, 1e-5, 1e-8])
def test_stated_tolerance_holds_against_the_exact_linear_solve(tol, extrapolate):
    w = GridWorld(6, 5)
    goals = np.array([0, 13, 29])
    rewards = subgoal_rewards(goals, w.n_states, 1.0)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=tol, extrapolate=extrapolate)
    assert vi.converged and vi.error_bound <= tol
    p = w.dense_transitions()
    policy = greedy_policy(w.next_state, w.outcome_prob, w.gamma, rewards, vi.values)
    dense_r = rewards.dense()
    for j in range(goals.size):
        exact = dense_policy_values(p, dense_r[:, j], w.gamma, policy[:, j])
        assert np.max(np.abs(vi.values[:, j] - exact)) <= tol


def test_extrapolated_stopping_needs_far_fewer_sweeps():
    w = GridWorld(20, 20)
    r = subgoal_rewards([int(w.state(10, 10))], w.n_states)
    fast = value_iteration(w.next_state, w.outcome_prob, w.gamma, r, tol=1e-6)
    slow = value_iteration(w.next_state, w.outcome_prob, w.gamma, r, tol=1e-6, extrapolate=False)
    assert fast.sweeps * 3 < slow.sweeps
    assert np.max(np.abs(fast.values - slow.values)) <= 2e-6


def test_neighbour_table_vi_matches_dense_vi_on_a_small_noisy_grid():
    w = GridWorld(5, 4, p_success=0.7, gamma=0.9)
    p = w.dense_transitions()
    rng = np.random.default_rng(0)
    states = rng.choice(w.n_states, (3, 4))
    values = rng.normal(size=(3, 4))
    rewards = SparseRewards(states, values, w.n_states)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=1e-10)
    for j in range(3):
        v, policy, _ = dense_value_iteration(p, rewards.dense()[:, j], w.gamma, tol=1e-10)
        assert np.max(np.abs(vi.values[:, j] - v)) <= 2e-10
        q_dense = rewards.dense()[:, j][:, None] + w.gamma * np.einsum("ast,t->sa", p, v)
        q = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, vi.values, np.arange(w.n_states))
        assert np.max(np.abs(q[j] - q_dense)) <= 2e-10


def test_general_outcome_matrix_kernel_matches_dense():
    w = GridWorld(4, 4)
    rng = np.random.default_rng(1)
    m = rng.random((9, 9))
    m /= m.sum(axis=1, keepdims=True)
    assert is_slip_matrix(m) is None
    rewards = subgoal_rewards([5, 10], w.n_states)
    vi = value_iteration(w.next_state, m, 0.9, rewards, tol=1e-10)
    p = np.zeros((9, w.n_states, w.n_states))
    for a in range(9):
        for k in range(9):
            np.add.at(p[a], (np.arange(w.n_states), w.next_state[:, k]), m[a, k])
    for j in range(2):
        v, _, _ = dense_value_iteration(p, rewards.dense()[:, j], 0.9, tol=1e-10)
        assert np.max(np.abs(vi.values[:, j] - v)) <= 2e-10


def test_many_rewards_at_once_equal_one_at_a_time():
    w = GridWorld(9, 7)
    goals = np.array([3, 20, 44, 62])
    together = value_iteration(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards(goals, w.n_states))
    for j, g in enumerate(goals):
        alone = value_iteration(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([g], w.n_states))
        # columns stop independently: bit-for-bit the same as solving each reward alone
        assert np.array_equal(together.values[:, j], alone.values[:, 0])
        assert together.column_sweeps[j] == alone.sweeps


@pytest.mark.parametrize("goal_xy,tol", [((0, 0), 1e-9), ((5, 3), 1e-6), ((10, 6), 1e-9)])
def test_the_compiled_single_reward_solver_is_bit_identical_to_value_iteration(goal_xy, tol):
    w = GridWorld(11, 7)
    rewards = subgoal_rewards([int(w.state(*goal_xy))], w.n_states, 2.5)
    general = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=tol)
    single = value_iteration_single(w.next_state, w.outcome_prob, w.gamma, rewards, tol=tol)
    assert np.array_equal(single.values, general.values)
    assert (single.sweeps, single.residual, single.error_bound) == (
        general.sweeps,
        general.residual,
        general.error_bound,
    )
    assert single.converged and single.error_bound <= tol


def test_the_single_reward_solver_refuses_what_it_does_not_solve():
    w = GridWorld(5, 4)
    with pytest.raises(ValueError, match="exactly one reward"):
        value_iteration_single(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([1, 2], w.n_states))
    skewed = np.full((9, 9), 0.1)
    np.fill_diagonal(skewed, 0.2)
    skewed[0, 1] = 0.0
    with pytest.raises(ValueError, match="slip noise"):
        value_iteration_single(w.next_state, skewed, w.gamma, subgoal_rewards([1], w.n_states))


def test_slip_matrix_detection_and_linear_rewards():
    assert is_slip_matrix(slip_outcome_matrix(0.7)) == pytest.approx((0.7, 0.3 / 8))
    r = linear_indicator_reward([1, 4], [2.0, -1.0], 6)
    assert r.dense()[:, 0].tolist() == [0, 2.0, 0, 0, -1.0, 0]
    with pytest.raises(ValueError):
        SparseRewards(np.array([[7]]), np.array([[1.0]]), 5)
    with pytest.raises(ValueError):
        value_iteration(np.zeros((4, 9), np.int32), slip_outcome_matrix(0.7), 1.0, subgoal_rewards([0], 4))


def test_streamed_columns_give_the_one_shot_q_values_within_their_memory():
    w = GridWorld(14, 11)
    goals = np.array([0, 17, 60, 61, 100, 153])
    query = np.array([3, 40, 77, 120])
    rewards = subgoal_rewards(goals, w.n_states)
    whole = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards)
    expect = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, whole.values, query)
    tiny_mb = 2.5 * 5 * w.n_states * 8 / 2**20  # room for two columns per chunk
    assert chunk_columns(w.n_states, tiny_mb) == 2
    q, sweeps = subgoal_q_streamed(w.next_state, w.outcome_prob, w.gamma, goals, query, chunk_mb=tiny_mb)
    assert np.array_equal(q, expect)  # columns stop on their own: chunking changes nothing
    assert np.array_equal(sweeps, whole.column_sweeps)
    assert chunk_columns(10**6, 512.0) * 5 * 10**6 * 8 <= 512 * 2**20
