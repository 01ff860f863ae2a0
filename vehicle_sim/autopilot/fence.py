"""The geofence as ArduCopter applies it (``libraries/AC_Fence/AC_Fence.cpp``, ``ArduCopter/fence.cpp``,
``ArduCopter/mode_rtl.cpp``): FENCE_ENABLE switches it, FENCE_TYPE's bits choose the parts, and RTL's return
altitude stays under the altitude fence.

FENCE_TYPE bits (ArduPilot's ``AC_FENCE_TYPE_*``): 1 maximum altitude (FENCE_ALT_MAX above home), 2 circle
(FENCE_RADIUS around home), 4 polygons and circles uploaded as MISSION_TYPE_FENCE
(:mod:`vehicle_sim.protocol.geofence`), 8 minimum altitude (FENCE_ALT_MIN; like ArduPilot's floor it is only
checked once the vehicle has climbed above it in this flight, and not while landing). Pure functions of the
parameters and the position (metres north, east of the vehicle's origin; altitude above home).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.protocol.geofence import NO_FENCE, LocalFence

ALTITUDE, CIRCLE, POLYGON, FLOOR = "altitude", "circle", "polygon", "floor"
FENCE_TYPE_ALT_MAX = 1
"""FENCE_TYPE bit: maximum altitude (ArduPilot's bit 0)."""
FENCE_TYPE_CIRCLE = 2
"""FENCE_TYPE bit: circle around home (ArduPilot's bit 1)."""
FENCE_TYPE_POLYGON = 4
"""FENCE_TYPE bit: the uploaded inclusion/exclusion polygons and circles (ArduPilot's bit 2)."""
FENCE_TYPE_ALT_MIN = 8
"""FENCE_TYPE bit: minimum altitude (ArduPilot's bit 3)."""
GIVE_UP_DISTANCE_M = 100.0
"""Beyond this far outside the fence ArduCopter lands instead of returning (``AC_FENCE_GIVE_UP_DISTANCE``)."""
LAND_ACTIONS = frozenset({2, 4, 5})
"""FENCE_ACTION values that land (2 LAND; 4 BRAKE or LAND and 5 SmartRTL or LAND: no BRAKE mode, no SmartRTL);
1 (RTL or LAND) and 3 (SmartRTL or RTL or LAND: there is no SmartRTL path here) return."""


@dataclass(frozen=True)
class Where:
    """A position the fence judges: metres north and east of the origin, altitude above home."""

    n_m: float
    e_m: float
    alt_m: float


def enabled_types(params: ParamStore) -> int:
    """The FENCE_TYPE bits in force (0 when FENCE_ENABLE is off)."""
    return int(params["FENCE_TYPE"]) if params["FENCE_ENABLE"] else 0


def fence_breach(
    params: ParamStore,
    where: Where,
    home_ne: tuple[float, float] = (0.0, 0.0),
    zones: LocalFence = NO_FENCE,
    floor: bool = False,
) -> str:
    """Which enabled part of the fence ``where`` is outside (ALTITUDE, FLOOR, CIRCLE, POLYGON) or "".

    ``home_ne``: home north/east of the origin (the circle's centre); ``zones``: the uploaded polygons and
    circles; ``floor``: the minimum altitude is armed (the vehicle has been above it)."""
    types = enabled_types(params)
    if types & FENCE_TYPE_ALT_MAX and where.alt_m > params["FENCE_ALT_MAX"]:
        return ALTITUDE
    if types & FENCE_TYPE_ALT_MIN and floor and where.alt_m < params["FENCE_ALT_MIN"]:
        return FLOOR
    if (
        types & FENCE_TYPE_CIRCLE
        and math.hypot(where.n_m - home_ne[0], where.e_m - home_ne[1]) > params["FENCE_RADIUS"]
    ):
        return CIRCLE
    if types & FENCE_TYPE_POLYGON and zones.breach(where.n_m, where.e_m):
        return POLYGON
    return ""


def breach_distance_m(params: ParamStore, kind: str, where: Where, home_ne: tuple[float, float]) -> float:
    """How far outside the breached part the vehicle is (0 for a polygon: ArduPilot returns from those)."""
    if kind == ALTITUDE:
        return where.alt_m - params["FENCE_ALT_MAX"]
    if kind == FLOOR:
        return params["FENCE_ALT_MIN"] - where.alt_m
    if kind == CIRCLE:
        return math.hypot(where.n_m - home_ne[0], where.e_m - home_ne[1]) - params["FENCE_RADIUS"]
    return 0.0


def breach_action(params: ParamStore, kind: str, where: Where, home_ne: tuple[float, float]) -> str:
    """What a new breach does: "report", "RTL" or "LAND" (FENCE_ACTION; LAND beyond GIVE_UP_DISTANCE_M)."""
    action = int(params["FENCE_ACTION"])
    if action == 0:
        return "report"
    if action in LAND_ACTIONS or breach_distance_m(params, kind, where, home_ne) > GIVE_UP_DISTANCE_M:
        return "LAND"
    return "RTL"


def rtl_return_alt_m(params: ParamStore, current_alt_m: float) -> float:
    """RTL's return altitude above home, as ``ModeRTL::compute_return_target``: RTL_ALT (at least 30 cm, as
    ArduCopter's RTL_ALT_MIN), capped at FENCE_ALT_MAX - FENCE_MARGIN when the altitude fence is enabled, never
    below the current altitude (RTL does not descend before it is home)."""
    target = params["RTL_ALT"] / 100.0
    if enabled_types(params) & FENCE_TYPE_ALT_MAX:
        target = min(target, params["FENCE_ALT_MAX"] - params["FENCE_MARGIN"])
    return max(target, current_alt_m)
