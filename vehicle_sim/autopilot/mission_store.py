"""Mission items as stored on the vehicle, and the checks an upload must pass.

ArduPilot layout: seq 0 is home (an uploaded seq 0 is accepted and not flown;
downloads return the live home there); flight items are seq 1..N-1. Items are
stored exactly as received (MISSION_ITEM floats are converted to the INT form
with x/y = degrees x 1e7), so a download returns what was uploaded.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.protocol.geodesy import Home, lat_to_north_m, lon_to_east_m
from vehicle_sim.protocol.mission_commands import (
    CMD_CONDITION_DELAY,
    CMD_CONDITION_DISTANCE,
    CMD_CONDITION_YAW,
    CMD_DO_FENCE_ENABLE,
    CMD_DO_LAND_START,
    CMD_DO_SET_HOME,
    CMD_NAV_ARC_WAYPOINT,
    CMD_NAV_DELAY,
    CMD_NAV_LOITER_TO_ALT,
    CMD_NAV_LOITER_TURNS,
    CMD_NAV_SPLINE_WAYPOINT,
    LOCATION_COMMANDS,
    ROI_COMMANDS,
    SUPPORTED_COMMANDS,
)
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_DO_JUMP,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_MISSION,
    FRAMES_AMSL,
    FRAMES_GLOBAL,
    FRAMES_TERRAIN,
    MissionItem,
)

C = mavlink
NON_LOCATION_FRAMES = FRAMES_GLOBAL | FRAMES_TERRAIN | {FRAME_MISSION}
LOCATION_FRAMES = FRAMES_GLOBAL | FRAMES_TERRAIN | {FRAME_MISSION}
"""Frames a location may be in: global AMSL (0, 5), above home (3, 6), above terrain (10, 11: the terrain is
flat at home's altitude here, so these are above home too); MISSION (2) as ArduPilot's ``AP_Mission`` takes it,
an absolute altitude (QGroundControl's old files put take-offs in it)."""

MAX_ITEMS = 1000
"""Storage limit (counting home); a larger MISSION_COUNT is answered MAV_MISSION_NO_SPACE."""
NORTH_TOLERANCE_M = 1.0
"""How far north/south of the flight line a location may be (covers float32 lat/lon of MISSION_ITEM)."""


@dataclass(frozen=True)
class Target:
    """Where a location item points (None: keep the current value); ``n_m`` is 0 without a position."""

    y_m: float | None
    z_m: float | None
    n_m: float = 0.0


def item_target(item: MissionItem, origin: Home, home_up_m: float = 0.0) -> Target:
    """Target of a location item: north and east offsets from lat, lon (of ``origin``); height above the
    origin from alt (AMSL frames less the origin's altitude; frames above home or above the flat terrain plus
    ``home_up_m``, home's height above the origin)."""
    y = lon_to_east_m(item.lon_deg, origin) if item.has_position else None
    n = lat_to_north_m(item.lat_deg, origin) if item.has_position else 0.0
    if math.isnan(item.z):
        z = None
    elif item.frame in FRAMES_AMSL or item.frame == FRAME_MISSION:
        z = item.z - origin.alt_m
    else:
        z = item.z + home_up_m
    return Target(y, z, n)


@dataclass(frozen=True)
class ParamRule:
    """A parameter an item needs: finite and within [lo, hi] (``integer``: a whole number), else INVALID_PARAMn."""

    index: int
    """1-4: param1..param4; 5: x; 7: z."""
    lo: float
    hi: float
    what: str
    integer: bool = False
    unset_ok: bool = False
    """NaN means "unset / default" (MAVLink) and is accepted."""


_INVALID = {
    1: mavlink.MAV_MISSION_INVALID_PARAM1,
    2: mavlink.MAV_MISSION_INVALID_PARAM2,
    3: mavlink.MAV_MISSION_INVALID_PARAM3,
    4: mavlink.MAV_MISSION_INVALID_PARAM4,
    5: mavlink.MAV_MISSION_INVALID_PARAM5_X,
    6: mavlink.MAV_MISSION_INVALID_PARAM6_Y,
    7: mavlink.MAV_MISSION_INVALID_PARAM7,
}
MAX_HOLD_S = 65535.0
"""Longest hold / loiter / attitude time (ArduPilot stores these in 16 bits)."""
MAX_CLIMB_M_S = 5.0
"""Largest NAV_ATTITUDE_TIME climb rate (x); the vehicle's thrust-to-weight is 1.9."""
ALT_LIMIT_M = 100_000.0
"""Any altitude beyond this is nonsense for this vehicle (the fence stops it far lower)."""

PARAM_RULES: dict[int, tuple[ParamRule, ...]] = {
    CMD_NAV_WAYPOINT: (
        ParamRule(1, 0.0, MAX_HOLD_S, "hold time"),
        ParamRule(2, 0.0, 1e6, "acceptance radius"),
        ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),
    ),
    CMD_NAV_LOITER_TIME: (
        ParamRule(1, 0.0, MAX_HOLD_S, "loiter time"),
        ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),
    ),
    CMD_NAV_LOITER_UNLIM: (ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),),
    CMD_NAV_TAKEOFF: (ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),),
    CMD_NAV_LAND: (ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),),
    CMD_NAV_ATTITUDE_TIME: (
        ParamRule(1, 0.0, MAX_HOLD_S, "time"),
        ParamRule(2, -180.0, 180.0, "roll"),
        ParamRule(3, 0.0, 0.0, "pitch (a planar vehicle cannot pitch)", unset_ok=True),
        ParamRule(5, -MAX_CLIMB_M_S, MAX_CLIMB_M_S, "climb rate"),
    ),
    CMD_DO_JUMP: (ParamRule(2, -1.0, 32767.0, "repeat count", integer=True),),
    CMD_DO_CHANGE_SPEED: (ParamRule(1, 0.0, 3.0, "speed type", integer=True),),
    CMD_NAV_LOITER_TURNS: (
        ParamRule(1, 0.0, 255.0, "turns"),
        ParamRule(3, -255.0, 255.0, "radius"),
        ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),
    ),
    CMD_NAV_SPLINE_WAYPOINT: (
        ParamRule(1, 0.0, MAX_HOLD_S, "hold time"),
        ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),
    ),
    CMD_NAV_LOITER_TO_ALT: (ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),),
    CMD_NAV_ARC_WAYPOINT: (
        ParamRule(1, -3600.0, 3600.0, "arc angle"),
        ParamRule(7, -ALT_LIMIT_M, ALT_LIMIT_M, "altitude"),
    ),
    CMD_NAV_DELAY: (ParamRule(1, -1.0, MAX_HOLD_S, "delay"),),
    CMD_CONDITION_DELAY: (ParamRule(1, 0.0, MAX_HOLD_S, "delay"),),
    CMD_CONDITION_DISTANCE: (ParamRule(1, 0.0, 1e6, "distance"),),
    CMD_CONDITION_YAW: (
        ParamRule(1, -1e6, 1e6, "heading"),  # any number of degrees, wrapped (ArduCopter turns 640 as 280)
        ParamRule(2, 0.0, 360.0, "turn rate", unset_ok=True),
        ParamRule(3, -1.0, 1.0, "direction", integer=True, unset_ok=True),
        ParamRule(4, 0.0, 1.0, "relative flag", integer=True, unset_ok=True),
    ),
    CMD_DO_SET_HOME: (ParamRule(1, 0.0, 1.0, "use current location", integer=True),),
    CMD_DO_FENCE_ENABLE: (ParamRule(1, 0.0, 2.0, "enable", integer=True),),
    C.MAV_CMD_DO_SET_SERVO: (
        ParamRule(1, 1.0, 32.0, "servo channel", integer=True),
        ParamRule(2, 0.0, 65535.0, "PWM", integer=True),
    ),
    C.MAV_CMD_DO_SET_RELAY: (
        ParamRule(1, 0.0, 15.0, "relay", integer=True),
        ParamRule(2, 0.0, 2.0, "relay state", integer=True),
    ),
}
"""What each supported command needs of its parameters (checked before its own special rules)."""


