"""Inner control loops of the SITL autopilot, written symbolically on the one CasADi model.

One control law works upright and inverted (reversible thrust):

* position error -> velocity command (square-root shaped P, saturated by the
  horizontal / climb / descent speed limits) + feedforward;
* velocity error -> acceleration command ``a = K_v (v_cmd - v)``, limited;
* desired force ``f = m (a + (0, g)) + c_drag v`` (drag feedforward from the model);
* attitude: the body thrust axis is ``b(theta) = (sin theta, cos theta)``; the two
  attitudes whose axis is parallel to ``f`` are ``atan2(f_y, f_z)`` (positive
  collective) and that plus pi (negative collective); the one closer (wrapped) to
  the reference branch ``theta_ref`` is flown (0 upright, pi inverted);
* collective ``= f . b(theta)`` (it passes through zero mid-flip, as a real
  variable-pitch flip does); in attitude-hold mode ``f_z / cos(theta)`` instead,
  so a held roll keeps the commanded climb rate;
* attitude P (rate limited) -> rate P -> torque; allocation
  ``t1, t2 = collective/2 +- torque/(2 arm)``, torque prioritised at saturation.

:func:`closed_loop_block_function` fuses this law with the model's RK4 step and
ground contact into one CasADi function advancing a block of physics steps, so
the Python autopilot only runs between blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from vehicle_sim.model.planar import (
    DEFAULT_PARAMS,
    IOMEGA,
    ITHETA,
    IVY,
    IVZ,
    IY,
    IZ,
    N_STATE,
    VehicleParams,
    rk4_expr,
)
from vehicle_sim.model.symbolic import wrap_angle_sx

# Layout of the setpoint vector the autopilot hands the inner loops (constant over a block).
SETPOINT_NAMES: tuple[str, ...] = (
    "y_sp_m",  # position setpoint, east
    "z_sp_m",  # position setpoint, up
    "vy_ff_m_s",  # velocity feedforward, east
    "vz_ff_m_s",  # velocity feedforward, up
    "pos_y_on",  # 1: close the y position loop; 0: velocity (feedforward) only
    "pos_z_on",  # 1: close the z position loop; 0: climb-rate control only
    "vel_y_on",  # 1: close the y velocity loop; 0: no horizontal control at all
    "theta_ref_rad",  # branch reference (0 / pi), or the attitude itself when att_hold
    "att_hold",  # 1: fly theta_ref exactly (CMD_NAV_ATTITUDE_TIME, flips)
    "coll_vertical",  # 1: collective = f_z / cos(theta) (hold a roll at a climb rate)
    "v_max_h_m_s",  # horizontal speed limit
    "v_max_up_m_s",  # climb speed limit
    "v_max_dn_m_s",  # descent speed limit (positive number)
    "enable",  # 1: rotors driven by the law; 0: zero thrust commanded (disarmed / idle)
)
N_SETPOINT = len(SETPOINT_NAMES)
SP = {name: i for i, name in enumerate(SETPOINT_NAMES)}


@dataclass(frozen=True)
class ControllerGains:
    """Gains and limits of the inner loops (tuned on the model, see docs/vehicle_sim.md)."""

    pos_kp_1_s: float = 1.6
    """Position P gain (velocity per metre of error) in the linear region."""
    pos_accel_m_s2: float = 2.5
    """Deceleration the square-root position shaper plans with."""
    vel_kp_1_s: float = 4.0
    """Velocity P gain (acceleration per m/s of error)."""
    accel_max_h_m_s2: float = 6.0
    """Horizontal acceleration limit."""
    accel_max_up_m_s2: float = 5.0
    """Upward acceleration limit."""
    accel_max_dn_m_s2: float = 5.0
    """Downward acceleration limit (positive number)."""
    tilt_max_rad: float = math.radians(35.0)
    """Tilt limit of the force direction around the branch (upright or inverted)."""
    fz_min_frac: float = 0.3
    """Floor of the vertical force, as a fraction of the weight, so attitude stays defined."""
    att_kp_1_s: float = 7.0
    """Attitude P gain (rate per radian of error)."""
    rate_max_rad_s: float = math.radians(600.0)
    """Roll-rate limit of the attitude loop."""
    rate_kp_1_s: float = 16.0
    """Rate P gain (angular acceleration per rad/s of error)."""
    cos_floor: float = 0.3
    """Floor of |cos(theta)| in the attitude-hold collective."""


DEFAULT_GAINS = ControllerGains()


def _clip(v, lo, hi):
    """Symbolic clip."""
    return ca.fmin(ca.fmax(v, lo), hi)


def sqrt_shaper_expr(err, kp, accel):
    """Velocity command from a position error: linear near zero, sqrt(2 a d) far away.

    The square-root branch is the speed from which the vehicle can still stop in
    the remaining distance at ``accel``; the two branches meet with equal value
    and slope at ``|err| = accel / kp^2``.
    """
    lin = accel / (kp * kp)
    aerr = ca.fabs(err)
    far = ca.sign(err) * ca.sqrt(2.0 * accel * ca.fmax(aerr - 0.5 * lin, 0.0))
    return ca.if_else(aerr <= lin, kp * err, far)


def control_expr(x, c, p: VehicleParams = DEFAULT_PARAMS, g: ControllerGains = DEFAULT_GAINS):
    """Rotor thrust commands ``u = (t1_cmd, t2_cmd)`` from state ``x`` and setpoint vector ``c``.

    Also returns the diagnostics ``(collective_n, torque_n_m, theta_des_rad)``.
    """
    y, z, theta = x[IY], x[IZ], x[ITHETA]
    vy, vz, omega = x[IVY], x[IVZ], x[IOMEGA]
    # Position -> velocity command.
    vy_cmd = (
        c[SP["pos_y_on"]] * sqrt_shaper_expr(c[SP["y_sp_m"]] - y, g.pos_kp_1_s, g.pos_accel_m_s2) + c[SP["vy_ff_m_s"]]
    )
    vz_cmd = (
        c[SP["pos_z_on"]] * sqrt_shaper_expr(c[SP["z_sp_m"]] - z, g.pos_kp_1_s, g.pos_accel_m_s2) + c[SP["vz_ff_m_s"]]
    )
    vy_cmd = _clip(vy_cmd, -c[SP["v_max_h_m_s"]], c[SP["v_max_h_m_s"]])
    vz_cmd = _clip(vz_cmd, -c[SP["v_max_dn_m_s"]], c[SP["v_max_up_m_s"]])
    # Velocity -> acceleration -> force.
    ay = c[SP["vel_y_on"]] * _clip(g.vel_kp_1_s * (vy_cmd - vy), -g.accel_max_h_m_s2, g.accel_max_h_m_s2)
    az = _clip(g.vel_kp_1_s * (vz_cmd - vz), -g.accel_max_dn_m_s2, g.accel_max_up_m_s2)
    fy = p.mass_kg * ay + c[SP["vel_y_on"]] * p.drag_n_s_m * vy
    fz = p.mass_kg * (az + p.gravity_m_s2) + p.drag_n_s_m * vz
    fz = ca.fmax(fz, g.fz_min_frac * p.mass_kg * p.gravity_m_s2)
    fy_max = fz * math.tan(g.tilt_max_rad)
    fy = _clip(fy, -fy_max, fy_max)
    # Attitude: the force-aligned attitude on the reference branch, or the reference itself.
    theta_ref = c[SP["theta_ref_rad"]]
    theta_pos = ca.atan2(fy, fz)  # positive-collective solution
    theta_neg = theta_pos + math.pi  # negative-collective solution
    pick_pos = ca.fabs(wrap_angle_sx(theta_pos - theta_ref)) <= ca.fabs(wrap_angle_sx(theta_neg - theta_ref))
    theta_branch = ca.if_else(pick_pos, theta_pos, theta_neg)
    theta_des = ca.if_else(c[SP["att_hold"]] > 0.5, theta_ref, theta_branch)
    # Collective along the current body axis.
    s, co = ca.sin(theta), ca.cos(theta)
    coll_proj = fy * s + fz * co
    cos_safe = ca.if_else(co >= 0, ca.fmax(co, g.cos_floor), ca.fmin(co, -g.cos_floor))
    coll = ca.if_else(c[SP["coll_vertical"]] > 0.5, fz / cos_safe, coll_proj)
    # Attitude -> rate -> torque.
    rate_cmd = _clip(g.att_kp_1_s * wrap_angle_sx(theta_des - theta), -g.rate_max_rad_s, g.rate_max_rad_s)
    torque = p.inertia_kg_m2 * g.rate_kp_1_s * (rate_cmd - omega) + p.rot_drag_n_m_s * omega
    # Allocation with torque priority.
    tau_max = 2.0 * p.arm_m * p.thrust_max_n
    torque = _clip(torque, -tau_max, tau_max)
    coll_max = 2.0 * (p.thrust_max_n - ca.fabs(torque) / (2.0 * p.arm_m))
    coll = _clip(coll, -coll_max, coll_max)
    en = c[SP["enable"]]
    t1 = en * (0.5 * coll + torque / (2.0 * p.arm_m))
    t2 = en * (0.5 * coll - torque / (2.0 * p.arm_m))
    return ca.vertcat(t1, t2), (en * coll, en * torque, theta_des)


def ground_contact_expr(x_prev, x_next):
    """Ground contact after a step: on the floor the vehicle rests on its skids.

    If the step ends at or below the floor (z <= 0) the vehicle stays where it was
    horizontally, at z = 0, with zero velocity and rate and levelled (theta to the
    nearest multiple of 2 pi, as the skids settle); rotor thrust states are kept.
    Lift-off happens by itself once the net vertical acceleration is positive.
    """
    contact = x_next[IZ] <= 0.0
    level = 2.0 * math.pi * ca.floor(x_prev[ITHETA] / (2.0 * math.pi) + 0.5)
    rest = ca.vertcat(x_prev[IY], 0.0, level, 0.0, 0.0, 0.0, x_next[6], x_next[7])
    return ca.if_else(contact, rest, x_next)


def closed_loop_step_expr(x, c, dt_s: float, p: VehicleParams = DEFAULT_PARAMS, g: ControllerGains = DEFAULT_GAINS):
    """One physics step: control law (held over the step), model RK4, ground contact."""
    u, _ = control_expr(x, c, p, g)
    return ground_contact_expr(x, rk4_expr(x, u, p, dt_s))


@lru_cache(maxsize=8)
def control_function(p: VehicleParams = DEFAULT_PARAMS, g: ControllerGains = DEFAULT_GAINS) -> ca.Function:
    """``ctrl(x[8], c[14]) -> (u[2], collective, torque, theta_des)`` as a CasADi Function."""
    x = ca.SX.sym("x", N_STATE)
    c = ca.SX.sym("c", N_SETPOINT)
    u, (coll, tq, th) = control_expr(x, c, p, g)
    return ca.Function("ctrl", [x, c], [u, coll, tq, th], ["x", "c"], ["u", "collective", "torque", "theta_des"])


@lru_cache(maxsize=8)
def step_function(dt_s: float, p: VehicleParams = DEFAULT_PARAMS, g: ControllerGains = DEFAULT_GAINS) -> ca.Function:
    """``step(x[8], c[14]) -> x_next[8]``: one closed-loop physics step."""
    return sx_step_function("cl_step", lambda x, c: closed_loop_step_expr(x, c, dt_s, p, g), N_STATE, N_SETPOINT)


def sx_step_function(name: str, step_expr, n_state: int, n_setpoint: int) -> ca.Function:
    """``name(x, c) -> x_next`` of a symbolic closed-loop step ``step_expr(x, c)`` (SX, for ``expand_block``)."""
    x = ca.SX.sym("x", n_state)
    c = ca.SX.sym("c", n_setpoint)
    return ca.Function(name, [x, c], [step_expr(x, c)], ["x", "c"], ["x_next"])


@lru_cache(maxsize=8)
def closed_loop_block_function(
    dt_s: float, n_steps: int, p: VehicleParams = DEFAULT_PARAMS, g: ControllerGains = DEFAULT_GAINS
) -> ca.Function:
    """``block(x[8], c[14]) -> (x_end[8], thrust_mean[2])``: ``n_steps`` closed-loop steps, one call.

    Built with ``Function.mapaccum`` over the step and expanded to one SX
    function, so a block costs one CasADi call instead of ``n_steps``.
    ``thrust_mean`` is the mean actual rotor thrust over the block (for telemetry).
    """
    return expand_block(step_function(dt_s, p, g), N_STATE, N_SETPOINT, n_steps, slice(6, 8))


def expand_block(step: ca.Function, n_state: int, n_setpoint: int, n_steps: int, thrusts: slice) -> ca.Function:
    """``block(x, c) -> (x_end, thrust_mean)``: ``step(x, c)`` applied ``n_steps`` times with ``c`` held
    (``Function.mapaccum``, expanded to one SX function); ``thrust_mean`` averages the state rows ``thrusts``."""
    acc = step.mapaccum("cl_block_acc", n_steps)
    x0 = ca.MX.sym("x0", n_state)
    c = ca.MX.sym("c", n_setpoint)
    traj = acc(x0, ca.repmat(c, 1, n_steps))
    thrust_mean = ca.sum2(traj[thrusts, :]) / n_steps
    f = ca.Function("cl_block_mx", [x0, c], [traj[:, n_steps - 1], thrust_mean])
    return f.expand("cl_block", {"cse": True}) if _supports_cse() else f.expand()


def _supports_cse() -> bool:
    """Whether this CasADi accepts the ``cse`` option on expand (3.6+)."""
    try:
        x = ca.SX.sym("x")
        ca.Function("t", [x], [x]).expand("t2", {"cse": True})
        return True
    except Exception:  # noqa: BLE001 - any failure means the option is unsupported
        return False


def default_setpoint(y_m: float = 0.0, z_m: float = 0.0) -> np.ndarray:
    """A setpoint vector holding position ``(y, z)`` upright with the rotors disabled."""
    c = np.zeros(N_SETPOINT)
    c[SP["y_sp_m"]], c[SP["z_sp_m"]] = y_m, z_m
    c[SP["pos_y_on"]] = c[SP["pos_z_on"]] = c[SP["vel_y_on"]] = 1.0
    c[SP["v_max_h_m_s"]], c[SP["v_max_up_m_s"]], c[SP["v_max_dn_m_s"]] = 2.0, 1.5, 1.0
    return c
