"""Likelihood matrices against their definitions (eqs. 8 and 9)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bnirl.likelihood import action_comparison_loglik, q_value_loglik


@settings(max_examples=50, deadline=None)
@given(
    q=arrays(np.float64, (3, 4, 5), elements=st.floats(-50, 50)),
    alpha=st.floats(0.01, 20),
)
def test_q_likelihood_is_a_softmax_over_actions(q, alpha):
    n, a = q.shape[1], q.shape[2]
    total = np.zeros((n, q.shape[0]))
    for act in range(a):
        total += np.exp(q_value_loglik(q, np.full(n, act), alpha))
    np.testing.assert_allclose(total, 1.0, rtol=1e-9)


def test_q_likelihood_values_by_hand():
    q = np.array([[[1.0, 0.0]], [[0.0, 2.0]]])  # G=2, N=1, A=2
    got = q_value_loglik(q, np.array([0]), alpha=2.0)
    expected = [2.0 - np.log(np.exp(2.0) + 1.0), 0.0 - np.log(1.0 + np.exp(4.0))]
    np.testing.assert_allclose(got, [expected], rtol=1e-12)


def test_action_comparison_is_minus_alpha_times_distance():
    d2 = np.array([[0.0, 1.0], [4.0, 0.25]])
    np.testing.assert_allclose(action_comparison_loglik(d2, 3.0), -3.0 * d2)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: q_value_loglik(np.zeros((2, 3)), np.zeros(3, int), 1.0), "G, N, A"),
        (lambda: q_value_loglik(np.zeros((2, 3, 4)), np.zeros(2, int), 1.0), "actions"),
        (lambda: q_value_loglik(np.zeros((2, 3, 4)), np.full(3, 4), 1.0), r"\[0, 4\)"),
        (lambda: action_comparison_loglik(np.zeros(3), 1.0), "N, G"),
        (lambda: action_comparison_loglik(np.zeros((2, 2)), 0.0), "alpha"),
    ],
)
def test_bad_shapes_are_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call()
