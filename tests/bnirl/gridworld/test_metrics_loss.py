"""The 0-1 policy loss by its definition, including its tie handling."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.metrics import greedy_sets, policy_loss, policy_matches, policy_mismatches


def test_loss_counts_demonstrated_actions_outside_the_greedy_set():
    q = np.array(
        [
            [1.0, 2.0, 0.0],  # best is 1
            [5.0, 1.0, 4.999],  # 0 and 2 tie within 1 % of the range (4)
            [0.0, 0.0, 3.0],
        ]
    )
    actions = np.array([1, 2, 0])
    assert policy_matches(q, actions).tolist() == [True, True, False]
    assert policy_loss(q, actions) == pytest.approx(1 / 3)


def test_count_form_on_a_hand_checked_demonstration():
    """Five observations, checked by hand: mismatches at 1 (worse action) and 3 (flat Q, not action 0)."""
    q = np.array(
        [
            [0.0, 3.0, 1.0],  # a=1 best: match
            [2.0, 1.0, 0.0],  # a=2, best 0 with range 2: mismatch
            [1.0, 1.0, 0.0],  # a=0 ties exactly with 1: match
            [4.0, 4.0, 4.0],  # flat: the learned policy is action 0, a=2: mismatch
            [0.0, 10.0, 9.95],  # a=2 within 1 % of the range (10): match
        ]
    )
    actions = np.array([1, 2, 0, 2, 2])
    assert policy_mismatches(q, actions) == 2
    assert policy_loss(q, actions) == pytest.approx(2 / 5)
    assert policy_mismatches(q, actions, tie_tol=0.0) == 3  # the last one no longer ties


def test_tie_tolerance_is_a_fraction_of_the_range():
    q = np.array([[10.0, 9.95, 0.0]])  # 9.95 is 0.5 % of the range below the best
    assert policy_matches(q, np.array([1]), tie_tol=0.01)[0]
    assert not policy_matches(q, np.array([1]), tie_tol=0.001)[0]
    assert not policy_matches(q, np.array([1]), tie_tol=0.0)[0]


def test_flat_q_is_not_a_free_match():
    q = np.full((2, 9), 3.0)
    sets = greedy_sets(q)
    assert sets.sum(axis=1).tolist() == [1, 1] and sets[:, 0].all()
    assert policy_loss(q, np.array([0, 5])) == pytest.approx(0.5)


def test_bad_inputs():
    with pytest.raises(ValueError):
        policy_loss(np.zeros(3), np.array([0]))
    with pytest.raises(ValueError):
        policy_loss(np.zeros((2, 3)), np.array([0, 3]))
    with pytest.raises(ValueError):
        greedy_sets(np.zeros((2, 3)), tie_tol=1.0)
