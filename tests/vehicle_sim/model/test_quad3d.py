"""The 3-D quadrotor model against its definition: equilibria, Jacobians by finite differences, closed forms at
hover, conservation laws of the free rigid body, the mixer and the attitude conventions."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from vehicle_sim.model import quad3d as m
from vehicle_sim.model.rotation import euler_from_quaternion, quaternion_from_euler

P = m.DEFAULT_PARAMS


def f(x: np.ndarray, u: np.ndarray, p: m.Quad3DParams = P) -> np.ndarray:
    return np.asarray(m.dynamics_function(p)(x, u)).ravel()


def random_state(rng: np.random.Generator) -> np.ndarray:
    x = np.zeros(m.N_STATE)
    x[m.POS] = rng.normal(0, 10, 3)
    x[m.VEL] = rng.normal(0, 3, 3)
    x[m.QUAT] = quaternion_from_euler(*rng.uniform(-0.6, 0.6, 2), rng.uniform(-math.pi, math.pi))
    x[m.RATES] = rng.normal(0, 1, 3)
    x[m.THRUSTS] = rng.uniform(1.0, 5.0, 4)
    return x


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, math.pi])
def test_hover_is_an_equilibrium_at_any_position_and_heading(yaw):
    x = m.hover_state(12.0, -7.0, 30.0, yaw)
    np.testing.assert_allclose(f(x, m.hover_input()), 0.0, atol=1e-12)
    # the hover thrust is the weight, shared equally by this symmetric layout
    np.testing.assert_allclose(m.hover_input().sum(), P.mass_kg * P.gravity_m_s2, rtol=1e-12)
    np.testing.assert_allclose(m.hover_input(), P.mass_kg * P.gravity_m_s2 / 4, rtol=1e-12)


def test_full_jacobians_match_central_finite_differences():
    rng = np.random.default_rng(1)
    for _ in range(3):
        x = random_state(rng)
        u = rng.uniform(1.0, 5.0, 4)
        a, b = m.linearize(x, u)
        h = 1e-6
        a_fd = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(m.N_STATE)])
        b_fd = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(m.N_INPUT)])
        np.testing.assert_allclose(a, a_fd, atol=1e-6)
        np.testing.assert_allclose(b, b_fd, atol=1e-6)


def _tangent_rate(x_eq: np.ndarray, delta: np.ndarray, u: np.ndarray) -> np.ndarray:
    """delta' by a finite difference in time of the chart along the flow from retract(x_eq, delta)."""
    ds = ca.SX.sym("d", m.N_TANGENT)
    xs = ca.SX.sym("x", m.N_STATE)
    retract = ca.Function("r", [ds], [m.retract_expr(ca.DM(x_eq), ds)])
    chart = ca.Function("c", [xs], [m.tangent_error_expr(xs, ca.DM(x_eq))])
    x = np.asarray(retract(delta)).ravel()
    h = 1e-6
    xdot = f(x, u)
    return (np.asarray(chart(x + h * xdot)).ravel() - np.asarray(chart(x - h * xdot)).ravel()) / (2 * h)


