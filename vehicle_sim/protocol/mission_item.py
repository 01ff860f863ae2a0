"""The mission item, as both ends of a MAVLink mission transfer hold it: the fields of MISSION_ITEM_INT.

Frames and command ids are pymavlink's ``ardupilotmega`` enums under short names. Legacy MISSION_ITEM
(float x/y) is converted the way ArduPilot, QGroundControl and MAVProxy do: degrees x 1e7 for a position in
a global frame, metres x 1e4 in a local frame, the raw value where params 5-6 are not a position; values
that do not fit an int32 (NaN, inf, out of range) saturate, so hostile input can never raise here.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import struct
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.protocol.geodesy import INT32_MAX, INT32_MIN, Home, deg_to_e7, e7_to_deg

FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL  # 0, altitude AMSL
FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED  # 1
FRAME_MISSION = mavlink.MAV_FRAME_MISSION  # 2, params 5-7 are not positions
FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT  # 3
FRAME_LOCAL_ENU = mavlink.MAV_FRAME_LOCAL_ENU  # 4
FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT  # 5
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # 6
FRAMES_AMSL = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
FRAMES_RELATIVE = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})
FRAMES_GLOBAL = FRAMES_AMSL | FRAMES_RELATIVE
FRAMES_TERRAIN = frozenset({mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
"""Altitude above terrain (10, 11): lat/lon x 1e7 like the other global frames."""
FRAMES_LOCAL_1E4 = frozenset(
    {
        FRAME_LOCAL_NED,
        FRAME_LOCAL_ENU,
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED,
        mavlink.MAV_FRAME_BODY_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_FRD,
        mavlink.MAV_FRAME_LOCAL_FRD,
        mavlink.MAV_FRAME_LOCAL_FLU,
    }
)
"""Local frames whose positions MISSION_ITEM_INT carries as metres x 1e4 (MAVLink spec)."""

CMD_NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT  # 16
CMD_NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM  # 17
CMD_NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME  # 19
CMD_NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH  # 20
CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND  # 21
CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF  # 22
CMD_DO_JUMP = mavlink.MAV_CMD_DO_JUMP  # 177
CMD_DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED  # 178
CMD_NAV_ATTITUDE_TIME = mavlink.MAV_CMD_NAV_ATTITUDE_TIME  # 42703 (ardupilotmega dialect)

MISSION_TYPE_MISSION = mavlink.MAV_MISSION_TYPE_MISSION  # 0


def command_name(command: int) -> str:
    """MAV_CMD name for a command id (or 'MAV_CMD_<id>' when the dialect does not know it)."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD_{command}"


def command_has_location(command: int) -> bool:
    """Whether params 5-7 of a command are a position, per the MAVLink XML (as MAVProxy decides); unknown: False."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is None:
        return False
    return bool(getattr(entry, "has_location", True))


def float32(value: float) -> float:
    """Round a Python float to the nearest float32, the precision of MAVLink float fields."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def same_float32(a: float, b: float) -> bool:
    """Equality at float32 precision, with NaN equal to NaN (NaN means 'unset' in MAVLink)."""
    fa, fb = float32(a), float32(b)
    if math.isnan(fa) or math.isnan(fb):
        return math.isnan(fa) and math.isnan(fb)
    return fa == fb


def saturate_int32(value: float) -> int:
    """Round to the nearest int32, saturating; NaN -> INT32_MAX (MAVLink's "unset" for int32 fields)."""
    if math.isnan(value):
        return INT32_MAX
    if math.isinf(value):
        return INT32_MAX if value > 0 else INT32_MIN
    return int(max(INT32_MIN, min(INT32_MAX, round(value))))


@dataclass(frozen=True)
class MissionItem:
    """One mission item exactly as MISSION_ITEM_INT carries it (x, y: degrees x 1e7 for global frames)."""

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
    mission_type: int = MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        for name in ("param1", "param2", "param3", "param4", "z"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type"):
            value = getattr(self, name)
            if isinstance(value, float):
                if not value.is_integer():
                    raise ValueError(f"mission item {name} must be an integer, got {value}")
                value = int(value)
            object.__setattr__(self, name, operator.index(value))  # plain int (numpy integers too)

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """From a MISSION_ITEM_INT, or a legacy MISSION_ITEM (float x/y scaled, see the module docstring)."""
        if msg.get_type() == "MISSION_ITEM":
            located = msg.frame != FRAME_MISSION and command_has_location(int(msg.command))
            scale = (
                (1e7 if msg.frame in FRAMES_GLOBAL | FRAMES_TERRAIN else 1e4 if msg.frame in FRAMES_LOCAL_1E4 else 1.0)
                if located
                else 1.0
            )
            x, y = saturate_int32(msg.x * scale), saturate_int32(msg.y * scale)
        else:
            x, y = int(msg.x), int(msg.y)
        return cls(
            int(msg.seq),
            int(msg.frame),
            int(msg.command),
            int(msg.current),
            int(msg.autocontinue),
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            x,
            y,
            float(msg.z),
            int(getattr(msg, "mission_type", 0) or 0),
        )

    def to_message(self, target_system: int, target_component: int, seq: int | None = None) -> Any:
        """MISSION_ITEM_INT carrying this item to a target (optionally renumbered)."""
        return mavlink.MAVLink_mission_item_int_message(
            target_system,
            target_component,
            self.seq if seq is None else seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x,
            self.y,
            self.z,
            self.mission_type,
        )

    def to_float_message(self, target_system: int, target_component: int) -> Any:
        """Legacy MISSION_ITEM (float x/y) carrying this item: the inverse of :meth:`from_message`'s scaling
        (degrees for a position in a global frame, metres in a local one, the raw value otherwise)."""
        scale = 1.0
        if self.has_location:
            scale = (
                1e7 if self.frame in FRAMES_GLOBAL | FRAMES_TERRAIN else 1e4 if self.frame in FRAMES_LOCAL_1E4 else 1.0
            )
        return mavlink.MAVLink_mission_item_message(
            target_system,
            target_component,
            self.seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x / scale,
            self.y / scale,
            self.z,
            self.mission_type,
        )

    @property
    def has_location(self) -> bool:
        """Whether x/y/z are a position (not frame MISSION, and a positional command per the XML)."""
        return self.frame != FRAME_MISSION and command_has_location(self.command)

    @property
    def has_position(self) -> bool:
        """A location with lat = lon = 0 means "here" (ArduPilot convention)."""
        return not (self.x == 0 and self.y == 0)

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (meaningful only when has_location)."""
        return e7_to_deg(self.x)

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (meaningful only when has_location)."""
        return e7_to_deg(self.y)

    @property
    def params(self) -> tuple[float, float, float, float]:
        """param1..param4."""
        return (self.param1, self.param2, self.param3, self.param4)

    def alt_rel_m(self, home_alt_m: float) -> float:
        """Altitude above home in metres, whatever the (global) frame."""
        if self.frame in FRAMES_AMSL:
            return self.z - home_alt_m
        return self.z

    def renumbered(self, seq: int) -> MissionItem:
        """The same item at another sequence number."""
        return dataclasses.replace(self, seq=seq)


def home_item(home: Home) -> MissionItem:
    """Item 0: home as ArduPilot stores and reports it (NAV_WAYPOINT, frame GLOBAL, altitude AMSL, current)."""
    return MissionItem(
        0,
        FRAME_GLOBAL,
        CMD_NAV_WAYPOINT,
        1,
        1,
        0.0,
        0.0,
        0.0,
        0.0,
        deg_to_e7(home.lat_deg),
        deg_to_e7(home.lon_deg),
        float(home.alt_m),
    )
