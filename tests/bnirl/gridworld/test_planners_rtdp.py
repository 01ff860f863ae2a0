"""The paper's RTDP (section III-A): exact where it covers the grid, a lower bound elsewhere, growth."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.demos import random_demonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.planners.rewards import linear_indicator_reward, subgoal_rewards
from bnirl.gridworld.planners.rtdp import (
    RTDPConfig,
    rtdp,
    rtdp_subgoal_q,
    solve_sample_set,
)
from bnirl.gridworld.planners.rtdp_kernels import sample_outcome
from bnirl.gridworld.planners.sample_set import Workspace
from bnirl.gridworld.planners.value_iteration import q_values, value_iteration


def _snake(w: GridWorld) -> np.ndarray:
    """A demonstration path through every cell, row by row, alternating direction."""
    cells = [(x if y % 2 == 0 else w.width - 1 - x, y) for y in range(w.height) for x in range(w.width)]
    return np.array([int(w.state(x, y)) for x, y in cells])


def _initial_set(w: GridWorld, states: np.ndarray) -> set[int]:
    return set(np.asarray(states).tolist()) | set(w.next_state[states].ravel().tolist())


def test_a_demonstration_covering_the_grid_gives_exact_value_iteration():
    w = GridWorld(7, 6)
    demo = _snake(w)
    goals = np.array([int(w.state(0, 0)), int(w.state(3, 2)), int(w.state(6, 5))])
    rewards = subgoal_rewards(goals, w.n_states)
    exact = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=1e-10)
    everywhere = np.arange(w.n_states)
    qe = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, exact.values, everywhere)
    qr, stats = rtdp_subgoal_q(
        w.next_state, w.outcome_prob, w.gamma, w.width, goals, demo, everywhere, config=RTDPConfig(tol=1e-9)
    )
    assert np.all(stats[:, 0] == w.n_states)  # the seed set is already the whole grid
    assert np.all(stats[:, 1] == 1)  # so the first simulation adds nothing
    assert np.max(np.abs(qr - qe)) <= 1e-8


def test_neighbours_of_every_other_row_cover_the_grid_too():
    w = GridWorld(8, 7)
    rows = [1, 4, 6]  # every cell is within one king move of these rows
    demo = np.array([int(w.state(x if i % 2 == 0 else 7 - x, y)) for i, y in enumerate(rows) for x in range(8)])
    g = int(w.state(5, 4))
    res = rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, [g], [2.0], demo, config=RTDPConfig(tol=1e-9))
    exact = value_iteration(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([g], w.n_states, 2.0), tol=1e-10)
    assert res.converged and res.states.size == w.n_states
    assert np.max(np.abs(res.values - exact.values[res.states, 0])) <= 1e-8


def test_zero_outside_makes_sample_set_values_lower_bounds_of_v_star():
    w = GridWorld(30, 30)
    d = random_demonstration(w, np.random.default_rng(4))
    g = int(d.states[-1])
    res = rtdp(
        w.next_state,
        w.outcome_prob,
        w.gamma,
        w.width,
        [g],
        [1.0],
        d.states,
        config=RTDPConfig(tol=1e-8, boundary="zero-outside"),
    )
    exact = value_iteration(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([g], w.n_states), tol=1e-9).values[
        res.states, 0
    ]
    assert np.all(res.values <= exact + 1e-7)
    assert np.any(res.values < exact - 1e-3)  # and below V* somewhere: 0 is not an estimate
    # the warm-started rounds end at the fixed point of the final sample set
    again = solve_sample_set(
        w.next_state, w.outcome_prob, w.gamma, w.width, [g], [1.0], res.states, tol=1e-9, boundary="zero-outside"
    )
    assert np.max(np.abs(again - res.values)) <= 2e-8


def test_seed_set_is_the_demonstration_and_its_one_step_successors():
    w = GridWorld(25, 25)
    d = random_demonstration(w, np.random.default_rng(9))
    res = rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, [int(d.states[-1])], [1.0], d.states)
    seed = _initial_set(w, d.states)
    assert res.sizes[0] == len(seed)
    assert set(res.states[: res.sizes[0]].tolist()) == seed  # kept in insertion order


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_reward_off_the_demonstration_pulls_every_simulation_out_of_the_seed_set(seed):
    """The greedy simulation must leave the seed set: it heads for a rewarded cell beside the path.

    Demonstration along row 3; reward at (4, 4), one step off it, so (4, 4) is in the seed set but
    its neighbours on row 5 are not. Whatever demonstration state a simulation starts from, the
    greedy policy walks to (4, 4) and rests there, so the first round must add row 5's cells.
    """
    w = GridWorld(9, 9)
    demo = np.array([int(w.state(x, 3)) for x in range(9)])
    r = int(w.state(4, 4))
    res = rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, [r], [1.0], demo, config=RTDPConfig(seed=seed))
    seed_set = _initial_set(w, demo)
    assert res.converged and res.rounds >= 2
    assert res.sizes[0] == len(seed_set) and np.all(np.diff(res.sizes) > 0)
    assert {int(w.state(x, 5)) for x in (3, 4, 5)} <= set(res.states.tolist())


def test_simulations_are_seeded_and_candidates_independent_of_their_split():
    w = GridWorld(40, 40)
    d = random_demonstration(w, np.random.default_rng(12), n_subgoals=2)
    goals = np.unique(d.states)
    obs = d.observed_states
    work = Workspace(w.n_states)
    q1, s1 = rtdp_subgoal_q(
        w.next_state, w.outcome_prob, w.gamma, w.width, goals, d.states, obs, config=RTDPConfig(seed=5), workspace=work
    )
    half = goals.size // 2
    qa, sa = rtdp_subgoal_q(
        w.next_state,
        w.outcome_prob,
        w.gamma,
        w.width,
        goals[half:],
        d.states,
        obs,
        config=RTDPConfig(seed=5),
        workspace=work,
    )
    assert np.array_equal(q1[half:], qa) and np.array_equal(s1[half:], sa)
    _, s2 = rtdp_subgoal_q(
        w.next_state, w.outcome_prob, w.gamma, w.width, goals, d.states, obs, config=RTDPConfig(seed=6), workspace=work
    )
    assert not np.array_equal(s1, s2)  # another seed, other simulations
    assert work.is_clean()
    # the sample set grows beyond the seed set for most candidates
    assert np.mean(s1[:, 1] > 1) > 0.5


def test_outcome_sampling_follows_the_slip_model():
    p, q = 0.7, 0.3 / 8
    u = (np.arange(200_000) + 0.5) / 200_000  # evenly spread draws
    for a in (0, 4, 8):
        k = np.array([sample_outcome(a, x, p, q, 9) for x in u[::10]])
        freq = np.bincount(k, minlength=9) / k.size
        expect = np.full(9, q)
        expect[a] = p
        assert np.allclose(freq, expect, atol=2e-4)


def _restricted_q(
    w: GridWorld, states: np.ndarray, values: np.ndarray, reward: np.ndarray, query: np.ndarray, stay_put: bool
) -> np.ndarray:
    """Q on the sample set by the boundary rule's definition: an outside successor is worth 0,
    or (stay-put) the outcome keeps the agent where it is."""
    v = dict(zip(states.tolist(), values.tolist(), strict=True))
    q = np.empty((query.size, 9))
    for r, s in enumerate(query.tolist()):
        succ = [v.get(int(t), v[s] if stay_put else 0.0) for t in w.next_state[s]]
        q[r] = reward[s] + w.gamma * w.outcome_prob @ np.array(succ)
    return q


@pytest.mark.parametrize("boundary", ["stay-put", "zero-outside"])
def test_linear_reward_with_negative_weights_runs_and_its_q_follows_the_boundary_rule(boundary):
    w = GridWorld(20, 20)
    d = random_demonstration(w, np.random.default_rng(21))
    feats = np.unique(d.states)
    weights = np.random.default_rng(0).random(feats.size) - 0.3
    res = rtdp(
        w.next_state,
        w.outcome_prob,
        w.gamma,
        w.width,
        feats,
        weights,
        d.states,
        d.observed_states,
        config=RTDPConfig(boundary=boundary),
    )
    assert res.converged and res.q.shape == (d.n_observations, 9)
    reward = linear_indicator_reward(feats, weights, w.n_states).dense()[:, 0]
    again = solve_sample_set(
        w.next_state, w.outcome_prob, w.gamma, w.width, feats, weights, res.states, boundary=boundary
    )
    expect = _restricted_q(w, res.states, again, reward, d.observed_states, boundary == "stay-put")
    assert np.max(np.abs(res.q - expect)) <= 1e-4


def _dense_sample_set_values(w: GridWorld, states: np.ndarray, reward: np.ndarray, stay_put: bool) -> np.ndarray:
    """Value iteration on the sample set as an explicit MDP (dense, plain synchronous sweeps)."""
    slot = {s: i for i, s in enumerate(states.tolist())}
    n = states.size
    p = np.zeros((9, n, n))  # p[a, i, j]; missing mass (zero-outside) leads to value 0
    for i, s in enumerate(states.tolist()):
        for k, t in enumerate(w.next_state[s].tolist()):
            j = slot.get(t, i if stay_put else None)
            if j is not None:
                p[:, i, j] += w.outcome_prob[:, k]
    v = np.zeros(n)
    for _ in range(20_000):
        new = (reward[states][None, :] + w.gamma * p @ v).max(axis=0)
        if np.max(np.abs(new - v)) < 1e-13:
            break
        v = new
    return new


@pytest.mark.parametrize("boundary", ["stay-put", "zero-outside"])
def test_the_solve_is_value_iteration_of_the_sample_set_under_its_boundary(boundary):
    w = GridWorld(9, 8)
    rng = np.random.default_rng(5)
    states = np.sort(rng.choice(w.n_states, 40, replace=False))
    goal, bad = int(states[7]), int(states[20])
    rewards, values = [goal, bad], [1.0, -0.5]
    got = solve_sample_set(
        w.next_state, w.outcome_prob, w.gamma, w.width, rewards, values, states, tol=1e-11, boundary=boundary
    )
    reward = np.zeros(w.n_states)
    reward[rewards] = values
    expect = _dense_sample_set_values(w, states, reward, boundary == "stay-put")
    assert np.max(np.abs(got - expect)) <= 1e-9


def test_stay_put_values_are_at_least_the_zero_outside_ones():
    """A move off the set keeps the agent in place (worth V(s) >= 0) instead of ending at 0."""
    w = GridWorld(25, 25)
    d = random_demonstration(w, np.random.default_rng(2))
    g = int(d.states[-1])
    args = (w.next_state, w.outcome_prob, w.gamma, w.width, [g], [1.0], np.unique(d.states))
    zero = solve_sample_set(*args, boundary="zero-outside")
    stay = solve_sample_set(*args, boundary="stay-put")
    assert np.all(stay >= zero - 1e-6) and np.any(stay > zero + 1e-2)


@pytest.mark.parametrize("boundary", ["stay-put", "zero-outside"])
def test_barto_updates_end_at_the_fixed_point_of_the_final_sample_set(boundary):
    w = GridWorld(40, 40)
    d = random_demonstration(w, np.random.default_rng(8))
    goals = np.unique(d.states)[::7]
    for g in goals.tolist():
        res = rtdp(
            w.next_state,
            w.outcome_prob,
            w.gamma,
            w.width,
            [g],
            [1.0],
            d.states,
            config=RTDPConfig(tol=1e-9, boundary=boundary, seed=3),
        )
        again = solve_sample_set(
            w.next_state, w.outcome_prob, w.gamma, w.width, [g], [1.0], res.states, tol=1e-11, boundary=boundary
        )
        assert res.converged and np.max(np.abs(res.values - again)) <= 2e-8
        assert (res.backups > 0) == (res.rounds > 1)  # one backup pass per growing trial


def test_trial_and_full_updates_share_the_seed_and_the_stop_rule():
    w = GridWorld(40, 40)
    d = random_demonstration(w, np.random.default_rng(8))
    g = int(np.unique(d.states)[3])
    runs = {
        u: rtdp(
            w.next_state, w.outcome_prob, w.gamma, w.width, [g], [1.0], d.states, config=RTDPConfig(updates=u, seed=4)
        )
        for u in ("trial", "full")
    }
    assert runs["trial"].sizes[0] == runs["full"].sizes[0] == len(_initial_set(w, d.states))
    assert all(r.converged and r.sizes.size == r.rounds for r in runs.values())
    assert runs["full"].backups == 0
    assert runs["trial"].sweeps < runs["full"].sweeps  # one seed and one final solve, not one per round


def test_bad_input():
    w = GridWorld(5, 5)
    m = np.full((9, 9), 1 / 9)
    m[0] = np.eye(9)[0]
    with pytest.raises(ValueError, match="slip"):
        rtdp(w.next_state, m, w.gamma, w.width, [0], [1.0], [3])
    with pytest.raises(ValueError):
        rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, [99], [1.0], [3])
    with pytest.raises(ValueError):
        rtdp(w.next_state, w.outcome_prob, w.gamma, w.width, [0], [1.0], [])
    with pytest.raises(ValueError):
        RTDPConfig(tol=0.0)
