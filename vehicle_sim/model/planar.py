"""Planar variable-pitch quadrotor: the one symbolic model of the vehicle.

Written once in CasADi and used by the SITL's physics and autopilot and by the
ground station's model-based controller for action comparison.

Frame (see docs/architecture.md): ``y`` metres east, ``z`` metres up, ``theta``
radians of roll about the north axis, positive tilting thrust toward +y.
State ``x = (y, z, theta, vy, vz, omega, t1, t2)``: pose, its rates, and the two
rotor thrusts in newtons (first-order lag toward the commanded thrusts).
Input ``u = (t1_cmd, t2_cmd)``. Rotor 1 sits on the -y side, rotor 2 on the
+y side, so ``t1 > t2`` rolls positive. Each "rotor" of the planar model stands
for the pair of variable-pitch rotors on one side of a real quadrotor; both can
push either way (``[-thrust_max_n, thrust_max_n]``), which is what lets the
vehicle hover inverted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TypeVar

import casadi as ca
import numpy as np

STATE_NAMES: tuple[str, ...] = ("y", "z", "theta", "vy", "vz", "omega", "t1", "t2")
INPUT_NAMES: tuple[str, ...] = ("t1_cmd", "t2_cmd")
N_STATE = len(STATE_NAMES)
N_INPUT = len(INPUT_NAMES)

# Indices into the state vector, so callers never use magic numbers.
IY, IZ, ITHETA, IVY, IVZ, IOMEGA, IT1, IT2 = range(N_STATE)

_Sym = TypeVar("_Sym", ca.SX, ca.MX)


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of a ~0.85 kg variable-pitch quadrotor (Stingray-500 class).

    Values are representative of a 500 mm variable-pitch quadrotor: 0.85 kg
    all-up, rotor pairs 0.34 m apart, thrust-to-weight about 1.9 either way,
    pitch-servo/rotor response of about 40 ms.
    """

    mass_kg: float = 0.85
    """All-up mass."""
    arm_m: float = 0.17
    """Distance from the centre of mass to each side's thrust line."""
    inertia_kg_m2: float = 0.0075
    """Roll moment of inertia about the north axis."""
    thrust_max_n: float = 8.0
    """Thrust bound of each side, either direction (variable pitch)."""
    rotor_tau_s: float = 0.04
    """Time constant of the first-order lag from commanded to actual thrust."""
    drag_n_s_m: float = 0.12
    """Linear translational drag coefficient."""
    rot_drag_n_m_s: float = 0.002
    """Linear rotational damping coefficient."""
    gravity_m_s2: float = 9.80665
    """Standard gravity."""
    body_half_width_m: float = field(default=0.25)
    """Half the rotor-tip span, for drawing and ground-contact checks."""

    @property
    def hover_thrust_n(self) -> float:
        """Total thrust that balances gravity (either sign)."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def thrust_to_weight(self) -> float:
        """Maximum total thrust over weight."""
        return 2.0 * self.thrust_max_n / self.hover_thrust_n

    def as_vector(self) -> np.ndarray:
        """Parameters in the order :func:`dynamics_expr` expects."""
        return np.array(
            [
                self.mass_kg,
                self.arm_m,
                self.inertia_kg_m2,
                self.thrust_max_n,
                self.rotor_tau_s,
                self.drag_n_s_m,
                self.rot_drag_n_m_s,
                self.gravity_m_s2,
            ]
        )


DEFAULT_PARAMS = VehicleParams()


def dynamics_expr(x: _Sym, u: _Sym, p: VehicleParams) -> _Sym:
    """Symbolic state derivative ``xdot = f(x, u)`` of the airborne vehicle.

    Thrust commands are clipped to the rotor bounds here, so every user of the
    model (physics, autopilot, ground-station controller) sees the same
    saturation. Ground contact is not part of the smooth model; the SITL's
    physics applies it on top.
    """
    theta = x[ITHETA]
    t1, t2 = x[IT1], x[IT2]
    t1_cmd = ca.fmin(ca.fmax(u[0], -p.thrust_max_n), p.thrust_max_n)
    t2_cmd = ca.fmin(ca.fmax(u[1], -p.thrust_max_n), p.thrust_max_n)
    total = t1 + t2
    ay = total * ca.sin(theta) / p.mass_kg - p.drag_n_s_m * x[IVY] / p.mass_kg
    az = total * ca.cos(theta) / p.mass_kg - p.gravity_m_s2 - p.drag_n_s_m * x[IVZ] / p.mass_kg
    alpha = (p.arm_m * (t1 - t2) - p.rot_drag_n_m_s * x[IOMEGA]) / p.inertia_kg_m2
    return ca.vertcat(
        x[IVY],
        x[IVZ],
        x[IOMEGA],
        ay,
        az,
        alpha,
        (t1_cmd - t1) / p.rotor_tau_s,
        (t2_cmd - t2) / p.rotor_tau_s,
    )


def rk4_expr(x: ca.SX, u: ca.SX, p: VehicleParams, dt_s: float) -> ca.SX:
    """One classical Runge-Kutta step of :func:`dynamics_expr` with ``u`` held."""
    k1 = dynamics_expr(x, u, p)
    k2 = dynamics_expr(x + 0.5 * dt_s * k1, u, p)
    k3 = dynamics_expr(x + 0.5 * dt_s * k2, u, p)
    k4 = dynamics_expr(x + dt_s * k3, u, p)
    return x + (dt_s / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


@lru_cache(maxsize=8)
def dynamics_function(p: VehicleParams = DEFAULT_PARAMS) -> ca.Function:
    """``f(x[8], u[2]) -> xdot[8]`` as a CasADi Function."""
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    return ca.Function("planar_quad_f", [x, u], [dynamics_expr(x, u, p)], ["x", "u"], ["xdot"])


def hover_state(y_m: float, z_m: float, inverted: bool = False, p: VehicleParams = DEFAULT_PARAMS) -> np.ndarray:
    """Equilibrium state hovering at ``(y, z)``, upright or inverted."""
    x = np.zeros(N_STATE)
    x[IY], x[IZ] = y_m, z_m
    x[ITHETA] = math.pi if inverted else 0.0
    # Hover thrust must be corrected for the small drag-free equilibrium only.
    sign = -1.0 if inverted else 1.0
    x[IT1] = x[IT2] = sign * p.hover_thrust_n / 2.0
    return x


def linearize(x_eq: np.ndarray, u_eq: np.ndarray, p: VehicleParams = DEFAULT_PARAMS) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``(A, B)`` of the model at ``(x_eq, u_eq)``, by CasADi AD."""
    x = ca.SX.sym("x", N_STATE)
    u = ca.SX.sym("u", N_INPUT)
    f = dynamics_expr(x, u, p)
    jac = ca.Function("planar_quad_jacobians", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])
    a, b = jac(x_eq, u_eq)
    return np.asarray(a), np.asarray(b)
