"""The paper's loss from exact Q*, subgoal agreement, and the per-run records that carry them."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.abbeel import learn_abbeel
from bnirl.gridworld.agreement import annotate
from bnirl.gridworld.cells import rle_decode, rle_encode
from bnirl.gridworld.demos import demonstrate, random_demonstration
from bnirl.gridworld.evaluation import (
    SubgoalQCache,
    bnirl_paper_loss,
    linear_paper_loss,
    target_agreement,
    true_subgoals,
)
from bnirl.gridworld.learn import learn_bnirl
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import policy_mismatches
from bnirl.gridworld.planners.rewards import subgoal_rewards
from bnirl.gridworld.planners.value_iteration import q_values, value_iteration


def test_with_value_iteration_the_paper_loss_is_the_learners_own():
    """BNIRL-VI's planner Q is exact Q*, so scoring its subgoals with exact Q* changes nothing."""
    w = GridWorld(18, 15)
    d = random_demonstration(w, np.random.default_rng(5), n_subgoals=2)
    res = learn_bnirl(w, d, np.random.default_rng(6), planner="vi")
    cache = SubgoalQCache()
    paper = bnirl_paper_loss(w, d, res.subgoal_of_observation, cache=cache)
    assert paper.count == res.policy_loss_count
    assert paper.fraction == pytest.approx(res.policy_loss)
    assert paper.solves == np.unique(res.subgoal_of_observation).size
    again = bnirl_paper_loss(w, d, res.subgoal_of_observation, cache=cache)
    assert again.solves == 0 and again.count == paper.count  # cached per process


def test_paper_loss_scores_each_observation_with_its_own_subgoal():
    w = GridWorld(20, 12)
    d = random_demonstration(w, np.random.default_rng(1))
    goals = np.where(np.arange(d.n_observations) < d.n_observations // 2, d.states[-1], d.states[0])
    rewards = subgoal_rewards(np.unique(goals), w.n_states)
    vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, rewards, tol=1e-9)
    q = q_values(w.next_state, w.outcome_prob, w.gamma, rewards, vi.values, d.observed_states)
    col = np.searchsorted(np.unique(goals), goals)
    expect = policy_mismatches(q[col, np.arange(d.n_observations)], d.actions)
    assert bnirl_paper_loss(w, d, goals, cache=SubgoalQCache()).count == expect
    # the demonstrator heads for its target: the true subgoals lose nothing
    assert bnirl_paper_loss(w, d, true_subgoals(d), cache=SubgoalQCache()).count == 0
    with pytest.raises(ValueError, match="shape"):
        bnirl_paper_loss(w, d, goals[:-1])


def test_abbeel_with_value_iteration_is_scored_by_its_own_exact_q():
    w = GridWorld(16, 16)
    d = random_demonstration(w, np.random.default_rng(3))
    ab = learn_abbeel(w, d, planner="vi", max_iter=6)
    paper = linear_paper_loss(w, d, ab.features, ab.output_weights)
    assert paper.count == ab.policy_loss_count
    assert ab.output_subgoal == ab.features[np.argmax(ab.weights[ab.output_component - 1])]


def test_target_agreement_counts_observations_on_the_true_target():
    w = GridWorld(10, 10)
    start, target = int(w.state(1, 1)), int(w.state(7, 4))
    d = demonstrate(w, start, np.array([target]), np.random.default_rng(0))
    sub = np.full(d.n_observations, target)
    sub[:3] = int(w.state(7, 6))  # two king moves off
    frac, dist = target_agreement(w, d, sub)
    assert frac == pytest.approx(1 - 3 / d.n_observations)
    assert dist == pytest.approx(2 * 3 / d.n_observations)


def test_subgoals_round_trip_as_runs():
    x = np.array([5, 5, 5, 9, 9, 5, 2])
    assert rle_encode(x) == [[5, 3], [9, 2], [5, 1], [2, 1]]
    assert np.array_equal(rle_decode(rle_encode(x)), x)
    assert rle_encode(np.empty(0)) == [] and rle_decode([]).size == 0


def _result(method: str, first: int, runs: list[list[int]]) -> dict:
    return {
        "method": method,
        "states": 100,
        "first_repeat": first,
        "repeats": len(runs),
        "per_run": {"subgoals_rle": [rle_encode(np.array(r)) for r in runs], "subgoals_sha1": [str(r) for r in runs]},
    }


def test_agreement_pairs_runs_by_demonstration_across_results():
    vi = _result("bnirl-vi", 0, [[1, 1, 2, 2], [3, 3, 3], [4, 4]])
    rtdp = _result("bnirl-rtdp", 1, [[3, 3, 7], [4, 4], [9]])  # demonstrations 1-3
    par = _result("bnirl-rtdp-parallel", 2, [[4, 4], [9]])
    results = [vi, rtdp, par]
    annotate(results)
    assert rtdp["vi_agreement_compared"] == 2  # demonstrations 1 and 2 in both
    assert rtdp["vi_agreement"] == pytest.approx((2 / 3 + 1.0) / 2)
    assert rtdp["vi_agreement_min"] == pytest.approx(2 / 3)
    assert "vi_agreement" not in vi
    assert par["identical_to_serial"] is True and par["identical_compared"] == 2
    par["per_run"]["subgoals_sha1"][0] = "other"
    annotate(results)
    assert par["identical_to_serial"] is False


def test_loss_difference_to_vi_is_paired_by_demonstration():
    vi = _result("bnirl-vi", 0, [[1], [2], [3]])
    rtdp = _result("bnirl-rtdp", 1, [[2], [3], [4]])  # demonstrations 1-3
    vi["per_run"]["policy_loss"] = [0.5, 0.0, 0.1]
    rtdp["per_run"]["policy_loss"] = [0.02, 0.1, 0.9]
    annotate([vi, rtdp])
    assert rtdp["loss_minus_vi_compared"] == 2
    assert rtdp["loss_minus_vi"] == pytest.approx((0.02 - 0.0 + 0.1 - 0.1) / 2)
    assert rtdp["loss_minus_vi_max"] == pytest.approx(0.02)
    assert "loss_minus_vi" not in vi
