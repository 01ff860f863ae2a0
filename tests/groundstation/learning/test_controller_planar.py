"""Closed-loop controllers against their definitions, and the two evaluation back ends agree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.frames import PLANAR
from groundstation.learning.controller import action_sq_distances, controller_action, controller_for
from groundstation.learning.controller_planar import (
    DIRECTION_SOFTENING_M,
    ActionScales,
    ErrorWeights,
    LqrSettings,
    PlanarLqr,
    PlanarProportional,
    lqr_gain,
)
from vehicle_sim.model import planar as vm

SCALES = ActionScales(speed_m_s=0.8, turn_rad_s=2.0)
pose = st.tuples(st.floats(-3, 3), st.floats(0, 4), st.floats(-7, 7)).map(np.array)


def eq10(s, g, k_pos=4.0, k_roll=3.0, speed=SCALES.speed_m_s, turn=SCALES.turn_rad_s):
    """ICRA 2013 eq. 10 with norm saturation, written independently in numpy."""
    d = g[:2] - s[:2]
    dist = np.linalg.norm(d)
    v = d * k_pos if dist * k_pos <= speed else d / dist * speed
    e = (g[2] - s[2] + math.pi) % (2 * math.pi) - math.pi
    return np.array([v[0], v[1], np.clip(k_roll * e, -turn, turn)])


@settings(max_examples=60, deadline=None)
@given(s=pose, g=pose)
def test_proportional_controller_is_eq10(s, g):
    got = controller_action(PlanarProportional(), s, np.zeros(3), g, SCALES)
    np.testing.assert_allclose(got, eq10(s, g), atol=1e-9)


def test_roll_error_is_wrapped():
    s = np.array([0.0, 1.0, -math.pi + 0.01])
    g = np.array([0.0, 1.0, math.pi])
    omega = controller_action(PlanarProportional(), s, np.zeros(3), g, SCALES)[2]
    assert omega == pytest.approx(3.0 * -0.01, abs=1e-9)


def test_far_subgoal_is_saturated_not_dominant():
    near = controller_action(PlanarProportional(), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0]), SCALES)
    far = controller_action(PlanarProportional(), np.zeros(3), np.zeros(3), np.array([100.0, 0, 0]), SCALES)
    np.testing.assert_allclose(near, far)
    assert np.hypot(far[0], far[1]) == pytest.approx(SCALES.speed_m_s)


@pytest.mark.parametrize("name", ["proportional", "lqr"])
def test_compiled_and_vm_back_ends_agree(name):
    rng = np.random.default_rng(0)
    s = rng.uniform([-1, 0, -4], [1, 3, 4], size=(37, 3))
    a = rng.normal(size=(37, 3))
    g = rng.uniform([-1, 0, -4], [1, 3, 4], size=(11, 3))
    spec = controller_for(PLANAR, name)
    compiled = action_sq_distances(spec, s, a, g, SCALES, backend="compiled")
    vm_out = action_sq_distances(spec, s, a, g, SCALES, backend="vm")
    np.testing.assert_allclose(compiled, vm_out, rtol=1e-12, atol=1e-12)
    # and each entry is the weighted, normalised squared action error of the single-pair action
    for i, k in [(0, 0), (5, 3), (36, 10)]:
        a_cl = controller_action(spec, s[i], a[i], g[k], SCALES)
        assert compiled[i, k] == pytest.approx(weighted_error(s[i], a[i], g[k], a_cl, spec.weights), rel=1e-10)


def weighted_error(s, a, g, a_cl, w: ErrorWeights) -> float:
    """The controller module's error, written out: translation split along/across the direction to the
    subgoal (softened within a centimetre of it), roll separately."""
    d = g[:2] - s[:2]
    u = d / math.sqrt(d @ d + DIRECTION_SOFTENING_M**2)
    e = (a[:2] - a_cl[:2]) / SCALES.speed_m_s
    along = e @ u
    across = e - along * u
    return float(along**2 + w.cross_track * across @ across + w.roll * ((a[2] - a_cl[2]) / SCALES.turn_rad_s) ** 2)


def test_an_error_across_the_direction_to_the_subgoal_costs_the_cross_track_weight_more():
    spec = PlanarProportional()
    s = np.array([0.0, 1.0, 0.0])
    g = np.array([0.0, 3.0, 0.0])  # straight up, far: a_CL = (0, speed, 0)
    a_cl = controller_action(spec, s, np.zeros(3), g, SCALES)
    along = a_cl + np.array([0.0, 0.2, 0.0])
    across = a_cl + np.array([0.2, 0.0, 0.0])
    roll = a_cl + np.array([0.0, 0.0, 0.2])
    d = action_sq_distances(spec, np.array([s, s, s]), np.array([along, across, roll]), g[None, :], SCALES)[:, 0]
    assert d[0] == pytest.approx((0.2 / SCALES.speed_m_s) ** 2, rel=1e-4)  # 2 m away: softening ~1e-5
    assert d[1] == pytest.approx(spec.weights.cross_track * d[0], rel=1e-4)
    assert d[2] == pytest.approx(spec.weights.roll * (0.2 / SCALES.turn_rad_s) ** 2, rel=1e-6)


def test_lqr_gain_solves_the_riccati_equation_of_the_linearisation():
    settings_ = LqrSettings()
    k = lqr_gain(False, settings_, vm.DEFAULT_PARAMS)
    x_eq = vm.hover_state(0, 0, p=vm.DEFAULT_PARAMS)
    a_mat, b_mat = vm.linearize(x_eq, x_eq[6:8], vm.DEFAULT_PARAMS)
    assert np.all(np.linalg.eigvals(a_mat - b_mat @ k).real < 0)


def test_lqr_action_is_a_rollout_of_the_model():
    """Re-simulate the LQR definition with the numeric model function and an explicit RK4."""
    st_ = LqrSettings()
    p = vm.DEFAULT_PARAMS
    f = vm.dynamics_function(p)
    k = lqr_gain(False, st_, p)
    s = np.array([0.2, 1.1, 0.1])
    v = np.array([0.3, -0.1, 0.2])
    g = np.array([0.9, 1.5, 0.0])
    hover = p.hover_thrust_n / 2
    carrot = SCALES.speed_m_s * abs(k[0, 3] / k[0, 0])
    x = np.array([*s, *v, hover, hover])
    n = round(st_.horizon_s / st_.step_s)
    dt = st_.horizon_s / n
    for _ in range(n):
        e_pos = x[:2] - g[:2]
        e_pos = e_pos * min(1.0, carrot / np.linalg.norm(e_pos))
        err = np.array(
            [*e_pos, (x[2] + math.pi) % (2 * math.pi) - math.pi, x[3], x[4], x[5], x[6] - hover, x[7] - hover]
        )
        u = np.array([hover, hover]) - k @ err
        k1 = np.asarray(f(x, u)).ravel()
        k2 = np.asarray(f(x + dt / 2 * k1, u)).ravel()
        k3 = np.asarray(f(x + dt / 2 * k2, u)).ravel()
        k4 = np.asarray(f(x + dt * k3, u)).ravel()
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    got = controller_action(PlanarLqr(), s, v, g, SCALES)
    np.testing.assert_allclose(got[:2], x[3:5], rtol=1e-9, atol=1e-12)
    assert got[2] == pytest.approx(eq10(s, g)[2])


def test_lqr_holds_still_at_its_subgoal_upright_and_inverted():
    for theta in (0.0, math.pi):
        s = np.array([0.5, 2.0, theta])
        got = controller_action(PlanarLqr(), s, np.zeros(3), s, SCALES)
        np.testing.assert_allclose(got, 0.0, atol=1e-9)


def test_unknown_controller_is_refused():
    with pytest.raises(ValueError, match="unknown controller"):
        controller_for(PLANAR, "pid")


def test_scales_are_floored_quantiles():
    vel = np.zeros((100, 3))
    vel[:, 0] = np.linspace(0, 2, 100)
    sc = ActionScales.from_velocities(vel)
    assert sc.speed_m_s == pytest.approx(np.quantile(vel[:, 0], 0.9))
    assert sc.turn_rad_s == 0.5
    assert ActionScales.from_velocities(np.zeros((5, 3))).speed_m_s == 0.1
