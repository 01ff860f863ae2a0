"""The likelihoods' refusals word for word and their boundaries (mutation testing found the substring matches
of test_likelihood.py let changed messages and boundaries through)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from bnirl.likelihood import action_comparison_loglik, q_value_loglik, with_outliers


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: q_value_loglik(np.zeros((2, 3)), np.zeros(3, int), 1.0), "q_obs must be (G, N, A), got shape (2, 3)"),
        (lambda: q_value_loglik(np.zeros((2, 3, 4)), np.zeros(2, int), 1.0), "actions must have shape (3,), got (2,)"),
        (lambda: q_value_loglik(np.zeros((2, 3, 4)), np.full(3, 4), 1.0), "actions must be in [0, 4)"),
        (lambda: q_value_loglik(np.zeros((2, 3, 4)), np.full(3, -1), 1.0), "actions must be in [0, 4)"),
        (lambda: action_comparison_loglik(np.zeros(3), 1.0), "sq_dist must be (N, G), got shape (3,)"),
        (lambda: action_comparison_loglik(np.zeros((2, 2)), 0.0), "alpha must be positive, got 0.0"),
        (lambda: action_comparison_loglik(np.zeros((2, 2)), -1.0), "alpha must be positive, got -1.0"),
    ],
)
def test_each_refusal_says_exactly_what_is_wrong(call, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        call()


def test_the_edge_actions_are_accepted_and_the_result_is_n_by_g():
    q = np.arange(2 * 3 * 4, dtype=float).reshape(2, 3, 4)
    got = q_value_loglik(q, np.array([0, 3, 1]), 0.5)
    assert got.shape == (3, 2) and got.flags.c_contiguous
    row = 0.5 * q[1, 1]  # candidate 1, observation 1, action 3
    assert got[1, 1] == pytest.approx(row[3] - np.log(np.exp(row).sum()), rel=1e-12)


def test_large_q_values_do_not_overflow():
    q = np.array([[[1000.0, 999.0]]])
    got = q_value_loglik(q, np.array([1]), 1.0)
    assert got[0, 0] == pytest.approx(-1.0 - np.log1p(np.exp(-1.0)), rel=1e-12)


def test_action_comparison_writes_into_out_and_scales_by_alpha():
    d2 = np.array([[2.0, 0.5]])
    out = np.empty_like(d2)
    res = action_comparison_loglik(d2, 4.0, out=out)
    assert res is out and out.tolist() == [[-8.0, -2.0]] and d2.tolist() == [[2.0, 0.5]]
    assert action_comparison_loglik(d2, 1e-300).tolist() == [[-2e-300, -5e-301]]  # any positive alpha


@pytest.mark.parametrize("floor", [0.0, -1.0, float("nan")])
def test_the_outlier_floor_must_be_positive(floor: float):
    with pytest.raises(ValueError, match=f"^the outlier floor must be positive, got {floor}$"):
        with_outliers(np.zeros((1, 1)), floor)


def test_the_outlier_floor_adds_its_probability_in_place():
    ll = np.array([[0.0, -3.0], [-50.0, np.log(0.5)]])
    expect = np.log(np.exp(ll) + np.exp(-2.0))
    assert np.allclose(with_outliers(ll, 2.0), expect, rtol=0, atol=1e-12)
    assert with_outliers(ll, 5e-324)[0, 0] == pytest.approx(np.log(2.0))  # the smallest positive floor is kept
    out = with_outliers(ll, 2.0, out=ll)
    assert out is ll and np.allclose(ll, expect, rtol=0, atol=1e-12)
