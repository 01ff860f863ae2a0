"""The 3-D controllers against their definitions: eq. 10 with per-axis saturation (direction kept), the wrapped
yaw rate, the normalised error, the batch back ends, and the model-based LQR on the quad3d model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from groundstation.learning.casadi_batch import PairEvaluator
from groundstation.learning.controller import action_sq_distances, controller_action
from groundstation.learning.controller3d import (
    ActionScales3D,
    Gains3D,
    Lqr3D,
    Lqr3DSettings,
    Proportional3D,
    cruise_ratios,
    lqr3d_gain,
)
from vehicle_sim.model import quad3d as qm

SCALES = ActionScales3D(horizontal_m_s=5.0, up_m_s=2.5, down_m_s=1.5, turn_rad_s=1.5)


def reference_action(s, a, g, gains: Gains3D, scales: ActionScales3D) -> np.ndarray:
    """The module docstring's definition, written out in numpy."""
    if gains.limits == "observed":
        lim_h = max(math.hypot(a[0], a[1]), gains.floor * scales.horizontal_m_s)
        lim_up = max(max(a[2], 0.0), gains.floor * scales.up_m_s)
        lim_dn = max(max(-a[2], 0.0), gains.floor * scales.down_m_s)
        turn = abs(a[3])
    else:
        lim_h, lim_up, lim_dn, turn = scales.horizontal_m_s, scales.up_m_s, scales.down_m_s, scales.turn_rad_s
    d = g[:3] - s[:3]
    scale = min(gains.position_gain_1_s, lim_h / math.hypot(d[0], d[1]), (lim_up if d[2] > 0 else lim_dn) / abs(d[2]))
    dyaw = math.remainder(g[3] - s[3], 2 * math.pi)
    return np.concatenate([d * scale, [min(max(gains.yaw_gain_1_s * dyaw, -turn), turn)]])


def reference_d2(a, a_cl, gains: Gains3D, scales: ActionScales3D) -> float:
    v = max(scales.up_m_s, scales.down_m_s)
    return (
        ((a[0] - a_cl[0]) ** 2 + (a[1] - a_cl[1]) ** 2) / scales.horizontal_m_s**2
        + ((a[2] - a_cl[2]) / v) ** 2
        + gains.yaw_weight * ((a[3] - a_cl[3]) / scales.turn_rad_s) ** 2
    )


@pytest.mark.parametrize("limits", ["observed", "scale"])
def test_proportional_3d_matches_its_definition_on_random_pairs(limits):
    rng = np.random.default_rng(4)
    gains = Gains3D(limits=limits)
    spec = Proportional3D(gains=gains)
    s = np.column_stack([rng.normal(0, 30, (40, 3)), rng.uniform(-4, 4, 40)])
    a = np.column_stack([rng.normal(0, 3, (40, 3)), rng.normal(0, 1, 40)])
    g = np.column_stack([rng.normal(0, 30, (15, 3)), rng.uniform(-4, 4, 15)])
    d2 = action_sq_distances(spec, s, a, g, SCALES)
    for i in range(0, 40, 7):
        for k in range(0, 15, 4):
            a_cl = reference_action(s[i], a[i], g[k], gains, SCALES)
            np.testing.assert_allclose(controller_action(spec, s[i], a[i], g[k], SCALES), a_cl, atol=1e-9)
            assert d2[i, k] == pytest.approx(reference_d2(a[i], a_cl, gains, SCALES), rel=1e-9, abs=1e-12)


