"""Inner control loops of the 3-D SITL (``--model quad3d``), written symbolically on :mod:`vehicle_sim.model.quad3d`.

A cascaded controller in the manner of ArduCopter's (``AC_PosControl`` -> ``AC_AttitudeControl``), each loop a P:

* position error -> velocity command along the line of sight (a straight leg, as ArduCopter's navigator flies
  one): the 3-D distance through the square-root shaper of the planar loops (the speed from which the vehicle
  can still stop), the vector scaled down, direction kept, until the horizontal (WPNAV_SPEED), climb
  (WPNAV_SPEED_UP) and descent (WPNAV_SPEED_DN) limits all hold; plus a velocity feedforward;
* velocity error -> acceleration command, horizontal norm and vertical limits;
* desired force ``f = m (a + g up) + c_drag v`` (drag feedforward on the ground velocity: the wind is a
  disturbance the loops reject), tilt limited to ``tilt_max_rad``;
* desired attitude ``q_des = q_yaw (x) q_tilt``: the heading setpoint, then the shortest tilt that
  points the body's -z along ``f`` (defined for any heading; tilts are below 90 degrees);
* attitude error (twice the Gibbs vector of ``q_des* q``, the sign of ``q`` chosen so that the short way
  round is taken) -> body-rate command (roll/pitch and yaw limited apart) -> torque ``J K (w_cmd - w)``;
* collective = ``f`` projected on the current thrust axis; rotor thrusts from the X mixer's inverse
  (:func:`vehicle_sim.model.quad3d.mixer_matrix`), clipped by the model.

:func:`closed_loop_block_function_3d` fuses the law with the model's RK4 step, a wind force and ground
contact into one CasADi function advancing a block of physics steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from vehicle_sim.model.quad3d import (
    DEFAULT_PARAMS,
    N_STATE,
    POS,
    QUAT,
    RATES,
    THRUSTS,
    VEL,
    Quad3DParams,
    mixer_matrix,
    rk4_expr,
)
from vehicle_sim.model.rotation import dcm_from_quaternion_sx, quaternion_conjugate_sx, quaternion_product_sx
from vehicle_sim.plant.control import expand_block, sqrt_shaper_expr, sx_step_function

SETPOINT_NAMES_3D: tuple[str, ...] = (
    "n_sp_m",
    "e_sp_m",
    "u_sp_m",  # position setpoint, metres north / east / up of home
    "vn_ff_m_s",
    "ve_ff_m_s",
    "vu_ff_m_s",  # velocity feedforward
    "pos_h_on",  # 1: close the horizontal position loop; 0: velocity (feedforward) only
    "pos_v_on",  # 1: close the vertical position loop; 0: climb-rate control only
    "yaw_sp_rad",  # heading setpoint, from north toward east
    "v_max_h_m_s",
    "v_max_up_m_s",
    "v_max_dn_m_s",  # speed limits (descent a positive number)
    "wind_n_m_s",
    "wind_e_m_s",
    "wind_u_m_s",  # the air's velocity (a disturbance, not known to the law)
    "enable",  # 1: rotors driven by the law; 0: zero thrust commanded (disarmed / idle)
)
N_SETPOINT_3D = len(SETPOINT_NAMES_3D)
SP3 = {name: i for i, name in enumerate(SETPOINT_NAMES_3D)}


@dataclass(frozen=True)
class Gains3D:
    """Gains and limits of the 3-D loops (ArduCopter's defaults where they map: PSC_POSXY_P 1, PSC_VELXY_P 2,
    PSC_POSZ_P 1, PSC_VELZ_P 5, ANGLE_MAX 30 deg, WPNAV_ACCEL 2.5 m/s^2)."""

    pos_kp_1_s: float = 1.0
    pos_accel_m_s2: float = 2.5
    """Deceleration the square-root shaper plans with."""
    vel_kp_h_1_s: float = 2.0
    vel_kp_v_1_s: float = 5.0
    accel_max_h_m_s2: float = 5.0
    accel_max_v_m_s2: float = 4.0
    tilt_max_rad: float = math.radians(30.0)
    att_kp_1_s: float = 6.0
    yaw_kp_1_s: float = 3.0
    rate_max_rad_s: float = math.radians(200.0)
    yaw_rate_max_rad_s: float = math.radians(90.0)
    rate_kp_1_s: float = 20.0
    """Rate P gain (angular acceleration per rad/s of error)."""
    yaw_torque_max_n_m: float = 0.1
    """Yaw torque limit: the rotors' differential a yaw may take (1.6 N of 6 per rotor), so that the
    collective always survives a large heading change (the Iris' yaw authority is weak, as on the real one)."""


DEFAULT_GAINS_3D = Gains3D()


def _clip(v, lo, hi):
    return ca.fmin(ca.fmax(v, lo), hi)


def _limit_norm(v, limit):
    """``v`` scaled down to norm ``limit`` if longer (direction kept)."""
    n = ca.norm_2(v)
    return v * ca.fmin(1.0, limit / ca.fmax(n, 1e-9))


def velocity_command_expr(x, c, g: Gains3D):
    """Velocity command (NEU, 3) of the position loop, flying straight at the target as ArduCopter's waypoint
    navigator does: the speed of the square-root shaper on the 3-D distance along the line of sight, scaled down
    (direction kept) until the horizontal, climb and descent limits all hold; plus the feedforward, clipped."""
    on = ca.vertcat(c[SP3["pos_h_on"]], c[SP3["pos_h_on"]], c[SP3["pos_v_on"]])
    err = on * (c[[SP3["n_sp_m"], SP3["e_sp_m"], SP3["u_sp_m"]]] - x[0:3])
    dist = ca.norm_2(err)
    v = sqrt_shaper_expr(dist, g.pos_kp_1_s, g.pos_accel_m_s2) * err / ca.fmax(dist, 1e-9)
    v_max_v = ca.if_else(v[2] >= 0, c[SP3["v_max_up_m_s"]], c[SP3["v_max_dn_m_s"]])
    scale = ca.fmin(
        1.0, ca.fmin(c[SP3["v_max_h_m_s"]] / ca.fmax(ca.norm_2(v[0:2]), 1e-9), v_max_v / ca.fmax(ca.fabs(v[2]), 1e-9))
    )
    v = v * scale + c[[SP3["vn_ff_m_s"], SP3["ve_ff_m_s"], SP3["vu_ff_m_s"]]]
    v_u = _clip(v[2], -c[SP3["v_max_dn_m_s"]], c[SP3["v_max_up_m_s"]])
    return ca.vertcat(_limit_norm(v[0:2], c[SP3["v_max_h_m_s"]]), v_u)


def desired_force_expr(x, v_cmd, p: Quad3DParams, g: Gains3D):
    """Desired force (NEU, newtons) from the velocity error, tilt limited, never pointing below 30 % of the weight."""
    v = x[VEL]
    a_h = _limit_norm(g.vel_kp_h_1_s * (v_cmd[0:2] - v[0:2]), g.accel_max_h_m_s2)
    a_u = _clip(g.vel_kp_v_1_s * (v_cmd[2] - v[2]), -g.accel_max_v_m_s2, g.accel_max_v_m_s2)
    f_u = ca.fmax(p.mass_kg * (a_u + p.gravity_m_s2) + p.drag_n_s_m * v[2], 0.3 * p.hover_thrust_n)
    f_h = _limit_norm(p.mass_kg * a_h + p.drag_n_s_m * v[0:2], f_u * math.tan(g.tilt_max_rad))
    return ca.vertcat(f_h, f_u)


def desired_attitude_expr(f_neu, yaw_rad):
    """``q_yaw (x) q_tilt``: heading ``yaw_rad``, body -z along the force (the shortest tilt in the heading frame)."""
    cy, sy = ca.cos(yaw_rad), ca.sin(yaw_rad)
    # the body z (down) axis in the heading frame (forward, right, down)
    f_fwd = cy * f_neu[0] + sy * f_neu[1]
    f_rgt = -sy * f_neu[0] + cy * f_neu[1]
    bz = -ca.vertcat(f_fwd, f_rgt, -f_neu[2]) / ca.norm_2(f_neu)
    q_tilt = ca.vertcat(1.0 + bz[2], -bz[1], bz[0], 0.0)
    q_tilt = q_tilt / ca.norm_2(q_tilt)
    q_yaw = ca.vertcat(ca.cos(yaw_rad / 2), 0.0, 0.0, ca.sin(yaw_rad / 2))
    return quaternion_product_sx(q_yaw, q_tilt)


def attitude_error_short_expr(q, q_des):
    """Attitude error 3-vector of ``q`` from ``q_des`` in the body frame, the short way round (bounded near 180 deg)."""
    e = quaternion_product_sx(quaternion_conjugate_sx(q_des), q)
    s = ca.if_else(e[0] < 0, -1.0, 1.0)
    return 2.0 * s * e[1:4] / ca.fmax(ca.fabs(e[0]), 0.05)


def control_expr_3d(x, c, p: Quad3DParams = DEFAULT_PARAMS, g: Gains3D = DEFAULT_GAINS_3D):
    """Rotor thrust commands (4) from state ``x`` (17) and setpoint ``c`` (:data:`SETPOINT_NAMES_3D`)."""
    f_neu = desired_force_expr(x, velocity_command_expr(x, c, g), p, g)
    q = x[QUAT]
    q_des = desired_attitude_expr(f_neu, c[SP3["yaw_sp_rad"]])
    err = attitude_error_short_expr(q, q_des)
    rate_cmd = ca.vertcat(
        _limit_norm(-g.att_kp_1_s * err[0:2], g.rate_max_rad_s),
        _clip(-g.yaw_kp_1_s * err[2], -g.yaw_rate_max_rad_s, g.yaw_rate_max_rad_s),
    )
    omega = x[RATES]
    inertia = ca.DM(p.inertia_kg_m2)
    torque = inertia * g.rate_kp_1_s * (rate_cmd - omega) + p.rot_drag_n_m_s * omega + ca.cross(omega, inertia * omega)
    torque = ca.vertcat(torque[0:2], _clip(torque[2], -g.yaw_torque_max_n_m, g.yaw_torque_max_n_m))
    # collective: the force along the current thrust axis (body -z in NED, relabelled to NEU)
    r = dcm_from_quaternion_sx(q)
    thrust_axis_neu = ca.vertcat(-r[0, 2], -r[1, 2], r[2, 2])
    coll = _clip(ca.dot(f_neu, thrust_axis_neu), 0.0, 0.9 * len(p.rotor_xy_m) * p.thrust_max_n)
    mix_inv = ca.DM(np.linalg.inv(mixer_matrix(p)))
    return c[SP3["enable"]] * ca.mtimes(mix_inv, ca.vertcat(coll, torque))


def ground_contact_expr_3d(x_prev, x_next):
    """On the floor (up <= 0 after a step) the vehicle rests: where it was horizontally, at up = 0, still,
    levelled at its heading; rotor thrusts kept. It lifts off by itself once the thrust exceeds the weight."""
    q = x_prev[QUAT]
    q_level = ca.vertcat(q[0], 0.0, 0.0, q[3]) / ca.fmax(ca.norm_2(ca.vertcat(q[0], q[3])), 1e-9)
    rest = ca.vertcat(x_prev[0:2], 0.0, ca.DM.zeros(3), q_level, ca.DM.zeros(3), x_next[THRUSTS])
    return ca.if_else(x_next[2] <= 0.0, rest, x_next)


def closed_loop_step_expr_3d(x, c, dt_s: float, p: Quad3DParams = DEFAULT_PARAMS, g: Gains3D = DEFAULT_GAINS_3D):
    """One physics step: control law held over the step, model RK4, the wind's force, ground contact.

    The model's drag acts on the ground velocity; the wind adds the constant force ``c_drag w`` so that the
    total is the drag on the air-relative velocity (exact for the linear drag, integrated over the step).
    """
    x_next = rk4_expr(x, control_expr_3d(x, c, p, g), p, dt_s)
    acc_wind = p.drag_n_s_m / p.mass_kg * c[[SP3["wind_n_m_s"], SP3["wind_e_m_s"], SP3["wind_u_m_s"]]]
    x_next = ca.vertcat(x_next[POS] + 0.5 * dt_s * dt_s * acc_wind, x_next[VEL] + dt_s * acc_wind, x_next[6:])
    return ground_contact_expr_3d(x, x_next)


@lru_cache(maxsize=8)
def step_function_3d(dt_s: float, p: Quad3DParams = DEFAULT_PARAMS, g: Gains3D = DEFAULT_GAINS_3D) -> ca.Function:
    """``step(x[17], c[16]) -> x_next[17]``: one closed-loop physics step."""
    return sx_step_function("cl3_step", lambda x, c: closed_loop_step_expr_3d(x, c, dt_s, p, g), N_STATE, N_SETPOINT_3D)


@lru_cache(maxsize=8)
def closed_loop_block_function_3d(
    dt_s: float, n_steps: int, p: Quad3DParams = DEFAULT_PARAMS, g: Gains3D = DEFAULT_GAINS_3D
) -> ca.Function:
    """``block(x[17], c[16]) -> (x_end[17], thrust_mean[4])``: ``n_steps`` closed-loop steps in one call."""
    return expand_block(step_function_3d(dt_s, p, g), N_STATE, N_SETPOINT_3D, n_steps, THRUSTS)


def hold_setpoint_3d(x: np.ndarray, yaw_rad: float) -> np.ndarray:
    """A setpoint holding the state's position at heading ``yaw_rad``, rotors disabled (limits filled in)."""
    c = np.zeros(N_SETPOINT_3D)
    c[SP3["n_sp_m"] : SP3["u_sp_m"] + 1] = x[POS]
    c[SP3["pos_h_on"]] = c[SP3["pos_v_on"]] = 1.0
    c[SP3["yaw_sp_rad"]] = yaw_rad
    c[SP3["v_max_h_m_s"]], c[SP3["v_max_up_m_s"]], c[SP3["v_max_dn_m_s"]] = 5.0, 2.5, 1.5
    return c
