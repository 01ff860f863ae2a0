"""The geofence of the FENCE_* parameters: a maximum height above home and a circle around home."""

from __future__ import annotations

from vehicle_sim.autopilot.params import ParamStore

ALTITUDE, CIRCLE = "altitude", "circle"
FENCE_TYPE_ALT_MAX = 1
"""FENCE_TYPE bit: maximum altitude (ArduPilot's bit 0)."""
FENCE_TYPE_CIRCLE = 2
"""FENCE_TYPE bit: circle around home (ArduPilot's bit 1)."""


def fence_breach(params: ParamStore, y_m: float, z_m: float) -> str:
    """Which enabled fence the planar point (y east, z up, metres from home) is outside: ALTITUDE, CIRCLE or ""."""
    if not params["FENCE_ENABLE"]:
        return ""
    ftype = int(params["FENCE_TYPE"])
    if ftype & FENCE_TYPE_ALT_MAX and z_m > params["FENCE_ALT_MAX"]:
        return ALTITUDE
    if ftype & FENCE_TYPE_CIRCLE and abs(y_m) > params["FENCE_RADIUS"]:
        return CIRCLE
    return ""
