"""Planar closed-loop controllers a_CL(s, g) for BNIRL action comparison (ICRA 2013 eq. 9-10).

Each controller (:class:`~groundstation.learning.controller.Controller`) is a CasADi function of a pose
``s = (y, z, theta)`` and a candidate subgoal ``g = (y, z, theta)`` giving the action ``a_CL = (vy, vz, omega)``
the controller would take from ``s`` toward ``g``, with the weighted squared distance to the demonstrated action
built in.

* ``proportional`` (eq. 10): velocity toward the subgoal, ``a_CL = k (g - s)``
  with the translational part saturated in norm at ``speed_max`` and the turn
  rate at ``turn_rate_max``, so a far subgoal does not win by distance alone.
* ``lqr``: model based. From the observed state (pose ``s`` and velocity
  ``v``, rotors at the hover thrust of the pose's attitude branch), the CasADi
  vehicle model of :mod:`vehicle_sim.model.planar` is flown for ``horizon_s`` under an
  LQR designed on the model's linearisation at the upright or inverted hover
  (the branch nearest the subgoal's roll), with the position error saturated so
  that the LQR's cruise speed equals the demonstration's speed scale; ``a_CL``
  is the translational velocity at the end of the horizon with the roll rate
  of eq. 10 (a hand-carried demonstration does not tilt to accelerate the way
  the vehicle must, so the model's roll rate is not compared). A demonstrated action is likely
  under a subgoal when the controller flying toward it would not have to change
  that action much.

Roll errors are always wrapped, so theta = pi and theta = -pi + 0.01 are close.
The action error is normalised per component by the demonstration's own speed
and turn-rate scales (:class:`ActionScales`), which makes ``alpha``
dimensionless, and weighted by how precisely a hand controls each part of it
(:class:`ErrorWeights`, the evidence is in ``docs/learning.md``):

* translation: the error along the direction to the subgoal (speed) counts
  once, the error across it (direction) twice. People head straight for where
  they are going, but their speed follows their own profile (minimum-jerk
  accelerations, slower and faster legs) that no controller predicts well;
* roll: 0.03 of the translational weight. Wobble (0.5-3 deg at 0.2-2 Hz) and
  the bank people add toward the motion make roll rates as large as the
  deliberate ones; at full weight they are explained by extra subgoals a
  few degrees apart (duplicates at every station, strays in transit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import casadi as ca
import numpy as np

from groundstation.frames import PLANAR, Frame
from groundstation.learning.controller import ParameterVector
from vehicle_sim.model import planar as vm
from vehicle_sim.model.symbolic import wrap_angle_sx

PARAMS = ParameterVector(("k_pos", "k_roll", "speed", "turn", "w_cross", "w_roll", "roll_limit"))
"""The planar controllers' parameter vector: gains, the demonstration's scales, the error weights, the roll-rate
limit (``k_pos`` is unused by the LQR)."""


@dataclass(frozen=True)
class ActionScales:
    """Normalisation of the action error: typical demonstrated speed and turn rate."""

    speed_m_s: float
    turn_rad_s: float

    @staticmethod
    def from_velocities(vel: np.ndarray, quantile: float = 0.9) -> ActionScales:
        """Scales from a demonstration's velocities ``(N, 3)``: a high quantile, floored."""
        speed = np.hypot(vel[:, 0], vel[:, 1])
        return ActionScales(
            speed_m_s=max(0.1, float(np.quantile(speed, quantile))),
            turn_rad_s=max(0.5, float(np.quantile(np.abs(vel[:, 2]), quantile))),
        )


@dataclass(frozen=True)
class ProportionalGains:
    """Gains of the eq. 10 controller; saturation limits come from :class:`ActionScales`."""

    position_gain_1_s: float = 4.0
    roll_gain_1_s: float = 3.0
    roll_rate_limit: float = 1.0
    """The commanded roll rate saturates at this multiple of the demonstration's turn-rate scale."""


@dataclass(frozen=True)
class ErrorWeights:
    """Weights of the parts of the normalised action error (module docstring)."""

    cross_track: float = 2.0
    """Translational error across the direction to the subgoal, relative to the error along it."""
    roll: float = 0.03
    """Roll-rate error relative to the translational error along the direction to the subgoal."""


DIRECTION_SOFTENING_M = 0.01
"""Within about this distance of the subgoal the along/across split fades (the direction is undefined there)."""