def _param(item: MissionItem, index: int) -> float:
    return float((item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z)[index - 1])


def check_rule(item: MissionItem, rule: ParamRule) -> tuple[int, str] | None:
    """The refusal (MAV_MISSION_INVALID_PARAMn, reason) if ``item`` breaks ``rule``, else None."""
    v = _param(item, rule.index)
    if math.isnan(v) and rule.unset_ok:
        return None
    if not math.isfinite(v):
        return _INVALID[rule.index], f"item {item.seq}: {rule.what} not finite"
    if not rule.lo <= v <= rule.hi or (rule.integer and v != int(v)):
        kind = "a whole number in" if rule.integer else "in"
        return _INVALID[rule.index], f"item {item.seq}: {rule.what} {v:g} not {kind} [{rule.lo:g}, {rule.hi:g}]"
    return None


def _check_position(item: MissionItem, home: Home, planar: bool) -> tuple[int, str] | None:
    if not -90.0 <= item.lat_deg <= 90.0:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {item.seq}: latitude out of range"
    if not -180.0 <= item.lon_deg <= 180.0:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y, f"item {item.seq}: longitude out of range"
    north = lat_to_north_m(item.lat_deg, home)
    if planar and abs(north) > NORTH_TOLERANCE_M:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {item.seq}: {north:.1f} m off the flight line"
    return None


