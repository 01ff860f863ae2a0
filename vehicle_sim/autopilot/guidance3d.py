"""Guidance of the 3-D vehicle: turns the autopilot's Goal into the quad3d inner loops' setpoint vector.

Heading: a goal's ``yaw_rad`` when it is a number (a waypoint's param4); otherwise, as ArduCopter's
default WP_YAW_BEHAVIOR ("face next waypoint"), the nose turns toward the horizontal direction of the
target while it is more than :data:`FACE_TRAVEL_M` away (a GUIDED velocity target: along the velocity), and
keeps its last heading near it (so that a vertical leg, a hover or a landing does not spin the vehicle). An attitude goal (NAV_ATTITUDE_TIME, the
planar vehicle's flips) is flown as a position hold: a quadrotor without reversible thrust cannot hold one.
"""

from __future__ import annotations

import math

import numpy as np

from vehicle_sim.autopilot.guidance import ATT, IDLE, LAND, POS, VEL, Goal
from vehicle_sim.autopilot.kinematics import QUAD3D
from vehicle_sim.plant.control3d import N_SETPOINT_3D, SP3

FACE_TRAVEL_M = 2.0
"""Beyond this horizontal distance to the target the nose points at it (when no heading is given)."""


class Guidance3D:
    """Stateful setpoint generator (holds the heading setpoint between goals)."""

    def __init__(self) -> None:
        self.sp = np.zeros(N_SETPOINT_3D)
        self.yaw_sp_rad: float | None = None

    def _heading(self, goal: Goal, x: np.ndarray) -> float:
        if math.isfinite(goal.yaw_rad):
            return goal.yaw_rad
        d_n, d_e = goal.n_m - float(x[0]), goal.y_m - float(x[1])
        if goal.kind == POS and math.hypot(d_n, d_e) > FACE_TRAVEL_M:
            return math.atan2(d_e, d_n)
        if goal.kind == VEL and math.hypot(goal.vn_m_s, goal.vy_m_s) > 0.5:
            return math.atan2(goal.vy_m_s, goal.vn_m_s)
        return self.yaw_sp_rad if self.yaw_sp_rad is not None else QUAD3D.yaw_rad(x)

    def update(self, goal: Goal, x: np.ndarray, dt_s: float) -> np.ndarray:
        """Setpoint vector for the next block (the wind entries are the vehicle's to fill)."""
        del dt_s
        sp = self.sp
        wind = sp[SP3["wind_n_m_s"] : SP3["wind_u_m_s"] + 1].copy()
        sp[:] = 0.0
        sp[SP3["wind_n_m_s"] : SP3["wind_u_m_s"] + 1] = wind
        sp[SP3["v_max_h_m_s"]] = goal.v_h_m_s
        sp[SP3["v_max_up_m_s"]] = goal.v_up_m_s
        sp[SP3["v_max_dn_m_s"]] = goal.v_dn_m_s
        if goal.kind == IDLE:
            self.yaw_sp_rad = QUAD3D.yaw_rad(x)
            sp[SP3["n_sp_m"] : SP3["u_sp_m"] + 1] = x[0:3]
            sp[SP3["yaw_sp_rad"]] = self.yaw_sp_rad
            return sp
        sp[SP3["enable"]] = 1.0
        self.yaw_sp_rad = self._heading(goal, x)
        sp[SP3["yaw_sp_rad"]] = self.yaw_sp_rad
        if goal.kind in (POS, ATT):
            n, e = (goal.n_m, goal.y_m) if goal.kind == POS else (float(x[0]), float(x[1]))
            sp[SP3["n_sp_m"]], sp[SP3["e_sp_m"]], sp[SP3["u_sp_m"]] = n, e, goal.z_m
            sp[SP3["pos_h_on"]] = sp[SP3["pos_v_on"]] = 1.0
        elif goal.kind == VEL:
            sp[SP3["vn_ff_m_s"]], sp[SP3["ve_ff_m_s"]], sp[SP3["vu_ff_m_s"]] = goal.vn_m_s, goal.vy_m_s, goal.climb_m_s
        elif goal.kind == LAND:
            sp[SP3["n_sp_m"]], sp[SP3["e_sp_m"]] = goal.n_m, goal.y_m
            sp[SP3["pos_h_on"]] = 1.0
            sp[SP3["vu_ff_m_s"]] = -goal.climb_m_s
            sp[SP3["v_max_dn_m_s"]] = goal.climb_m_s
        return sp