@dataclass(frozen=True)
class LqrSettings:
    """Horizon, step and weights of the model-based LQR controller."""

    horizon_s: float = 0.5
    step_s: float = 0.025
    position_weight_m: float = 0.3
    roll_weight_rad: float = 0.5
    speed_weight_m_s: float = 1.0
    rate_weight_rad_s: float = 4.0
    thrust_weight_n: float = 4.0


def _weighted_sq_error(s: ca.SX, a_obs: ca.SX, g: ca.SX, a_cl: ca.SX, p: dict[str, ca.SX]) -> ca.SX:
    """Normalised, weighted ``||a_obs - a_cl||^2``: along + cross-track translation, then roll.

    ``p = (k_pos, k_roll, speed, turn, w_cross, w_roll, roll_limit)``.
    """
    d = g[:2] - s[:2]
    u = d / ca.sqrt(ca.sumsqr(d) + DIRECTION_SOFTENING_M**2)
    e = (a_obs[:2] - a_cl[:2]) / p["speed"]
    along = ca.dot(e, u)
    across = e - along * u
    return along**2 + p["w_cross"] * ca.sumsqr(across) + p["w_roll"] * ((a_obs[2] - a_cl[2]) / p["turn"]) ** 2


@lru_cache(maxsize=4)
def proportional_functions() -> tuple[ca.Function, ca.Function]:
    """``(action(s, v, g, p), pair(s, a, g, p))`` with ``p = (k_pos, k_roll, speed, turn, w_cross, w_roll, roll_limit)``."""
    s = ca.SX.sym("s", 3)
    v0 = ca.SX.sym("v", 3)
    g = ca.SX.sym("g", 3)
    a = ca.SX.sym("a", 3)
    p, P = PARAMS.symbols()
    k_pos, speed = P["k_pos"], P["speed"]
    d = g[:2] - s[:2]
    dist = ca.sqrt(ca.sumsqr(d) + 1e-18)
    v = d * ca.fmin(k_pos, speed / dist)
    omega = _roll_rate(s, g, P)
    a_cl = ca.vertcat(v, omega)
    action = ca.Function("p_action", [s, v0, g, p], [a_cl], ["s", "v", "g", "p"], ["a_cl"])
    pair = ca.Function("p_pair", [s, a, g, p], [_weighted_sq_error(s, a, g, a_cl, P)], ["s", "a", "g", "p"], ["d2"])
    return action, pair


def _roll_rate(s: ca.SX, g: ca.SX, P: dict[str, ca.SX]) -> ca.SX:
    """Eq. 10's roll rate toward the subgoal's roll, saturated at ``roll_limit`` times the turn scale."""
    limit = P["roll_limit"] * P["turn"]
    return ca.fmin(ca.fmax(P["k_roll"] * wrap_angle_sx(g[2] - s[2]), -limit), limit)


def lqr_gain(inverted: bool, settings: LqrSettings, params: vm.VehicleParams) -> np.ndarray:
    """LQR gain (2 x 8) from the CasADi linearisation at the upright or inverted hover."""
    x_eq = vm.hover_state(0.0, 0.0, inverted=inverted, p=params)
    u_eq = x_eq[vm.IT1 : vm.IT2 + 1].copy()
    a_mat, b_mat = vm.linearize(x_eq, u_eq, params)
    q = np.diag(
        1.0
        / np.array(
            [
                settings.position_weight_m,
                settings.position_weight_m,
                settings.roll_weight_rad,
                settings.speed_weight_m_s,
                settings.speed_weight_m_s,
                settings.rate_weight_rad_s,
                settings.thrust_weight_n,
                settings.thrust_weight_n,
            ]
        )
        ** 2
    )
    r = np.diag(1.0 / np.array([settings.thrust_weight_n, settings.thrust_weight_n]) ** 2)
    import scipy.linalg  # only the lqr controller needs it (0.3-0.8 s to import)

    p_mat = scipy.linalg.solve_continuous_are(a_mat, b_mat, q, r)
    return np.linalg.solve(r, b_mat.T @ p_mat)


