"""Greedy demonstrations: consistent with the MDP, seeded, and optimal for their targets."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.demos import demonstrate, greedy_action, random_demonstration, random_target
from bnirl.gridworld.mdp import DISPLACEMENTS, GridWorld
from bnirl.gridworld.metrics import greedy_sets
from bnirl.gridworld.planners.rewards import subgoal_rewards
from bnirl.gridworld.planners.value_iteration import q_values, value_iteration


def test_each_step_is_a_possible_outcome_and_the_demo_ends_at_its_target():
    w = GridWorld(20, 15)
    d = random_demonstration(w, np.random.default_rng(0))
    assert d.states.size == d.actions.size + 1
    assert d.states[-1] == d.targets[-1]
    for t in range(d.n_observations):
        assert d.states[t + 1] in w.next_state[d.states[t]]
        assert d.actions[t] == greedy_action(w, int(d.states[t]), int(d.targets[d.target_of_step[t]]))
        assert d.states[t] != d.targets[d.target_of_step[t]]


def test_same_seed_same_demonstration_other_seed_other_demonstration():
    w = GridWorld(30, 30)
    a = random_demonstration(w, np.random.default_rng(42))
    b = random_demonstration(w, np.random.default_rng(42))
    c = random_demonstration(w, np.random.default_rng(43))
    assert np.array_equal(a.states, b.states) and np.array_equal(a.actions, b.actions)
    assert not np.array_equal(a.states, c.states)


def test_multi_subgoal_demo_visits_its_targets_in_order():
    w = GridWorld(25, 25)
    d = random_demonstration(w, np.random.default_rng(3), n_subgoals=4)
    assert d.targets.size == 4
    where = [int(np.flatnonzero(d.states == g)[0]) for g in d.targets]
    assert where == sorted(where)
    assert np.all(np.diff(d.target_of_step) >= 0)
    assert set(d.target_of_step.tolist()) == {0, 1, 2, 3}


def test_greedy_action_moves_closer_in_king_moves_without_noise():
    w = GridWorld(12, 12, p_success=1.0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        s, g = (int(x) for x in rng.choice(w.n_states, 2, replace=False))
        d = demonstrate(w, s, np.array([g]), rng)
        assert d.n_observations == int(w.chebyshev(s, g))  # the fewest possible steps


def test_fixed_distance_targets():
    w = GridWorld(50, 40)
    rng = np.random.default_rng(1)
    for dist in (1, 7, 30):
        o = int(rng.integers(w.n_states))
        try:
            t = random_target(w, o, rng, dist)
        except ValueError:
            continue
        assert int(w.chebyshev(o, t)) == dist
    with pytest.raises(ValueError, match="no cell at distance"):
        random_target(w, int(w.state(0, 0)), rng, 60)


@pytest.mark.parametrize("goal_xy", [(7, 7), (0, 0), (14, 3), (2, 13)])
def test_geometric_greedy_action_is_optimal_up_to_the_loss_tie_tolerance(goal_xy):
    """The demonstrator's controller against exact value iteration for the target's subgoal reward."""
    w = GridWorld(15, 14)
    g = int(w.state(*goal_xy))
    rewards = subgoal_rewards([g], w.n_states)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=1e-9)
    states = np.array([s for s in range(w.n_states) if s != g])
    q = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, vi.values, states)[0]
    demo_actions = np.array([greedy_action(w, int(s), g) for s in states])
    ok = greedy_sets(q)[np.arange(states.size), demo_actions]
    assert ok.all()
    # and in the open middle of the grid it is an exact argmax (no tolerance needed)
    x, y = w.coords(states)
    mid = (x > 0) & (x < w.width - 1) & (y > 0) & (y < w.height - 1) & (w.chebyshev(states, g) <= 3)
    qm = q[mid]
    assert np.all(qm[np.arange(qm.shape[0]), demo_actions[mid]] >= qm.max(axis=1) - 1e-9)


def test_bad_demonstration_requests():
    w = GridWorld(5, 5)
    with pytest.raises(ValueError):
        demonstrate(w, 3, np.array([3]), np.random.default_rng(0))
    with pytest.raises(ValueError):
        random_demonstration(w, np.random.default_rng(0), n_subgoals=0)
    assert DISPLACEMENTS.shape == (9, 2)
