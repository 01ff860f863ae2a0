"""Three-dimensional X quadrotor: the one symbolic model of the 3-D vehicle.

Written once in CasADi; the source of truth for a 3-D SITL's physics and for the ground station's
model-based 3-D controller (action comparison).

Frames (see :mod:`vehicle_sim.model.rotation`): positions and velocities are metres (per second) north,
east and up of home, the project's 3-D frame. (north, east, up) is a left-handed triad, so forces and
rotations are computed in NED, where MAVLink and the autopilots work, and only the third axis is
relabelled (up = -down). The body frame is FRD; the attitude is the unit quaternion body FRD -> NED.
A quaternion rather than Euler angles: the model must stay valid at any attitude the future SITL can reach,
and its integrator renormalises it after every step.

State ``x`` (17, :data:`STATE_NAMES`): position (3), velocity (3), quaternion ``(w, x, y, z)`` (4), body
rates ``(p, q, r)`` FRD (3), rotor thrusts (4, newtons; each a first-order lag toward its command).
Input ``u`` (4): commanded rotor thrusts in newtons, clipped here to ``[0, thrust_max_n]``.

Rotors, numbered as PX4's quad-X (and ArduCopter's motor order 1-4 of frame X): 1 front right (CCW),
2 back left (CCW), 3 front left (CW), 4 back right (CW). Rotor ``i`` at body ``(x_i, y_i)`` pushing ``T_i``
along body -z gives the torque ``(-y_i T_i, x_i T_i, s_i k_m T_i)`` with ``s_i = +1`` for CCW rotors
(the reaction to a CCW propeller turns the body nose-right, positive yaw in FRD); :func:`mixer_matrix` is
that map. The tangent linearisation (:func:`tangent_linearization`) expresses attitude errors as a 3-vector
so that an LQR can be designed on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from vehicle_sim.model.rotation import (
    dcm_from_quaternion_sx,
    quaternion_conjugate_sx,
    quaternion_from_euler,
    quaternion_product_sx,
)

STATE_NAMES: tuple[str, ...] = (
    "north",
    "east",
    "up",
    "v_north",
    "v_east",
    "v_up",
    "qw",
    "qx",
    "qy",
    "qz",
    "p",
    "q",
    "r",
    "t1",
    "t2",
    "t3",
    "t4",
)
INPUT_NAMES: tuple[str, ...] = ("t1_cmd", "t2_cmd", "t3_cmd", "t4_cmd")
N_STATE = len(STATE_NAMES)
N_INPUT = len(INPUT_NAMES)
N_TANGENT = N_STATE - 1
"""Dimension of the tangent (error) state: the quaternion's 4 components become a 3-vector."""

# Slices into the state vector, so callers never use magic numbers.
POS = slice(0, 3)
VEL = slice(3, 6)
QUAT = slice(6, 10)
RATES = slice(10, 13)
THRUSTS = slice(13, 17)
# Slices into the tangent state (position, velocity, attitude error, rates, thrusts).
T_POS, T_VEL, T_ATT, T_RATES, T_THRUSTS = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 16)


