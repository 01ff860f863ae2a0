"""Guidance: turns what the autopilot wants (a Goal) into the inner loops' setpoint vector.

Also owns the flip logic. The inner loops fly any attitude on the upright
(theta = 0) or inverted (theta = pi) branch, but a change of branch is a half
turn whose direction the wrapped attitude error cannot tell; so a flip is
flown as a reference ramp at ``FLIP_RATE`` from the current attitude to the
target, in attitude-hold mode with the collective projected on the body axis
(it passes through zero at 90 degrees), while the position / climb loops keep
working on what they can.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle_sim.model.planar import ITHETA, IY, IZ
from vehicle_sim.plant.control import N_SETPOINT, SP

IDLE, POS, LAND, ATT, VEL = "idle", "pos", "land", "att", "vel"

BRANCH_SWITCH_RAD = math.radians(45.0)
"""A position goal on a branch this far from the current attitude is reached through a flip."""
ATT_RAMP_RAD = math.radians(3.0)
"""An attitude goal this far from the current attitude is reached through a ramp."""
AMBIGUOUS_RAD = math.radians(170.0)
"""Beyond this the shorter way round is ill-defined and the direction rule decides."""


@dataclass(frozen=True)
class Goal:
    """What to fly now (metres of home, SI units)."""

    kind: str = IDLE
    y_m: float = 0.0
    z_m: float = 0.0
    n_m: float = 0.0
    """North of home: the 3-D vehicle's (the planar one lives at north 0 and ignores it)."""
    yaw_rad: float = math.nan
    """POS: heading to hold (3-D vehicle); NaN: face the direction of travel."""
    branch_rad: float = 0.0
    """POS / VEL / LAND: attitude branch, 0 upright or pi inverted."""
    roll_rad: float = 0.0
    """ATT: the roll to hold exactly; its sign picks the flip direction at +-180 deg."""
    hold_alt: bool = True
    """ATT: hold z_m; otherwise fly climb_m_s."""
    climb_m_s: float = 0.0
    """ATT: climb rate; LAND: descent rate (positive); VEL: vertical velocity."""
    vy_m_s: float = 0.0
    """VEL: horizontal velocity (east)."""
    vn_m_s: float = 0.0
    """VEL: north velocity (the 3-D vehicle's)."""
    prefer_sign: float = 0.0
    """POS: if nonzero, the direction (+1 / -1) of a flip onto the goal's branch."""
    v_h_m_s: float = 1.5
    v_up_m_s: float = 1.0
    v_dn_m_s: float = 0.75


