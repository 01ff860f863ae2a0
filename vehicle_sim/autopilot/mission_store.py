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

from vehicle_sim.model.geodesy import Home, lat_to_north_m, lon_to_east_m
from vehicle_sim.model.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_DO_JUMP,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_MISSION,
    FRAMES_AMSL,
    FRAMES_GLOBAL,
    MissionItem,
)

LOCATION_COMMANDS = frozenset({CMD_NAV_WAYPOINT, CMD_NAV_LOITER_UNLIM, CMD_NAV_LOITER_TIME, CMD_NAV_LAND, CMD_NAV_TAKEOFF})
"""Commands whose x/y/z are a position."""
SUPPORTED_COMMANDS = LOCATION_COMMANDS | {CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_ATTITUDE_TIME, CMD_DO_JUMP, CMD_DO_CHANGE_SPEED}

NON_LOCATION_FRAMES = FRAMES_GLOBAL | {FRAME_MISSION}

MAX_ITEMS = 1000
"""Storage limit (counting home); a larger MISSION_COUNT is answered MAV_MISSION_NO_SPACE."""
NORTH_TOLERANCE_M = 1.0
"""How far north/south of the flight line a location may be (covers float32 lat/lon of MISSION_ITEM)."""


@dataclass(frozen=True)
class Target:
    """Where a location item points, in the planar frame (None: keep the current value)."""

    y_m: float | None
    z_m: float | None


def item_target(item: MissionItem, home: Home) -> Target:
    """Planar target of a location item: east offset from lon, height above home from alt."""
    y = lon_to_east_m(item.lon_deg, home) if item.has_position else None
    if math.isnan(item.z):
        z = None
    elif item.frame in FRAMES_AMSL:
        z = item.z - home.alt_m
    else:
        z = item.z
    return Target(y, z)


def validate_item(item: MissionItem, count: int, home: Home) -> tuple[int, str]:
    """MAV_MISSION_RESULT for one uploaded item of a ``count``-item mission, and a reason.

    Seq 0 (home) is accepted as is. Unknown commands -> UNSUPPORTED; location
    commands in a frame other than 0/3/5/6 (or non-location commands in a frame
    other than those and MISSION) -> UNSUPPORTED_FRAME; out-of-range or
    unflyable parameters -> the matching INVALID_PARAMn.
    """
    ok = mavlink.MAV_MISSION_ACCEPTED, ""
    if item.seq == 0:
        return ok
    if item.command not in SUPPORTED_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED, f"item {item.seq}: command {item.command} not supported"
    if item.command in LOCATION_COMMANDS:
        if item.frame not in FRAMES_GLOBAL:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported"
        if item.has_position:
            if not -90.0 <= item.lat_deg <= 90.0:
                return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {item.seq}: latitude out of range"
            if not -180.0 <= item.lon_deg <= 180.0:
                return mavlink.MAV_MISSION_INVALID_PARAM6_Y, f"item {item.seq}: longitude out of range"
            north = lat_to_north_m(item.lat_deg, home)
            if abs(north) > NORTH_TOLERANCE_M:
                return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {item.seq}: {north:.1f} m off the flight line"
        if not math.isfinite(item.z):
            return mavlink.MAV_MISSION_INVALID_PARAM7, f"item {item.seq}: altitude not finite"
        if item.command in (CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME) and not (math.isfinite(item.param1) and item.param1 >= 0):
            return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {item.seq}: hold time must be >= 0"
        if item.command == CMD_NAV_WAYPOINT and not (math.isfinite(item.param2) and item.param2 >= 0):
            return mavlink.MAV_MISSION_INVALID_PARAM2, f"item {item.seq}: acceptance radius must be >= 0"
        return ok
    if item.frame not in NON_LOCATION_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported"
    if item.command == CMD_NAV_ATTITUDE_TIME:
        if not (math.isfinite(item.param1) and item.param1 >= 0):
            return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {item.seq}: time must be >= 0"
        if not (math.isfinite(item.param2) and abs(item.param2) <= 180.0):
            return mavlink.MAV_MISSION_INVALID_PARAM2, f"item {item.seq}: roll must be in [-180, 180]"
        if math.isfinite(item.param3) and item.param3 != 0.0:
            return mavlink.MAV_MISSION_INVALID_PARAM3, f"item {item.seq}: a planar vehicle cannot pitch"
    elif item.command == CMD_DO_JUMP:
        if not (math.isfinite(item.param1) and 1 <= item.param1 < count and item.param1 != item.seq):
            return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {item.seq}: jump target out of range"
    elif item.command == CMD_DO_CHANGE_SPEED:
        if not math.isfinite(item.param2) or (item.param2 < 0 and item.param2 not in (-1.0, -2.0)):
            return mavlink.MAV_MISSION_INVALID_PARAM2, f"item {item.seq}: bad speed"
    return ok


def mission_id(items: tuple[MissionItem, ...]) -> int:
    """Opaque plan id (CRC-32 of the flight items, never 0) for MISSION_ACK / MISSION_CURRENT."""
    crc = 0
    for it in items[1:]:
        crc = zlib.crc32(repr((it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z)).encode(), crc)
    return crc or 1
