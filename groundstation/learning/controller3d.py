"""Closed-loop 3-D controllers ``a_CL(s, g)`` for BNIRL action comparison (ICRA 2013 eq. 9-10 in three dimensions).

A pose is ``s = (north, east, up, yaw)`` (metres of home, radians), a candidate subgoal ``g`` the same, an
action ``a = (v_north, v_east, v_up, yaw_rate)``. Each controller is a CasADi function returning the
normalised squared action error for one pair, evaluated over all N x G pairs by
:class:`~groundstation.learning.casadi_batch.PairEvaluator`.

* ``proportional`` (eq. 10 in 3-D): velocity ``k (g - s)`` toward the subgoal, scaled down just enough that the
  horizontal speed stays within the demonstration's horizontal speed scale and the vertical speed within its
  climb or descent scale. The three limits saturate separately, as an autopilot's do (ArduCopter's
  WPNAV_SPEED, WPNAV_SPEED_UP, WPNAV_SPEED_DN; PX4's MPC_XY_CRUISE, MPC_Z_V_AUTO_UP/DN), but the direction is
  kept, as both autopilots fly a leg as a straight line. So a climb toward a waypoint high above is explained
  by that waypoint at the climb rate, not by a column of subgoals each just above the vehicle; and a slanted
  leg is explained by its end. Yaw rate ``k_yaw wrap(g_yaw - s_yaw)`` saturated at the demonstration's turn
  scale (yaw errors wrapped to (-pi, pi]).
* ``lqr`` (model based): the :mod:`vehicle_sim.model.quad3d` quadrotor, level at the observed yaw and moving at
  the observed velocity, is flown for ``horizon_s`` under an LQR designed on the model's tangent linearisation
  at hover; the position error it sees is saturated (per axis, direction kept, as above) so that its cruise
  speeds equal the demonstration's scales. ``a_CL`` is the model's velocity at the end of the horizon, with
  the eq. 10 yaw rate. It explains what the vehicle can do from where it is: a corner is rounded at the
  vehicle's acceleration, not turned on the spot.

The error is normalised per component by the demonstration's own scales (:class:`ActionScales3D`):
horizontal components by the horizontal speed scale, the vertical one by the larger of the climb and descent
scales, the yaw rate by the turn scale, so ``alpha`` is dimensionless.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import ClassVar

import casadi as ca
import numpy as np

from groundstation.frames import FRAME_3D, Frame
from groundstation.learning.controller import ParameterVector
from vehicle_sim.model import quad3d as qm
from vehicle_sim.model.symbolic import wrap_angle_sx

PARAMS = ParameterVector(
    (
        "k_pos",
        "k_yaw",
        "v_horizontal",
        "v_up",
        "v_down",
        "turn",
        "yaw_weight",
        "floor",
        "observed",
        "per_axis",
        "arrival_m",
    )
)
"""The 3-D controllers' parameter vector: gains, the demonstration's scales, the yaw weight, the observed limits'
floor, the two switches (observed limits, per-axis saturation) as 0 or 1, and the arrival radius."""


@dataclass(frozen=True)
class ActionScales3D:
    """The demonstration's speed scales: the limits of eq. 10's saturation and the error normalisation."""

    horizontal_m_s: float
    up_m_s: float
    down_m_s: float
    turn_rad_s: float

    @staticmethod
    def from_velocities(vel: np.ndarray, moving_m_s: float = 0.5, turning_rad_s: float = 0.1) -> ActionScales3D:
        """Scales from velocities ``(N, 4)``: high quantiles of each speed among the samples moving that way.

        Horizontal: the 0.9 quantile of the horizontal speed among samples faster than ``moving_m_s`` (the
        cruise speed, gusts aside). Climb, descent, turn: the 0.95 quantile among samples climbing, descending
        or turning (faster than ``moving_m_s`` or ``turning_rad_s``): an autopilot reaches its vertical limit
        only on steep legs, so the limit is the top of the distribution, not its middle. Floors keep a flight
        that never climbs (or turns) from dividing by nothing.
        """
        horizontal = np.hypot(vel[:, 0], vel[:, 1])
        vz, yaw_rate = vel[:, 2], np.abs(vel[:, 3])

        def scale(x: np.ndarray, quantile: float, floor: float) -> float:
            return max(floor, float(np.quantile(x, quantile))) if x.size else floor

        return ActionScales3D(
            horizontal_m_s=scale(horizontal[horizontal > moving_m_s], 0.9, 1.0),
            up_m_s=scale(vz[vz > moving_m_s], 0.95, 0.5),
            down_m_s=scale(-vz[vz < -moving_m_s], 0.95, 0.5),
            turn_rad_s=scale(yaw_rate[yaw_rate > turning_rad_s], 0.95, 0.3),
        )


@dataclass(frozen=True)
class Gains3D:
    """Gains of eq. 10 in 3-D."""

    position_gain_1_s: float = 2.0
    """Inside ``speed / gain`` of a subgoal (2.5 m at 5 m/s) the controller slows down toward it."""
    yaw_gain_1_s: float = 1.0
    yaw_weight: float = 1.0
    """Weight of the yaw-rate error relative to the velocity errors."""
    limits: str = "observed"
    """Saturation limits: ``"observed"`` (the demonstrated speed on each axis, floored) or ``"scale"`` (the
    demonstration's speed scales): see :func:`_limits`."""
    floor: float = 0.25
    """Floor of the observed limits, as a fraction of the demonstration's scales."""
    saturation: str = "axes"
    """``"axes"``: horizontal, climb and descent limits saturate separately (direction kept); ``"norm"``: the
    planar learner's rule, the speed saturated at the horizontal limit (for comparison only)."""
    arrival_m: float = 0.0
    """Within about this distance of a subgoal the horizontal and heading errors fade (by ``d^2 / (d^2 +
    arrival^2)``): a vehicle there has arrived, and how it turns toward the next waypoint (cutting the corner
    at cruise speed) says nothing against this subgoal; the climb still must head for the subgoal's height (0: no
    fading)."""

    def __post_init__(self) -> None:
        if self.limits not in ("observed", "scale"):
            raise ValueError(f"limits must be 'observed' or 'scale', got {self.limits!r}")
        if self.saturation not in ("axes", "norm"):
            raise ValueError(f"saturation must be 'axes' or 'norm', got {self.saturation!r}")


@dataclass(frozen=True)
class Lqr3DSettings:
    """Horizon, step and weights of the model-based controller (Bryson's rule: 1 / acceptable error^2)."""

    horizon_s: float = 0.8
    step_s: float = 0.05
    position_weight_m: float = 1.0
    speed_weight_m_s: float = 0.5
    tilt_weight_rad: float = 0.3
    yaw_weight_rad: float = 0.5
    rate_weight_rad_s: float = 2.0
    thrust_weight_n: float = 3.0


def _limits(a: ca.SX, p: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Saturation limits (horizontal, up, down, turn) for an observed action ``a``.

    With ``observed = 1`` (the default): each limit is the demonstrated speed along that axis (the
    translational ones floored at ``floor`` times the demonstration's scale), so only the direction (and the
    slow-down near the subgoal) is compared; with ``observed = 0`` ("scale"): the scales themselves.
    """
    observed, floor = p["observed"], p["floor"]
    speeds = (ca.sqrt(a[0] ** 2 + a[1] ** 2), ca.fmax(a[2], 0.0), ca.fmax(-a[2], 0.0))
    scales = (p["v_horizontal"], p["v_up"], p["v_down"])
    h, up, down = (
        observed * ca.fmax(v, floor * sc) + (1 - observed) * sc for v, sc in zip(speeds, scales, strict=True)
    )
    # not floored: a vehicle that is not turning says nothing about the heading it will want
    turn = observed * ca.fabs(a[3]) + (1 - observed) * p["turn"]
    return h, up, down, turn


def _saturated_direction(
    d: ca.SX, limit_h: ca.SX, limit_up: ca.SX, limit_down: ca.SX, gain: ca.SX | float, per_axis: ca.SX | float = 1.0
) -> ca.SX:
    """``d`` scaled by ``min(gain, limit_h/|d_h|, limit_v/|d_u|)``: each limit saturates, the direction is kept.

    With ``per_axis = 0``, the planar learner's rule instead: the norm saturated at ``limit_h`` alone (kept for
    the comparison in docs/learning3d.md; a climb is then predicted at the horizontal speed)."""
    dist_h = ca.sqrt(d[0] ** 2 + d[1] ** 2 + 1e-12)
    limit_v = ca.if_else(d[2] > 0, limit_up, limit_down)
    axes = ca.fmin(gain, ca.fmin(limit_h / dist_h, limit_v / (ca.fabs(d[2]) + 1e-9)))
    norm = ca.fmin(gain, limit_h / ca.sqrt(ca.sumsqr(d) + 1e-12))
    return d * (per_axis * axes + (1 - per_axis) * norm)


def _yaw_rate(s: ca.SX, g: ca.SX, p: dict[str, ca.SX], turn: ca.SX) -> ca.SX:
    return ca.fmin(ca.fmax(p["k_yaw"] * wrap_angle_sx(g[3] - s[3]), -turn), turn)


def _normalised_sq_error(s: ca.SX, a: ca.SX, g: ca.SX, a_cl: ca.SX, p: dict[str, ca.SX]) -> ca.SX:
    vertical = ca.fmax(p["v_up"], p["v_down"])
    d2 = ca.sumsqr(g[:3] - s[:3])
    arrived = d2 / (d2 + p["arrival_m"] ** 2 + 1e-12)  # 0 at the subgoal, 1 far from it
    return (
        arrived * ((a[0] - a_cl[0]) ** 2 + (a[1] - a_cl[1]) ** 2) / p["v_horizontal"] ** 2
        + ((a[2] - a_cl[2]) / vertical) ** 2
        + arrived * p["yaw_weight"] * ((a[3] - a_cl[3]) / p["turn"]) ** 2
    )


def _functions(
    name: str, s: ca.SX, a: ca.SX, g: ca.SX, p: ca.SX, P: dict[str, ca.SX], a_cl: ca.SX
) -> tuple[ca.Function, ca.Function]:
    action = ca.Function(f"{name}_action", [s, a, g, p], [a_cl], ["s", "v", "g", "p"], ["a_cl"])
    pair = ca.Function(
        f"{name}_pair", [s, a, g, p], [_normalised_sq_error(s, a, g, a_cl, P)], ["s", "a", "g", "p"], ["d2"]
    )
    return action, pair


@lru_cache(maxsize=4)
def proportional3d_functions() -> tuple[ca.Function, ca.Function]:
    """``(action(s, v, g, p), pair(s, a, g, p))`` of eq. 10 in 3-D; ``p`` as :data:`PARAMS`."""
    s, a, g = ca.SX.sym("s", 4), ca.SX.sym("a", 4), ca.SX.sym("g", 4)
    p, P = PARAMS.symbols()
    limit_h, limit_up, limit_down, turn = _limits(a, P)
    v = _saturated_direction(g[:3] - s[:3], limit_h, limit_up, limit_down, P["k_pos"], P["per_axis"])
    return _functions("p3", s, a, g, p, P, ca.vertcat(v, _yaw_rate(s, g, P, turn)))


def lqr3d_gain(settings: Lqr3DSettings, params: qm.Quad3DParams) -> np.ndarray:
    """LQR gain (4 x 16) on the model's tangent linearisation at hover (heading north)."""
    a_mat, b_mat = qm.tangent_linearization(qm.hover_state(p=params), qm.hover_input(params), params)
    st = settings
    q = np.concatenate(
        [
            np.full(3, st.position_weight_m),
            np.full(3, st.speed_weight_m_s),
            [st.tilt_weight_rad, st.tilt_weight_rad, st.yaw_weight_rad],
            np.full(3, st.rate_weight_rad_s),
            np.full(4, st.thrust_weight_n),
        ]
    )
    q_mat = np.diag(1.0 / q**2)
    r_mat = np.diag(np.full(4, 1.0 / st.thrust_weight_n**2))
    import scipy.linalg  # only the lqr controller needs it (0.3-0.8 s to import)

    p_mat = scipy.linalg.solve_continuous_are(a_mat, b_mat, q_mat, r_mat)
    return np.linalg.solve(r_mat, b_mat.T @ p_mat)


def cruise_ratios(gain: np.ndarray, settings: Lqr3DSettings, params: qm.Quad3DParams) -> tuple[float, float]:
    """Steady speed per metre of (held) position error under the LQR, horizontally and vertically.

    With the position error frozen at ``e`` the rest of the closed loop settles where its derivatives vanish;
    the velocity there is ``M e``. Saturating ``|e_h|`` at ``V_h / M_h`` makes the LQR cruise at ``V_h``.
    """
    a_mat, b_mat = qm.tangent_linearization(qm.hover_state(p=params), qm.hover_input(params), params)
    closed = a_mat - b_mat @ gain
    rest = np.arange(3, qm.N_TANGENT)
    ratios = []
    for axis in (0, 2):
        e = np.zeros(3)
        e[axis] = 1.0
        x_rest = np.linalg.solve(closed[np.ix_(rest, rest)], -closed[np.ix_(rest, np.arange(3))] @ e)
        ratios.append(abs(float(x_rest[axis])))  # velocity component along the error (rest[0:3] = velocity)
    return ratios[0], ratios[1]


@lru_cache(maxsize=4)
def lqr3d_functions(
    settings: Lqr3DSettings = Lqr3DSettings(), params: qm.Quad3DParams = qm.DEFAULT_PARAMS
) -> tuple[ca.Function, ca.Function]:
    """``(action(s, v, g, p), pair(s, a, g, p))`` of the model-based controller; ``p`` as :data:`PARAMS`."""
    s, a, g = ca.SX.sym("s", 4), ca.SX.sym("a", 4), ca.SX.sym("g", 4)
    p, P = PARAMS.symbols()
    gain = lqr3d_gain(settings, params)
    m_h, m_v = cruise_ratios(gain, settings, params)
    k_mat = ca.DM(gain)
    hover = ca.DM(qm.hover_input(params))
    # the LQR was designed heading north: work in the frame of the goal's heading (rotation about up)
    c, sn = ca.cos(g[3]), ca.sin(g[3])

    def heading_frame(v: ca.SX) -> ca.SX:
        return ca.vertcat(c * v[0] + sn * v[1], -sn * v[0] + c * v[1], v[2])

    x = ca.vertcat(s[0:3], a[0:3], ca.cos(s[3] / 2), 0, 0, ca.sin(s[3] / 2), ca.DM.zeros(3), hover)
    x_ref = ca.vertcat(g[0:3], ca.DM.zeros(3), ca.cos(g[3] / 2), 0, 0, ca.sin(g[3] / 2), ca.DM.zeros(3), hover)
    limit_h, limit_up, limit_down, turn = _limits(a, P)
    n_steps = max(1, round(settings.horizon_s / settings.step_s))
    dt = settings.horizon_s / n_steps
    for _ in range(n_steps):
        err = qm.tangent_error_expr(x, x_ref)
        e_pos = -_saturated_direction(-err[0:3], limit_h / m_h, limit_up / m_v, limit_down / m_v, 1.0, P["per_axis"])
        e_vel = err[3:6]
        e_att = ca.vertcat(err[6:8], ca.fmin(ca.fmax(err[8], -0.5), 0.5))
        err = ca.vertcat(heading_frame(e_pos), heading_frame(e_vel), e_att, err[9:])
        u = hover - ca.mtimes(k_mat, err)
        x = qm.rk4_expr(x, u, params, dt)
    return _functions("l3", s, a, g, p, P, ca.vertcat(x[qm.VEL], _yaw_rate(s, g, P, turn)))


def _parameters(gains: Gains3D, scales: ActionScales3D) -> np.ndarray:
    return PARAMS.values(
        {
            "k_pos": gains.position_gain_1_s,
            "k_yaw": gains.yaw_gain_1_s,
            "v_horizontal": scales.horizontal_m_s,
            "v_up": scales.up_m_s,
            "v_down": scales.down_m_s,
            "turn": scales.turn_rad_s,
            "yaw_weight": gains.yaw_weight,
            "floor": gains.floor,
            "observed": 1.0 if gains.limits == "observed" else 0.0,
            "per_axis": 1.0 if gains.saturation == "axes" else 0.0,
            "arrival_m": gains.arrival_m,
        }
    )


@dataclass(frozen=True)
class _Law3D:
    """What both 3-D controllers share: the gains, the scales."""

    frame: ClassVar[Frame] = FRAME_3D
    gains: Gains3D = field(default_factory=Gains3D)

    def action_scales(self, vel: np.ndarray) -> ActionScales3D:
        """The demonstration's horizontal, climb, descent and turn scales."""
        return ActionScales3D.from_velocities(vel)

    def parameters(self, scales: ActionScales3D) -> np.ndarray:
        """The parameter vector (:data:`PARAMS`)."""
        return _parameters(self.gains, scales)


@dataclass(frozen=True)
class Proportional3D(_Law3D):
    """Eq. 10 in 3-D: velocity toward the subgoal, each axis' limit saturating apart (the default)."""

    name: ClassVar[str] = "proportional"
    default_alpha: ClassVar[float] = 15.0
    default_outlier_nats: ClassVar[float] = 5.0
    """Both chosen on generated mission flights (tuning seeds, docs/learning3d.md): with the arrival fading and the
    floor the sampler's raw mode holds one partition per waypoint by itself."""

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """CasADi ``(action, pair)`` functions."""
        return proportional3d_functions()


@dataclass(frozen=True)
class Lqr3D(_Law3D):
    """The CasADi quadrotor model flown under an LQR from the observed state (module docstring)."""

    name: ClassVar[str] = "lqr"
    default_alpha: ClassVar[float] = 30.0
    default_outlier_nats: ClassVar[float] = 0.0
    """Not re-tuned for the one learner's sampler: its action errors are larger, a floor at 5 nats loses waypoints."""
    lqr: Lqr3DSettings = field(default_factory=Lqr3DSettings)

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """CasADi ``(action, pair)`` functions."""
        return lqr3d_functions(self.lqr)
