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

from vehicle_sim.geo import Home

NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
NAV_ATTITUDE_TIME = 42703
DO_JUMP = mavlink.MAV_CMD_DO_JUMP
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED

LOCATION_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF})
"""Commands whose x/y/z are a position."""
SUPPORTED_COMMANDS = LOCATION_COMMANDS | {NAV_RETURN_TO_LAUNCH, NAV_ATTITUDE_TIME, DO_JUMP, DO_CHANGE_SPEED}

FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL
FRAME_MISSION = mavlink.MAV_FRAME_MISSION
FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
NON_LOCATION_FRAMES = GLOBAL_FRAMES | {FRAME_MISSION}

MAX_ITEMS = 1000
"""Storage limit (counting home); a larger MISSION_COUNT is answered MAV_MISSION_NO_SPACE."""
NORTH_TOLERANCE_M = 1.0
"""How far north/south of the flight line a location may be (covers float32 lat/lon of MISSION_ITEM)."""


@dataclass(frozen=True)
class MissionItem:
    """One stored item, in MISSION_ITEM_INT form (x/y int32 = degrees x 1e7 for global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @classmethod
    def from_msg(cls, msg) -> MissionItem:
        """From a MISSION_ITEM_INT, or a legacy MISSION_ITEM (float x/y, scaled here)."""
        if msg.get_type() == "MISSION_ITEM":
            # MISSION_ITEM carries floats; convert as MAVProxy / ArduPilot do: degrees x 1e7 for
            # positions in global frames, metres x 1e4 in local frames, raw for non-positions.
            if int(msg.command) in LOCATION_COMMANDS and msg.frame in GLOBAL_FRAMES:
                x, y = _to_int(msg.x * 1e7), _to_int(msg.y * 1e7)
            elif int(msg.command) in LOCATION_COMMANDS and msg.frame != FRAME_MISSION:
                x, y = _to_int(msg.x * 1e4), _to_int(msg.y * 1e4)
            else:
                x, y = _to_int(msg.x), _to_int(msg.y)
        else:
            x, y = int(msg.x), int(msg.y)
        return cls(
            int(msg.seq), int(msg.frame), int(msg.command), int(msg.current), int(msg.autocontinue),
            float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
            x, y, float(msg.z), int(getattr(msg, "mission_type", 0) or 0),
        )

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def has_position(self) -> bool:
        """Location commands with lat = lon = 0 mean "here" (ArduPilot convention)."""
        return not (self.x == 0 and self.y == 0)


def _to_int(v: float) -> int:
    """Round to int32, saturating (NaN -> INT32_MAX, the MAVLink "unset")."""
    if not math.isfinite(v):
        return 2**31 - 1
    return int(max(-(2**31), min(2**31 - 1, round(v))))


@dataclass(frozen=True)
class Target:
    """Where a location item points, in the planar frame (None: keep the current value)."""

    y_m: float | None
    z_m: float | None


def item_target(item: MissionItem, home: Home) -> Target:
    """Planar target of a location item: east offset from lon, height above home from alt."""
    y = home.y_of_lon(item.lon_deg) if item.has_position else None
    if math.isnan(item.z):
        z = None
    elif item.frame in AMSL_FRAMES:
        z = item.z - home.alt_amsl_m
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
        if item.frame not in GLOBAL_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported"
        if item.has_position:
            if not -90.0 <= item.lat_deg <= 90.0:
                return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {item.seq}: latitude out of range"
            if not -180.0 <= item.lon_deg <= 180.0:
                return mavlink.MAV_MISSION_INVALID_PARAM6_Y, f"item {item.seq}: longitude out of range"
            north = home.north_of_lat(item.lat_deg)
            if abs(north) > NORTH_TOLERANCE_M:
                return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {item.seq}: {north:.1f} m off the flight line"
        if not math.isfinite(item.z):
            return mavlink.MAV_MISSION_INVALID_PARAM7, f"item {item.seq}: altitude not finite"
        if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and not (math.isfinite(item.param1) and item.param1 >= 0):
            return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {item.seq}: hold time must be >= 0"
        if item.command == NAV_WAYPOINT and not (math.isfinite(item.param2) and item.param2 >= 0):
            return mavlink.MAV_MISSION_INVALID_PARAM2, f"item {item.seq}: acceptance radius must be >= 0"
        return ok
    if item.frame not in NON_LOCATION_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported"
    if item.command == NAV_ATTITUDE_TIME:
        if not (math.isfinite(item.param1) and item.param1 >= 0):
            return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {item.seq}: time must be >= 0"
        if not (math.isfinite(item.param2) and abs(item.param2) <= 180.0):
            return mavlink.MAV_MISSION_INVALID_PARAM2, f"item {item.seq}: roll must be in [-180, 180]"
        if math.isfinite(item.param3) and item.param3 != 0.0:
            return mavlink.MAV_MISSION_INVALID_PARAM3, f"item {item.seq}: a planar vehicle cannot pitch"
    elif item.command == DO_JUMP:
        if not (math.isfinite(item.param1) and 1 <= item.param1 < count and item.param1 != item.seq):
            return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {item.seq}: jump target out of range"
    elif item.command == DO_CHANGE_SPEED:
        if not math.isfinite(item.param2) or (item.param2 < 0 and item.param2 not in (-1.0, -2.0)):
            return mavlink.MAV_MISSION_INVALID_PARAM2, f"item {item.seq}: bad speed"
    return ok


def mission_id(items: tuple[MissionItem, ...]) -> int:
    """Opaque plan id (CRC-32 of the flight items, never 0) for MISSION_ACK / MISSION_CURRENT."""
    crc = 0
    for it in items[1:]:
        crc = zlib.crc32(repr((it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z)).encode(), crc)
    return crc or 1


def home_item(home: Home) -> MissionItem:
    """Seq 0 as ArduPilot reports it: NAV_WAYPOINT at home, frame GLOBAL (altitude AMSL)."""
    return MissionItem(0, FRAME_GLOBAL, NAV_WAYPOINT, 1, 1, 0.0, 0.0, 0.0, 0.0,
                       _to_int(home.lat_deg * 1e7), _to_int(home.lon_deg * 1e7), home.alt_amsl_m, 0)
