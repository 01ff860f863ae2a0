"""Angle wrapping for CasADi expressions: the symbolic twin of :func:`vehicle_sim.protocol.angles.wrap_angle`,
used by the vehicle models, the SITL's inner loops and the ground station's controllers."""

from __future__ import annotations

from typing import TypeVar

import casadi as ca

Sym = TypeVar("Sym", ca.SX, ca.MX)
"""A CasADi symbolic expression type, SX or MX: one function serves either, returning the kind it is given."""


def wrap_angle_sx(theta: Sym) -> Sym:
    """The same wrap for CasADi expressions, as atan2(sin, cos): smooth, so it differentiates and code-generates
    (at exactly +-pi, floating point may give either end of the range)."""
    return ca.atan2(ca.sin(theta), ca.cos(theta))