def _ignores_position(item: MissionItem) -> bool:
    """An item whose x/y the vehicle does not fly to: ROI points (a place to look at: the planar vehicle may look
    anywhere), DO_LAND_START's marker, DO_SET_HOME with param1 = 1 (here)."""
    return item.command in ROI_COMMANDS | {CMD_DO_LAND_START} or (item.command == CMD_DO_SET_HOME and item.param1 == 1)


def validate_item(item: MissionItem, count: int, home: Home, planar: bool = True) -> tuple[int, str]:
    """MAV_MISSION_RESULT for one uploaded item of a ``count``-item mission, and a reason.

    Seq 0 (home) is accepted as is. Unknown commands -> UNSUPPORTED; location
    commands in a frame other than 0/3/5/6 (or non-location commands in a frame
    other than those and MISSION) -> UNSUPPORTED_FRAME; a needed parameter that is
    non-finite or out of range (:data:`PARAM_RULES`), a position off the flight
    line (``planar``: the planar vehicle's east axis through home), a jump to nowhere -> the matching
    INVALID_PARAMn.
    """
    ok = mavlink.MAV_MISSION_ACCEPTED, ""
    if item.seq == 0:
        return ok
    if item.command not in SUPPORTED_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED, f"item {item.seq}: command {item.command} not supported"
    frames = LOCATION_FRAMES if item.command in LOCATION_COMMANDS else NON_LOCATION_FRAMES
    if item.frame not in frames:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported"
    if item.command in LOCATION_COMMANDS and item.has_position and not _ignores_position(item):
        bad = _check_position(item, home, planar)
        if bad is not None:
            return bad
    if item.command == CMD_DO_JUMP and not (
        math.isfinite(item.param1)
        and 1 <= item.param1 < count
        and item.param1 == int(item.param1)
        and item.param1 != item.seq
    ):
        return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {item.seq}: jump target out of range"
    for rule in PARAM_RULES.get(item.command, ()):
        bad = check_rule(item, rule)
        if bad is not None:
            return bad
    if item.command == CMD_DO_CHANGE_SPEED and (
        not math.isfinite(item.param2) or (item.param2 < 0 and item.param2 not in (-1.0, -2.0))
    ):
        return mavlink.MAV_MISSION_INVALID_PARAM2, f"item {item.seq}: bad speed"
    return ok


def mission_id(items: tuple[MissionItem, ...]) -> int:
    """Opaque plan id (CRC-32 of the flight items, never 0) for MISSION_ACK / MISSION_CURRENT."""
    crc = 0
    for it in items[1:]:
        crc = zlib.crc32(
            repr((it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z)).encode(), crc
        )
    return crc or 1