@lru_cache(maxsize=4)
def lqr_functions(
    settings: LqrSettings = LqrSettings(), params: vm.VehicleParams = vm.DEFAULT_PARAMS
) -> tuple[ca.Function, ca.Function]:
    """``(action(s, v, g, p), pair(s, a, g, p))`` with ``p = (unused, k_roll, speed, turn, w_cross, w_roll, roll_limit)``."""
    s = ca.SX.sym("s", 3)
    g = ca.SX.sym("g", 3)
    a = ca.SX.sym("a", 3)
    p, P = PARAMS.symbols()
    gain_up = lqr_gain(False, settings, params)
    k_up = ca.DM(gain_up)
    k_inv = ca.DM(lqr_gain(True, settings, params))
    # steady cruise speed of the LQR is (position gain / speed gain) x position error
    carrot = P["speed"] * abs(gain_up[0, 3] / gain_up[0, 0])
    hover = params.hover_thrust_n / 2.0
    goal_inverted = ca.cos(g[2]) < 0
    gain = ca.if_else(goal_inverted, k_inv, k_up)
    theta_ref = ca.if_else(goal_inverted, math.pi, 0.0)
    thrust_ref = ca.if_else(goal_inverted, -hover, hover)
    thrust0 = ca.if_else(ca.cos(s[2]) < 0, -hover, hover)
    x = ca.vertcat(s[0], s[1], s[2], a[0], a[1], a[2], thrust0, thrust0)
    n_steps = max(1, round(settings.horizon_s / settings.step_s))
    dt = settings.horizon_s / n_steps
    for _ in range(n_steps):
        e_pos = x[0:2] - g[0:2]
        e_norm = ca.sqrt(ca.sumsqr(e_pos) + 1e-18)
        e_pos = e_pos * ca.fmin(1.0, carrot / e_norm)
        err = ca.vertcat(
            e_pos,
            wrap_angle_sx(x[2] - theta_ref),
            x[3],
            x[4],
            x[5],
            x[6] - thrust_ref,
            x[7] - thrust_ref,
        )
        u = ca.vertcat(thrust_ref, thrust_ref) - ca.mtimes(gain, err)
        x = vm.rk4_expr(x, u, params, dt)
    # A hand-carried demonstration does not tilt to accelerate as the vehicle must, so the
    # roll rate the model needs for translation is not compared; roll follows eq. 10.
    omega = _roll_rate(s, g, P)
    a_cl = ca.vertcat(x[vm.IVY], x[vm.IVZ], omega)
    action = ca.Function("l_action", [s, a, g, p], [a_cl], ["s", "v", "g", "p"], ["a_cl"])
    pair = ca.Function("l_pair", [s, a, g, p], [_weighted_sq_error(s, a, g, a_cl, P)], ["s", "a", "g", "p"], ["d2"])
    return action, pair


def _parameters(gains: ProportionalGains, weights: ErrorWeights, scales: ActionScales) -> np.ndarray:
    return PARAMS.values(
        {
            "k_pos": gains.position_gain_1_s,
            "k_roll": gains.roll_gain_1_s,
            "speed": scales.speed_m_s,
            "turn": scales.turn_rad_s,
            "w_cross": weights.cross_track,
            "w_roll": weights.roll,
            "roll_limit": gains.roll_rate_limit,
        }
    )


@dataclass(frozen=True)
class _PlanarLaw:
    """What both planar controllers share: the gains of the roll law, the error weights, the scales."""

    frame: ClassVar[Frame] = PLANAR
    default_outlier_nats: ClassVar[float] = 0.0
    gains: ProportionalGains = ProportionalGains()
    weights: ErrorWeights = ErrorWeights()

    def action_scales(self, vel: np.ndarray) -> ActionScales:
        """The demonstration's speed and turn-rate scales."""
        return ActionScales.from_velocities(vel)

    def parameters(self, scales: ActionScales) -> np.ndarray:
        """The parameter vector (:data:`PARAMS`)."""
        return _parameters(self.gains, self.weights, scales)


@dataclass(frozen=True)
class PlanarProportional(_PlanarLaw):
    """Eq. 10 in the plane: velocity toward the subgoal saturated at the demonstration's speed, roll rate toward
    its roll (the default)."""

    name: ClassVar[str] = "proportional"
    default_alpha: ClassVar[float] = 6.0
    """Chosen with eta 0.1 on the tuning seeds of :mod:`groundstation.testing.handheld` (docs/learning.md)."""

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """CasADi ``(action, pair)`` functions."""
        return proportional_functions()


@dataclass(frozen=True)
class PlanarLqr(_PlanarLaw):
    """The CasADi planar vehicle model flown under an LQR from the observed state (module docstring); only the
    roll part of ``gains`` is used (the roll rate follows eq. 10)."""

    name: ClassVar[str] = "lqr"
    default_alpha: ClassVar[float] = 4.0
    """Not re-tuned since the sample demonstrations."""
    lqr: LqrSettings = LqrSettings()

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """CasADi ``(action, pair)`` functions."""
        return lqr_functions(self.lqr)
