"""BNIRL on grid-world demonstrations: the learned subgoals and policy."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.demos import demonstrate, random_demonstration
from bnirl.gridworld.evaluation import bnirl_paper_loss
from bnirl.gridworld.learn import candidate_states, learn_bnirl
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import policy_loss, policy_mismatches
from bnirl.gridworld.planners.rewards import subgoal_rewards
from bnirl.gridworld.planners.rtdp import RTDPConfig
from bnirl.gridworld.planners.value_iteration import q_values, value_iteration
from bnirl.likelihood import q_value_loglik


def test_candidates_are_the_unique_visited_states_including_the_end():
    w = GridWorld(20, 20)
    d = random_demonstration(w, np.random.default_rng(0))
    c = candidate_states(d)
    assert np.array_equal(c, np.unique(d.states))
    assert d.states[-1] in c


def test_single_goal_demo_is_explained_by_its_goal():
    w = GridWorld(25, 25)
    start, goal = int(w.state(2, 3)), int(w.state(20, 18))
    d = demonstrate(w, start, np.array([goal]), np.random.default_rng(1))
    res = learn_bnirl(w, d, np.random.default_rng(2), planner="vi")
    assert res.policy_loss == 0.0
    # the last observations are explained by the demonstration's true goal
    assert res.subgoal_of_observation[-1] == goal
    assert res.timing_s["total"] >= res.timing_s["planning"] > 0


def test_multi_subgoal_demo_recovers_its_targets():
    w = GridWorld(30, 30)
    targets = np.array([int(w.state(25, 4)), int(w.state(26, 25)), int(w.state(4, 24))])
    d = demonstrate(w, int(w.state(3, 3)), targets, np.random.default_rng(3))
    res = learn_bnirl(w, d, np.random.default_rng(4), planner="vi")
    # every target has a learned subgoal on it or next to it, and nothing far from all targets
    dist = w.chebyshev(targets[:, None], res.subgoal_states[None, :])
    assert np.all(dist.min(axis=1) <= 1)
    assert res.policy_loss < 0.1


def test_learned_q_and_loss_follow_from_the_posterior_and_exact_q():
    w = GridWorld(15, 12)
    d = random_demonstration(w, np.random.default_rng(5), n_subgoals=2)
    res = learn_bnirl(w, d, np.random.default_rng(6), planner="vi", alpha=7.0)
    cands = res.candidates
    rewards = subgoal_rewards(cands, w.n_states)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards)
    q = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, vi.values, d.observed_states)
    gi = res.posterior.subgoals[res.posterior.labels]
    assert np.allclose(res.learned_q, q[gi, np.arange(d.n_observations)], atol=1e-5)
    assert res.policy_loss == pytest.approx(policy_loss(q[gi, np.arange(d.n_observations)], d.actions))
    # the sampler saw eq. 8 built from these Q-values
    ll = q_value_loglik(q, d.actions, 7.0)
    assert np.isfinite(ll).all()


def test_far_field_rtdp_and_value_iteration_learn_the_same_subgoals():
    w = GridWorld(40, 40)
    same = 0
    for seed in range(4):
        d = random_demonstration(w, np.random.default_rng(10 + seed), n_subgoals=2)
        a = learn_bnirl(w, d, np.random.default_rng(seed), planner="vi")
        b = learn_bnirl(w, d, np.random.default_rng(seed), planner="rtdp-farfield")
        same += int(np.array_equal(a.subgoal_of_observation, b.subgoal_of_observation))
        assert abs(a.policy_loss - b.policy_loss) <= 0.05
    assert same >= 3


def test_paper_rtdp_learns_what_value_iteration_learns_where_its_sample_set_is_the_grid():
    """A demonstration whose one-step neighbourhood covers the grid: the paper's RTDP is exact."""
    w = GridWorld(10, 8)
    targets = np.array([int(w.state(9, 1)), int(w.state(0, 4)), int(w.state(9, 6))])
    d = demonstrate(w, int(w.state(0, 1)), targets, np.random.default_rng(9))
    covered = set(d.states.tolist()) | set(w.next_state[d.states].ravel().tolist())
    assert len(covered) == w.n_states
    a = learn_bnirl(w, d, np.random.default_rng(3), planner="vi")
    b = learn_bnirl(w, d, np.random.default_rng(3), planner="rtdp")
    assert np.allclose(a.learned_q, b.learned_q, atol=1e-4)
    assert np.array_equal(a.subgoal_of_observation, b.subgoal_of_observation)
    assert a.policy_loss_count == b.policy_loss_count
    assert np.all(b.planner_stats[:, 0] == w.n_states) and np.all(b.planner_stats[:, 1] == 1)


def test_count_form_loss_is_the_fraction_times_the_observations():
    w = GridWorld(30, 30)
    d = random_demonstration(w, np.random.default_rng(8), n_subgoals=2)
    res = learn_bnirl(w, d, np.random.default_rng(1), planner="rtdp")
    assert res.policy_loss_count == policy_mismatches(res.learned_q, d.actions)
    assert res.policy_loss == pytest.approx(res.policy_loss_count / d.n_observations)


def test_bad_arguments():
    w = GridWorld(5, 5)
    d = random_demonstration(w, np.random.default_rng(0))
    with pytest.raises(ValueError):
        learn_bnirl(w, d, np.random.default_rng(0), alpha=0.0)
    with pytest.raises(ValueError):
        learn_bnirl(w, d, np.random.default_rng(0), planner="magic")


@pytest.mark.parametrize("boundary", ["stay-put", "zero-outside"])
def test_paper_rtdp_on_its_own_sample_set_finds_the_demonstrators_target(boundary):
    """With the stay-put boundary BNIRL's subgoal is the true target on these demonstrations; with
    zero outside it moves off it on some (to where the sample set is thick; docs/gridworld.md)."""
    w = GridWorld(100, 80)
    on_target = total = 0
    for seed in range(5):
        d = random_demonstration(w, np.random.default_rng(40 + seed))
        res = learn_bnirl(w, d, np.random.default_rng(seed), planner="rtdp", rtdp=RTDPConfig(boundary=boundary))
        on_target += int(np.sum(res.subgoal_of_observation == d.states[-1]))
        total += d.n_observations
        if boundary == "stay-put":
            assert bnirl_paper_loss(w, d, res.subgoal_of_observation).fraction <= 0.01
    if boundary == "stay-put":
        assert on_target == total
    else:
        assert on_target < 0.9 * total