def test_saturation_is_per_axis_and_keeps_the_direction():
    spec = Proportional3D(gains=Gains3D(limits="scale"))
    s = np.array([0.0, 0.0, 10.0, 0.0])
    zero = np.zeros(4)
    # far, level: the horizontal limit binds
    v = controller_action(spec, s, zero, np.array([300.0, 400.0, 10.0, 0.0]), SCALES)
    np.testing.assert_allclose(v[:3], [3.0, 4.0, 0.0], atol=1e-12)
    # straight up, far: the climb limit binds (not the horizontal one: that would be a column of subgoals)
    v = controller_action(spec, s, zero, np.array([0.0, 0.0, 60.0, 0.0]), SCALES)
    np.testing.assert_allclose(v[:3], [0.0, 0.0, 2.5], atol=1e-9)
    # a steep descent: the descent limit binds and the horizontal part is scaled with it (a straight leg)
    v = controller_action(spec, s, zero, np.array([30.0, 0.0, -50.0, 0.0]), SCALES)
    np.testing.assert_allclose(v[:3], [30.0 * 1.5 / 60.0, 0.0, -1.5], atol=1e-9)
    # near: proportional, k (g - s)
    v = controller_action(spec, s, zero, np.array([0.5, -0.4, 10.3, 0.0]), SCALES)
    np.testing.assert_allclose(v[:3], 2.0 * np.array([0.5, -0.4, 0.3]), atol=1e-12)
    # the planar learner's rule, for comparison: the norm saturated at the horizontal limit, so a climb is
    # predicted at 5 m/s while the copter climbs at 2.5
    norm = Proportional3D(gains=Gains3D(limits="scale", saturation="norm"))
    v = controller_action(norm, s, zero, np.array([0.0, 0.0, 60.0, 0.0]), SCALES)
    np.testing.assert_allclose(v[:3], [0.0, 0.0, 5.0], atol=1e-9)
    with pytest.raises(ValueError, match="saturation"):
        Gains3D(saturation="box")


def test_yaw_rate_turns_the_short_way_across_plus_minus_pi():
    spec = Proportional3D(gains=Gains3D(limits="scale"))
    s = np.array([0.0, 0.0, 10.0, math.pi - 0.1])
    g = np.array([50.0, 0.0, 10.0, -math.pi + 0.1])  # 0.2 rad away, through pi
    r = controller_action(spec, s, np.zeros(4), g, SCALES)[3]
    assert r == pytest.approx(0.2, abs=1e-12)  # yaw gain 1/s, turning toward +pi
    s[3] += 4 * math.pi  # an unwrapped yaw is the same heading
    assert controller_action(spec, s, np.zeros(4), g, SCALES)[3] == pytest.approx(0.2, abs=1e-9)


def test_observed_limits_compare_direction_only_far_from_the_subgoal():
    spec = Proportional3D()  # observed limits
    s = np.array([0.0, 0.0, 20.0, 0.0])
    g = np.array([200.0, 0.0, 20.0, 0.0])
    for speed in (1.5, 3.0, 7.0):  # any cruise speed toward the subgoal is explained exactly
        a = np.array([speed, 0.0, 0.0, 0.0])
        assert action_sq_distances(spec, s[None], a[None], g[None], SCALES)[0, 0] == pytest.approx(0.0, abs=1e-18)
    # hovering far from a subgoal is unlikely under it: the floor (a quarter of the scale) points at it
    d2 = action_sq_distances(spec, s[None], np.zeros((1, 4)), g[None], SCALES)[0, 0]
    assert d2 == pytest.approx(0.25**2, rel=1e-9)


def test_compiled_and_vm_back_ends_agree():
    rng = np.random.default_rng(5)
    fn = Proportional3D().functions()[1]
    compiled, vm = PairEvaluator(fn, backend="compiled"), PairEvaluator(fn, backend="vm")
    assert compiled.dims == (4, 4, 4)
    s, a, g = rng.normal(0, 20, (30, 4)), rng.normal(0, 3, (30, 4)), rng.normal(0, 20, (9, 4))
    p = Proportional3D().parameters(SCALES)
    np.testing.assert_allclose(compiled(s, a, g, p), vm(s, a, g, p), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match=r"expected s \(N,4\)"):
        compiled(s[:, :3], a, g, p)


def test_scales_are_quantiles_of_the_samples_moving_that_way():
    horizontal = np.concatenate([np.zeros(50), np.linspace(1, 5, 50)])
    vel = np.column_stack([horizontal, 0 * horizontal, np.linspace(-1.5, 2.5, 100), np.zeros(100)])
    scales = ActionScales3D.from_velocities(vel)
    assert scales.horizontal_m_s == pytest.approx(np.quantile(np.linspace(1, 5, 50), 0.9))
    up = vel[:, 2][vel[:, 2] > 0.5]
    assert scales.up_m_s == pytest.approx(np.quantile(up, 0.95))
    assert scales.turn_rad_s == 0.3  # never turns: the floor


