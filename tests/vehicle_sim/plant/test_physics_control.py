"""Physics and inner-loop math against definitions and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle_sim.autopilot.guidance import ATT, POS, Goal, Guidance
from vehicle_sim.model.planar import DEFAULT_PARAMS as P
from vehicle_sim.model.planar import hover_state
from vehicle_sim.plant.control import SP, closed_loop_block_function, control_function, default_setpoint, step_function
from vehicle_sim.plant.physics import Plant

DT = 1.0 / 400


def setpoint(y, z, **kw):
    c = default_setpoint(y, z)
    c[SP["enable"]] = 1.0
    for k, v in kw.items():
        c[SP[k]] = v
    return c


@pytest.mark.parametrize("inverted", [False, True])
def test_hover_is_a_fixed_point_of_the_closed_loop(inverted):
    x0 = hover_state(0.3, 1.5, inverted=inverted)
    c = setpoint(0.3, 1.5, theta_ref_rad=math.pi if inverted else 0.0)
    x1 = np.asarray(closed_loop_block_function(DT, 8)(x0, c)[0]).ravel()
    np.testing.assert_allclose(x1, x0, atol=1e-9)


def test_free_fall_matches_the_linear_drag_closed_form():
    # Rotors disabled, thrust states zero: z'' = -g - (c/m) z'; exact solution below.
    z0 = 50.0
    x = np.zeros(8)
    x[1] = z0
    c = default_setpoint(0.0, z0)  # enable = 0
    f = step_function(DT)
    n = 400
    for _ in range(n):
        x = np.asarray(f(x, c)).ravel()
    t = n * DT
    k = P.drag_n_s_m / P.mass_kg
    vt = P.gravity_m_s2 / k
    z_exact = z0 - vt * (t - (1.0 - math.exp(-k * t)) / k)
    vz_exact = -vt * (1.0 - math.exp(-k * t))
    assert x[1] == pytest.approx(z_exact, abs=1e-8)
    assert x[4] == pytest.approx(vz_exact, abs=1e-8)


def test_drop_onto_the_floor_comes_to_rest_there():
    x = np.zeros(8)
    x[1], x[2] = 1.0, 0.2
    c = default_setpoint(0.0, 1.0)
    f = step_function(DT)
    for _ in range(800):
        x = np.asarray(f(x, c)).ravel()
        assert x[1] >= 0.0
    assert x[1] == 0.0 and x[3] == 0.0 and x[4] == 0.0 and x[5] == 0.0
    assert x[2] == 0.0  # levelled on its skids


def test_thrust_saturates_at_the_rotor_bound_both_ways():
    # Command far beyond the bound: the lagged thrust approaches +-T_max and never exceeds it.
    import casadi as ca

    from vehicle_sim.model.planar import (
        dynamics_function,
        rk4_expr,  # noqa: F401  (same model as the physics)
    )

    f = dynamics_function()
    x = hover_state(0, 100)
    for u in ([100.0, -100.0], [-100.0, 100.0]):
        xs = x.copy()
        for _ in range(2000):
            xs = xs + DT * np.asarray(f(xs, u)).ravel()
            assert abs(xs[6]) <= P.thrust_max_n + 1e-9 and abs(xs[7]) <= P.thrust_max_n + 1e-9
        assert xs[6] == pytest.approx(math.copysign(P.thrust_max_n, u[0]), rel=1e-6)
        assert ca is not None


def test_allocation_matches_its_definition_when_unsaturated():
    ctrl = control_function()
    x = hover_state(0.0, 1.0)
    x[2], x[5] = 0.1, -0.4
    c = setpoint(0.5, 1.2)
    u, coll, tq, _ = (np.asarray(v).ravel() for v in ctrl(x, c))
    assert u[0] + u[1] == pytest.approx(float(coll[0]), abs=1e-12)
    assert P.arm_m * (u[0] - u[1]) == pytest.approx(float(tq[0]), abs=1e-12)


def test_torque_has_priority_at_saturation():
    ctrl = control_function()
    x = hover_state(0.0, 1.0)
    x[5] = 30.0  # large roll rate: the rate loop wants full opposite torque
    c = setpoint(0.0, 5.0)  # and a climb wants a large collective
    u, coll, tq, _ = (np.asarray(v).ravel() for v in ctrl(x, c))
    assert max(abs(u)) <= P.thrust_max_n + 1e-12
    assert abs(tq[0]) == pytest.approx(2 * P.arm_m * P.thrust_max_n, rel=1e-9)  # all of the torque
    assert coll[0] == pytest.approx(0.0, abs=1e-9)  # no collective left


def test_branch_selection_flies_the_inverted_solution_near_pi():
    ctrl = control_function()
    x = hover_state(0.0, 1.0, inverted=True)
    c = setpoint(1.0, 1.0, theta_ref_rad=math.pi)
    _, coll, _, th = (np.asarray(v).ravel() for v in ctrl(x, c))
    # Force toward +y and up: the positive solution is atan2(fy, fz) > 0, the inverted one that + pi.
    assert math.pi < th[0] < math.pi + math.radians(35.0) + 1e-9
    assert coll[0] < 0.0  # negative collective when inverted


@pytest.mark.parametrize("branch", [0.0, math.pi])
def test_one_metre_step_converges_upright_and_inverted(branch):
    plant = Plant(hover_state(0.0, 2.0, inverted=branch != 0.0))
    g = Guidance()
    for _ in range(300):
        plant.advance(g.update(Goal(POS, y_m=1.0, z_m=2.0, branch_rad=branch), plant.state, 0.02))
    x = plant.state
    assert x[0] == pytest.approx(1.0, abs=0.01) and x[1] == pytest.approx(2.0, abs=0.01)
    assert abs(math.remainder(x[2] - branch, 2 * math.pi)) < 0.01


def test_attitude_goal_flips_to_inverted_and_holds_roll_and_altitude():
    plant = Plant(hover_state(0.0, 2.0))
    g = Guidance()
    for _ in range(250):
        plant.advance(g.update(Goal(ATT, z_m=2.0, roll_rad=math.pi), plant.state, 0.02))
    x = plant.state
    assert abs(math.remainder(x[2] - math.pi, 2 * math.pi)) < math.radians(1.0)
    assert x[1] == pytest.approx(2.0, abs=0.02)
    assert x[2] > 0  # +180 deg is reached rolling positive