@pytest.mark.parametrize("yaw", [0.0, 1.1])
def test_tangent_linearization_matches_finite_differences_and_hover_closed_forms(yaw):
    x_eq, u_eq = m.hover_state(3.0, 4.0, 20.0, yaw), m.hover_input()
    a, b = m.tangent_linearization(x_eq, u_eq)
    h = 1e-4
    a_fd = np.column_stack(
        [(_tangent_rate(x_eq, h * e, u_eq) - _tangent_rate(x_eq, -h * e, u_eq)) / (2 * h) for e in np.eye(16)]
    )
    np.testing.assert_allclose(a, a_fd, atol=2e-5)
    g, mass = P.gravity_m_s2, P.mass_kg
    # position' = velocity; attitude error' = body rates at hover
    np.testing.assert_allclose(a[m.T_POS, m.T_VEL], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(a[m.T_ATT, m.T_RATES], np.eye(3), atol=1e-12)
    # a small roll tilts the thrust toward the body's right (-sin, cos) in (north, east), a small pitch (nose up)
    # toward its back (-cos, -sin): both by g
    c, s = math.cos(yaw), math.sin(yaw)
    expected = np.array([[-g * s, -g * c, 0.0], [g * c, -g * s, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(a[m.T_VEL, m.T_ATT], expected, atol=1e-9)
    np.testing.assert_allclose(a[m.T_VEL, m.T_VEL], -P.drag_n_s_m / mass * np.eye(3), atol=1e-12)
    np.testing.assert_allclose(a[5, m.T_THRUSTS], np.full(4, 1.0 / mass), atol=1e-12)
    torque_rows = m.mixer_matrix()[1:4] / np.array(P.inertia_kg_m2)[:, None]
    np.testing.assert_allclose(a[m.T_RATES, m.T_THRUSTS], torque_rows, atol=1e-12)
    np.testing.assert_allclose(a[m.T_THRUSTS, m.T_THRUSTS], -np.eye(4) / P.motor_tau_s, atol=1e-12)
    np.testing.assert_allclose(b[m.T_THRUSTS], np.eye(4) / P.motor_tau_s, atol=1e-12)
    np.testing.assert_allclose(b[:12], 0.0, atol=1e-12)


def test_retract_inverts_the_tangent_error():
    rng = np.random.default_rng(2)
    ds = ca.SX.sym("d", m.N_TANGENT)
    x_ref = random_state(rng)
    there = ca.Function("r", [ds], [m.tangent_error_expr(m.retract_expr(ca.DM(x_ref), ds), ca.DM(x_ref))])
    for _ in range(5):
        delta = rng.normal(0, 0.5, m.N_TANGENT)
        np.testing.assert_allclose(np.asarray(there(delta)).ravel(), delta, atol=1e-12)


def test_free_rigid_body_conserves_energy_and_angular_momentum():
    p = dataclasses.replace(P, rot_drag_n_m_s=0.0, drag_n_s_m=0.0)
    x = m.hover_state(0, 0, 100.0, 0.3, p)
    x[m.RATES] = [2.0, -1.0, 3.0]  # tumbling about all three axes
    x[m.THRUSTS] = 0.0
    u = np.zeros(4)
    step = m.step_function(0.001, p)
    inertia = np.array(p.inertia_kg_m2)

    def invariants(state):
        w = state[m.RATES]
        return 0.5 * np.sum(inertia * w * w), np.linalg.norm(inertia * w)

    e0, h0 = invariants(x)
    for _ in range(2000):
        x = np.asarray(step(x, u)).ravel()
    e1, h1 = invariants(x)
    assert e1 == pytest.approx(e0, rel=1e-8)
    assert h1 == pytest.approx(h0, rel=1e-8)
    assert np.linalg.norm(x[m.QUAT]) == pytest.approx(1.0, abs=1e-12)
    # no thrust, no drag: free fall for 2 s from rest
    assert x[5] == pytest.approx(-p.gravity_m_s2 * 2.0, rel=1e-9)
    assert x[2] == pytest.approx(100.0 - 0.5 * p.gravity_m_s2 * 4.0, rel=1e-9)


def test_motor_lag_is_first_order():
    x = m.hover_state()
    x[m.THRUSTS] = 0.0
    cmd = np.array([1.0, 2.0, 3.0, 4.0])
    step = m.step_function(P.motor_tau_s / 200.0)
    for _ in range(200):
        x = np.asarray(step(x, cmd)).ravel()
    np.testing.assert_allclose(x[m.THRUSTS], cmd * (1 - math.exp(-1.0)), rtol=1e-8)
    # commands are clipped to the rotor's range
    xdot = f(m.hover_state(), np.array([-5.0, 100.0, 0.0, 0.0]))
    np.testing.assert_allclose(
        xdot[m.THRUSTS][:2], (np.array([0.0, P.thrust_max_n]) - m.hover_input()[:2]) / P.motor_tau_s
    )


def test_mixer_moves_the_body_the_way_the_autopilots_define():
    base = m.hover_input()
    for axis, sign_wanted in ((0, 1), (1, 1), (2, 1)):
        torque = np.zeros(3)
        torque[axis] = 0.1
        t = m.thrusts_for_wrench(P.hover_thrust_n, torque)
        np.testing.assert_allclose(m.mixer_matrix() @ t, np.concatenate([[P.hover_thrust_n], torque]), atol=1e-12)
        x = m.hover_state()
        x[m.THRUSTS] = t
        omega_dot = f(x, t)[m.RATES]
        assert np.sign(omega_dot[axis]) == sign_wanted and abs(omega_dot[axis]) > 1.0
    # roll right (positive roll in FRD) takes more thrust on the left rotors (3 front left, 2 back left)
    t = m.thrusts_for_wrench(P.hover_thrust_n, np.array([0.1, 0, 0]))
    assert t[2] > base[2] and t[1] > base[1] and t[0] < base[0] and t[3] < base[3]
    # yaw right (nose toward east) takes more thrust on the counter-clockwise rotors 1 and 2
    t = m.thrusts_for_wrench(P.hover_thrust_n, np.array([0, 0, 0.1]))
    assert t[0] > base[0] and t[1] > base[1] and t[2] < base[2]


def test_attitude_conventions_round_trip_and_point_the_right_way():
    rng = np.random.default_rng(3)
    rpy = np.column_stack([rng.uniform(-1.5, 1.5, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(-3.1, 3.1, 50)])
    q = quaternion_from_euler(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    back = np.column_stack(euler_from_quaternion(q))
    np.testing.assert_allclose(back, rpy, atol=1e-9)
    # facing east (yaw +90 deg) and pitched nose-down, the hover thrust accelerates the vehicle east
    x = m.hover_state(yaw_rad=math.pi / 2)
    x[m.QUAT] = quaternion_from_euler(0.0, -0.2, math.pi / 2)
    acc = f(x, m.hover_input())[m.VEL]
    assert acc[1] > 1.0 and abs(acc[0]) < 1e-9
