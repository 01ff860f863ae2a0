"""The geofence of the FENCE_* parameters: a maximum height above home and a circle around home."""

from __future__ import annotations

import math

from vehicle_sim.autopilot.params import ParamStore

ALTITUDE, CIRCLE = "altitude", "circle"
FENCE_TYPE_ALT_MAX = 1
"""FENCE_TYPE bit: maximum altitude (ArduPilot's bit 0)."""
FENCE_TYPE_CIRCLE = 2
"""FENCE_TYPE bit: circle around home (ArduPilot's bit 1)."""


def fence_breach(params: ParamStore, y_m: float, z_m: float, n_m: float = 0.0) -> str:
    """Which enabled fence the point (y east, z up, n north, metres from home) is outside: ALTITUDE, CIRCLE or ""."""
    if not params["FENCE_ENABLE"]:
        return ""
    ftype = int(params["FENCE_TYPE"])
    if ftype & FENCE_TYPE_ALT_MAX and z_m > params["FENCE_ALT_MAX"]:
        return ALTITUDE
    if ftype & FENCE_TYPE_CIRCLE and math.hypot(n_m, y_m) > params["FENCE_RADIUS"]:
        return CIRCLE
    return ""