def test_lqr_gain_stabilises_the_tangent_linearisation():
    settings = Lqr3DSettings()
    gain = lqr3d_gain(settings, qm.DEFAULT_PARAMS)
    a, b = qm.tangent_linearization(qm.hover_state(), qm.hover_input())
    eig = scipy.linalg.eigvals(a - b @ gain)
    assert np.all(eig.real < -1e-3)
    m_h, m_v = cruise_ratios(gain, settings, qm.DEFAULT_PARAMS)
    assert m_h > 0 and m_v > 0


def test_lqr_controller_holds_at_its_goal_and_flies_toward_a_far_one_at_the_limit():
    spec = Lqr3D(gains=Gains3D(limits="scale"), lqr=Lqr3DSettings(horizon_s=6.0))
    s = np.array([10.0, -5.0, 20.0, 0.7])
    still = controller_action(spec, s, np.zeros(4), s.copy(), SCALES)
    np.testing.assert_allclose(still, 0.0, atol=1e-9)
    # after a long horizon toward a far goal the model cruises at the horizontal limit, pointing at the goal
    far = np.array([10.0 + 600.0, -5.0 + 800.0, 20.0, 0.7])
    v = controller_action(spec, s, np.zeros(4), far, SCALES)
    assert np.hypot(v[0], v[1]) == pytest.approx(SCALES.horizontal_m_s, rel=0.05)
    assert math.atan2(v[1], v[0]) == pytest.approx(math.atan2(800.0, 600.0), abs=0.02)
    assert abs(v[2]) < 0.2
    # climbing to a goal high above: the climb limit
    up = controller_action(spec, s, np.zeros(4), s + np.array([0.0, 0.0, 200.0, 0.0]), SCALES)
    assert up[2] == pytest.approx(SCALES.up_m_s, rel=0.05) and np.hypot(up[0], up[1]) < 0.1


def test_lqr_controller_batches_like_the_proportional_one():
    rng = np.random.default_rng(6)
    spec = Lqr3D()
    s = np.column_stack([rng.normal(0, 30, (6, 3)), rng.uniform(-3, 3, 6)])
    a = np.column_stack([rng.normal(0, 2, (6, 3)), rng.normal(0, 0.5, 6)])
    g = np.column_stack([rng.normal(0, 30, (4, 3)), rng.uniform(-3, 3, 4)])
    d2 = action_sq_distances(spec, s, a, g, SCALES)
    p = spec.parameters(SCALES)
    for i in range(6):
        for k in range(4):
            a_cl = controller_action(spec, s[i], a[i], g[k], SCALES)
            assert d2[i, k] == pytest.approx(reference_d2(a[i], a_cl, spec.gains, SCALES), rel=1e-9)
    assert p.shape == (11,)


def test_the_horizontal_and_heading_errors_fade_where_the_subgoal_is_reached():
    """Within about ``arrival_m`` of a subgoal its horizontal and yaw-rate errors are scaled by d^2 / (d^2 + r^2):
    a vehicle turning away at cruise speed there has arrived; its climb still has to head for the height."""
    r = 9.0
    faded, plain = Proportional3D(gains=Gains3D(arrival_m=r)), Proportional3D()
    g = np.array([10.0, 0.0, 20.0, 0.0])
    for dist in (1.0, 4.0, 9.0, 30.0):
        s = np.array([10.0 - dist, 0.0, 20.0, 0.0])
        sideways = np.array([[0.0, 5.0, 0.0, 0.5]])  # cutting the corner, turning
        climbing = np.array([[0.0, 0.0, 2.0, 0.0]])  # no horizontal error left to fade
        factor = dist**2 / (dist**2 + r**2)
        d_faded = action_sq_distances(faded, s[None], sideways, g[None], SCALES)[0, 0]
        d_plain = action_sq_distances(plain, s[None], sideways, g[None], SCALES)[0, 0]
        assert d_faded == pytest.approx(factor * d_plain, rel=1e-9)
        c_faded = action_sq_distances(faded, s[None], climbing, g[None], SCALES)[0, 0]
        c_plain = action_sq_distances(plain, s[None], climbing, g[None], SCALES)[0, 0]
        horizontal_part = action_sq_distances(plain, s[None], np.zeros((1, 4)), g[None], SCALES)[0, 0]
        assert c_faded == pytest.approx(c_plain - (1 - factor) * horizontal_part, rel=1e-9, abs=1e-12)
