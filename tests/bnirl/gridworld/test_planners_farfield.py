"""The open-grid value estimate against exact value iteration."""

from __future__ import annotations

import numpy as np

from bnirl.gridworld.mdp import DISPLACEMENTS, GridWorld
from bnirl.gridworld.planners.farfield import (
    WINDOW_RADIUS,
    _hamiltonian,
    _support,
    build_far_field,
    far_field,
)
from bnirl.gridworld.planners.rewards import subgoal_rewards
from bnirl.gridworld.planners.value_iteration import value_iteration


def _exact_open(n: int, p: float = 0.7, gamma: float = 0.99):
    w = GridWorld(n, n, p_success=p, gamma=gamma)
    c = n // 2
    vi = value_iteration(
        w.next_state, w.outcome_prob, gamma, subgoal_rewards([int(w.state(c, c))], w.n_states), tol=1e-9
    )
    xs = np.arange(n) - c
    x, y = np.meshgrid(xs, xs)
    return vi.values[:, 0].reshape(n, n), x, y


def test_estimate_is_exact_in_the_window_and_within_half_a_percent_to_distance_100():
    ff = far_field(0.7, 0.99)
    v, x, y = _exact_open(241)
    est = ff.value(x, y)
    cheb = np.maximum(np.abs(x), np.abs(y))
    rel = est / v - 1.0
    assert np.max(np.abs(rel[cheb <= WINDOW_RADIUS])) < 1e-8
    assert np.max(np.abs(rel[cheb <= 100])) < 0.005
    axis = (y == 0) & (cheb <= 100)
    assert np.max(np.abs(rel[axis])) < 1e-4


def test_without_noise_phi_is_log_inverse_gamma_times_king_distance():
    ff = far_field(1.0, 0.95)
    dx = np.array([0, 3, 10, 250, -40, 7])
    dy = np.array([0, 1, 10, -3, 39, -700])
    cheb = np.maximum(np.abs(dx), np.abs(dy))
    assert np.allclose(ff.phi(dx, dy), np.log(1 / 0.95) * cheb, rtol=1e-9, atol=1e-9)
    assert np.allclose(ff.value(dx, dy), 0.95**cheb / 0.05, rtol=1e-8)


def test_wall_factor_matches_exact_subgoals_on_walls_and_corners():
    ff = far_field(0.7, 0.99)
    w = GridWorld(60, 50)
    for gx, gy in [(0, 0), (20, 0), (1, 2), (30, 25)]:
        g = int(w.state(gx, gy))
        vi = value_iteration(w.next_state, w.outcome_prob, w.gamma, subgoal_rewards([g], w.n_states), tol=1e-9)
        kappa = float(ff.wall_factors(np.array([g]), w.width, w.height)[0])
        xs, ys = w.coords(np.arange(w.n_states))
        est = kappa * ff.value(xs - gx, ys - gy)
        near = w.chebyshev(np.arange(w.n_states), g) <= 20
        assert np.max(np.abs(est[near] / vi.values[near, 0] - 1)) < 0.01
    assert ff.wall_factor[0, 0] > ff.wall_factor[0, 6] > 1.1
    assert abs(ff.wall_factor[6, 6] - 1.0) < 1e-3


def test_off_axis_estimates_never_exceed_the_axis_by_more_than_the_stated_excess():
    ff = far_field(0.7, 0.99)
    a = np.arange(0, 5000, 3)
    for t in np.linspace(0, 1, 97):
        b = np.floor(t * a).astype(np.int64)
        off = ff.value(a, b)
        axis = ff.value(a, np.zeros_like(a))
        ok = axis > 1e-250
        assert np.all(off[ok] <= axis[ok] * ff.axis_excess)
    assert np.all(np.diff(ff.value(a, np.zeros_like(a))) < 0)  # decreasing along the axis


def test_the_table_built_by_the_compiled_solver_is_bit_identical_to_general_value_iteration():
    fast = far_field(0.7, 0.99)
    reference = build_far_field(0.7, 0.99, value_iteration)
    for name in ("ratio_table", "window", "prefactor", "wall_factor"):
        assert np.array_equal(getattr(fast, name), getattr(reference, name)), name
    assert fast.axis_excess == reference.axis_excess


def test_the_ratio_table_helpers_repeat_the_broadcast_arithmetic_bit_for_bit():
    rng = np.random.default_rng(4)
    k = rng.normal(size=(300, 2))
    # H(k) as the product over the (..., 9, 2) displacement array, summed
    e = np.exp(-(k[:, None, :] * DISPLACEMENTS.astype(np.float64)).sum(-1))
    broadcast_h = 0.99 * ((0.7 - 0.0375) * e.max(-1) + 0.0375 * e.sum(-1))
    assert np.array_equal(_hamiltonian(k, 0.7, 0.0375, 0.99), broadcast_h)
    r = np.linspace(0.0, 1.0, 33)
    out = np.empty(r.size)
    _support(k[:, 0].copy(), k[:, 1].copy(), r, out)
    assert np.array_equal(out, np.max(k[:, 0][None, :] + r[:, None] * k[:, 1][None, :], axis=1))