class Guidance:
    """Stateful setpoint generator (holds the flip ramp)."""

    def __init__(self, flip_rate_rad_s: float = math.radians(900.0)) -> None:
        self.flip_rate_rad_s = flip_rate_rad_s
        self.ramp_target: float | None = None
        self.theta_ref = 0.0
        self._att_target_key: float | None = None
        self.sp = np.zeros(N_SETPOINT)

    def _ramp_target_for(self, theta: float, target: float, prefer_sign: float) -> float:
        """Unwrapped end angle of the ramp from ``theta`` to the attitude ``target``."""
        delta = math.remainder(target - theta, 2.0 * math.pi)
        if abs(delta) > AMBIGUOUS_RAD and prefer_sign != 0.0:
            delta = math.copysign(abs(delta), prefer_sign)
        return theta + delta

    def update(self, goal: Goal, x: np.ndarray, dt_s: float) -> np.ndarray:
        """Setpoint vector for the next block."""
        sp = self.sp
        sp[:] = 0.0
        sp[SP["v_max_h_m_s"]] = goal.v_h_m_s
        sp[SP["v_max_up_m_s"]] = goal.v_up_m_s
        sp[SP["v_max_dn_m_s"]] = goal.v_dn_m_s
        if goal.kind == IDLE:
            self.ramp_target = None
            self._att_target_key = None
            sp[SP["y_sp_m"]], sp[SP["z_sp_m"]] = x[IY], x[IZ]
            return sp
        sp[SP["enable"]] = 1.0
        ramping = self._step_ramp(goal, float(x[ITHETA]), dt_s)
        _translational(sp, goal)
        if ramping:
            sp[SP["theta_ref_rad"]] = self.theta_ref
            sp[SP["att_hold"]] = 1.0
        elif goal.kind == ATT:
            sp[SP["theta_ref_rad"]] = self.theta_ref
            sp[SP["att_hold"]] = 1.0
            sp[SP["coll_vertical"]] = 1.0
        else:
            sp[SP["theta_ref_rad"]] = goal.branch_rad
        return sp

    def _step_ramp(self, goal: Goal, theta: float, dt_s: float) -> bool:
        """Start, retarget, advance or finish the attitude ramp the goal needs; True while ramping."""
        if goal.kind == ATT:
            target, prefer = goal.roll_rad, (1.0 if goal.roll_rad > 0 else -1.0 if goal.roll_rad < 0 else 0.0)
            far = ATT_RAMP_RAD
        else:
            target = goal.branch_rad
            prefer = goal.prefer_sign or (-1.0 if theta > 0 else 1.0)  # default: unwind a flip the way it came
            far = BRANCH_SWITCH_RAD
        off = abs(math.remainder(theta - target, 2.0 * math.pi))
        key = round(target, 9)
        if self.ramp_target is None:
            if off > far and (goal.kind != ATT or self._att_target_key != key):
                self.ramp_target = self._ramp_target_for(theta, target, prefer)
                self.theta_ref = theta
        elif abs(math.remainder(self.ramp_target - target, 2.0 * math.pi)) > 1e-6:
            # The goal changed mid-ramp: ramp from here to the new target.
            self.ramp_target = self._ramp_target_for(theta, target, prefer)
            self.theta_ref = theta
        if self.ramp_target is None:
            if goal.kind == ATT:
                self._att_target_key = key
            return False
        step = self.flip_rate_rad_s * dt_s
        d = self.ramp_target - self.theta_ref
        self.theta_ref = self.ramp_target if abs(d) <= step else self.theta_ref + math.copysign(step, d)
        if self.theta_ref == self.ramp_target and abs(math.remainder(theta - target, 2.0 * math.pi)) < math.radians(
            20.0
        ):
            self.ramp_target = None
            self._att_target_key = key if goal.kind == ATT else None
            if goal.kind == ATT:
                self.theta_ref = target + 2.0 * math.pi * round((theta - target) / (2.0 * math.pi))
            return False
        return True


def _translational(sp: np.ndarray, goal: Goal) -> None:
    """The position / velocity / climb loop settings of ``goal`` in the setpoint vector."""
    if goal.kind == POS:
        sp[SP["y_sp_m"]], sp[SP["z_sp_m"]] = goal.y_m, goal.z_m
        sp[SP["pos_y_on"]] = sp[SP["pos_z_on"]] = sp[SP["vel_y_on"]] = 1.0
    elif goal.kind == VEL:
        sp[SP["vy_ff_m_s"]], sp[SP["vz_ff_m_s"]] = goal.vy_m_s, goal.climb_m_s
        sp[SP["vel_y_on"]] = 1.0
    elif goal.kind == LAND:
        sp[SP["y_sp_m"]] = goal.y_m
        sp[SP["pos_y_on"]] = sp[SP["vel_y_on"]] = 1.0
        sp[SP["vz_ff_m_s"]] = -goal.climb_m_s
        sp[SP["v_max_dn_m_s"]] = goal.climb_m_s
    elif goal.kind == ATT:
        sp[SP["vel_y_on"]] = 0.0
        if goal.hold_alt:
            sp[SP["z_sp_m"]], sp[SP["pos_z_on"]] = goal.z_m, 1.0
        else:
            sp[SP["vz_ff_m_s"]] = goal.climb_m_s