@dataclass(frozen=True)
class Quad3DParams:
    """Physical parameters of a 1.5 kg quadrotor: the 3DR Iris of the PX4 Gazebo-classic SITL.

    Mass, inertia, rotor positions, thrust constant (8.54858e-6 N s^2) with the maximum rotor speed
    (838 rad/s) and the motor time constants (12.5 ms up, 25 ms down; one 20 ms lag here) are those of
    ``models/iris/iris.sdf`` in PX4/PX4-SITL_gazebo-classic. Translational drag is that file's rotor drag
    coefficient (8.06428e-5 N s / (m rad)) times the hover rotor speed (656 rad/s) for four rotors. The yaw
    moment is ``torque_coeff_m`` newton-metres per newton of thrust, typical of 10-inch propellers.
    Thrust-to-weight 1.63.
    """

    mass_kg: float = 1.5
    inertia_kg_m2: tuple[float, float, float] = (0.0347563, 0.0458929, 0.0977)
    """Principal moments about body x, y, z (FRD)."""
    rotor_xy_m: tuple[tuple[float, float], ...] = ((0.13, 0.22), (-0.13, -0.20), (0.13, -0.22), (-0.13, 0.20))
    """Body (x forward, y right) position of rotors 1-4."""
    rotor_ccw: tuple[bool, ...] = (True, True, False, False)
    """Whether rotor i turns counter-clockwise seen from above."""
    thrust_max_n: float = 6.0
    """Maximum thrust of one rotor: 8.54858e-6 x 838^2."""
    torque_coeff_m: float = 0.016
    """Reaction yaw torque per newton of rotor thrust."""
    motor_tau_s: float = 0.02
    """First-order lag from commanded to actual rotor thrust."""
    drag_n_s_m: float = 0.21
    """Linear translational drag (rotor drag of four rotors at hover speed)."""
    rot_drag_n_m_s: float = 0.005
    """Linear rotational damping."""
    gravity_m_s2: float = 9.80665
    """Standard gravity."""

    @property
    def hover_thrust_n(self) -> float:
        """Total thrust that balances gravity."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def thrust_to_weight(self) -> float:
        """Maximum total thrust over weight."""
        return len(self.rotor_xy_m) * self.thrust_max_n / self.hover_thrust_n


DEFAULT_PARAMS = Quad3DParams()


def mixer_matrix(p: Quad3DParams = DEFAULT_PARAMS) -> np.ndarray:
    """``(4, 4)`` map from rotor thrusts to ``(total thrust N, roll, pitch, yaw torque N m)`` in FRD."""
    rows = []
    for (x_m, y_m), ccw in zip(p.rotor_xy_m, p.rotor_ccw, strict=True):
        rows.append([1.0, -y_m, x_m, (1.0 if ccw else -1.0) * p.torque_coeff_m])
    return np.array(rows).T


def thrusts_for_wrench(thrust_n: float, torque_n_m: np.ndarray, p: Quad3DParams = DEFAULT_PARAMS) -> np.ndarray:
    """Rotor thrusts (4,) giving a total thrust and body torques (the X mixer's inverse; not clipped)."""
    return np.linalg.solve(mixer_matrix(p), np.concatenate([[thrust_n], np.asarray(torque_n_m, float)]))


def dynamics_expr(x: ca.SX, u: ca.SX, p: Quad3DParams) -> ca.SX:
    """Symbolic state derivative ``xdot = f(x, u)`` of the airborne vehicle (ground contact is the SITL's)."""
    vel_neu = x[VEL]
    q = x[QUAT]
    omega = x[RATES]
    thrusts = x[THRUSTS]
    cmd = ca.fmin(ca.fmax(u, 0.0), p.thrust_max_n)
    wrench = ca.mtimes(ca.DM(mixer_matrix(p)), thrusts)
    # translational: thrust along body -z rotated into NED, gravity, drag; then NED -> NEU
    vel_ned = ca.vertcat(vel_neu[0], vel_neu[1], -vel_neu[2])
    force_ned = ca.mtimes(dcm_from_quaternion_sx(q), ca.vertcat(0, 0, -wrench[0])) - p.drag_n_s_m * vel_ned
    acc_ned = force_ned / p.mass_kg + ca.vertcat(0, 0, p.gravity_m_s2)
    acc_neu = ca.vertcat(acc_ned[0], acc_ned[1], -acc_ned[2])
    # rotational: q' = q (x) (0, omega) / 2; Euler's equations with linear damping
    q_dot = 0.5 * quaternion_product_sx(q, ca.vertcat(0, omega))
    inertia = ca.DM(p.inertia_kg_m2)
    torque = wrench[1:4] - ca.cross(omega, inertia * omega) - p.rot_drag_n_m_s * omega
    omega_dot = torque / inertia
    thrust_dot = (cmd - thrusts) / p.motor_tau_s
    return ca.vertcat(vel_neu, acc_neu, q_dot, omega_dot, thrust_dot)


def rk4_expr(x: ca.SX, u: ca.SX, p: Quad3DParams, dt_s: float) -> ca.SX:
    """One classical Runge-Kutta step of :func:`dynamics_expr` with ``u`` held; the quaternion renormalised."""
    k1 = dynamics_expr(x, u, p)
    k2 = dynamics_expr(x + 0.5 * dt_s * k1, u, p)
    k3 = dynamics_expr(x + 0.5 * dt_s * k2, u, p)
    k4 = dynamics_expr(x + dt_s * k3, u, p)
    x_next = x + (dt_s / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    q = x_next[QUAT]
    return ca.vertcat(x_next[0:6], q / ca.norm_2(q), x_next[10:])


@lru_cache(maxsize=8)
def dynamics_function(p: Quad3DParams = DEFAULT_PARAMS) -> ca.Function:
    """``f(x[17], u[4]) -> xdot[17]`` as a CasADi Function."""
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    return ca.Function("quad3d_f", [x, u], [dynamics_expr(x, u, p)], ["x", "u"], ["xdot"])


@lru_cache(maxsize=8)
def step_function(dt_s: float, p: Quad3DParams = DEFAULT_PARAMS) -> ca.Function:
    """``x_next = step(x, u)``: one RK4 step of ``dt_s`` (see :func:`rk4_expr`), as a CasADi Function."""
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    return ca.Function("quad3d_step", [x, u], [rk4_expr(x, u, p, dt_s)], ["x", "u"], ["x_next"])


def hover_input(p: Quad3DParams = DEFAULT_PARAMS) -> np.ndarray:
    """Rotor thrust commands (4,) of the hover equilibrium: the weight shared by the mixer (zero torque)."""
    return thrusts_for_wrench(p.hover_thrust_n, np.zeros(3), p)


def hover_state(
    north_m: float = 0.0, east_m: float = 0.0, up_m: float = 0.0, yaw_rad: float = 0.0, p: Quad3DParams = DEFAULT_PARAMS
) -> np.ndarray:
    """Equilibrium state hovering level at a position with a heading (rotors at :func:`hover_input`)."""
    x = np.zeros(N_STATE)
    x[POS] = north_m, east_m, up_m
    x[QUAT] = quaternion_from_euler(0.0, 0.0, yaw_rad)
    x[THRUSTS] = hover_input(p)
    return x


def linearize(x_eq: np.ndarray, u_eq: np.ndarray, p: Quad3DParams = DEFAULT_PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``(A 17x17, B 17x4)`` of :func:`dynamics_expr` at ``(x_eq, u_eq)``, by CasADi AD."""
    jac = dynamics_function(p).factory("quad3d_jacobians", ["x", "u"], ["jac:xdot:x", "jac:xdot:u"])
    a, b = jac(x_eq, u_eq)
    return np.asarray(a), np.asarray(b)


def attitude_error_expr(q: ca.SX, q_ref: ca.SX | ca.DM) -> ca.SX:
    """Attitude error 3-vector ``2 vec(e) / w(e)`` of ``e = q_ref* (x) q`` (body frame of ``q_ref``).

    Twice the Gibbs vector: equal to the rotation vector to first order, exactly inverted by
    :func:`retract_expr`, smooth (so it differentiates and code-generates) and the same for ``q`` and
    ``-q``; singular only for an error of 180 degrees.
    """
    e = quaternion_product_sx(quaternion_conjugate_sx(q_ref), q)
    return 2.0 * e[1:4] / e[0]


def tangent_error_expr(x: ca.SX, x_ref: ca.SX | ca.DM) -> ca.SX:
    """Tangent (16,) error of state ``x`` from ``x_ref``: differences, with :func:`attitude_error_expr`."""
    return ca.vertcat(x[0:6] - x_ref[0:6], attitude_error_expr(x[QUAT], x_ref[QUAT]), x[10:] - x_ref[10:])


def retract_expr(x_ref: ca.SX | ca.DM, delta: ca.SX) -> ca.SX:
    """State at tangent error ``delta`` from ``x_ref``: the exact inverse of :func:`tangent_error_expr`."""
    half = delta[T_ATT] / 2.0
    e = ca.vertcat(1.0, half) / ca.sqrt(1.0 + ca.sumsqr(half))
    q = quaternion_product_sx(x_ref[QUAT], e)
    return ca.vertcat(x_ref[0:6] + delta[0:6], q, x_ref[10:] + delta[9:])


def tangent_linearization(
    x_eq: np.ndarray, u_eq: np.ndarray, p: Quad3DParams = DEFAULT_PARAMS
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``(A 16x16, B 16x4)`` of the tangent error's rate at ``(x_eq, u_eq)``.

    ``delta' = (d tangent_error / d x) f(retract(x_eq, delta), u)``, differentiated at ``delta = 0``: the
    linear model an LQR is designed on (the quaternion's unit-norm direction removed).
    """
    delta = ca.SX.sym("delta", N_TANGENT)
    u = ca.SX.sym("u", N_INPUT)
    xs = ca.SX.sym("xs", N_STATE)
    ref = ca.DM(x_eq)
    chart_jac = ca.jacobian(tangent_error_expr(xs, ref), xs)
    rate = ca.Function("tangent_rate", [xs, u], [ca.mtimes(chart_jac, dynamics_expr(xs, u, p))])
    delta_dot = rate(retract_expr(ref, delta), u)
    jac = ca.Function(
        "quad3d_tangent_jacobians", [delta, u], [ca.jacobian(delta_dot, delta), ca.jacobian(delta_dot, u)]
    )
    a, b = jac(np.zeros(N_TANGENT), u_eq)
    return np.asarray(a), np.asarray(b)
