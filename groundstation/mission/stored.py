"""What an ArduPilot vehicle gives back for a mission item it stored, so a read-back check does not fail on it.

ArduPilot (``AP_Mission``) packs every item into a few bytes per command: it keeps some params, as integers
where its storage is an integer (a waypoint's hold time in whole seconds, a roll in whole degrees), keeps the
altitude in whole centimetres, and reads the rest back as 0 (a Copter waypoint's acceptance radius: Copter
uses ``WPNAV_RADIUS``). A vehicle that keeps every field at float32 (PX4, the bundled SITL) gives the item back
as sent. :func:`ardupilot_stored` models the first for the commands this ground station writes and the
common ones QGroundControl and Mission Planner write; a read-back item matches if it is the item as sent or
as ArduPilot stores it, field by field (:func:`groundstation.mission.items.item_differences`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.protocol.mission_item import MissionItem, command_has_location, float32

_UINT8, _INT8, _UINT16, _INT16 = (0, 255), (-128, 127), (0, 65535), (-32768, 32767)


def _int(value: float, bounds: tuple[int, int]) -> float:
    """A float param through a C integer field: truncated toward zero, then held in the field's range."""
    if not math.isfinite(value):
        return 0.0
    return float(min(max(math.trunc(float32(value)), bounds[0]), bounds[1]))


def _sign(value: float) -> float:
    """ArduPilot's loiter/yaw direction flag read back: -1 if negative, else +1."""
    return -1.0 if value < 0 else 1.0


def _waypoint(p: tuple[float, float, float, float], fixed_wing: bool) -> tuple[float, ...]:
    if fixed_wing:  # acceptance radius and pass-by distance in one byte each
        return 0.0, min(_int(p[1], _UINT16), 255.0), min(_int(p[2], _UINT16), 255.0), 0.0
    return _int(p[0], _UINT16), 0.0, 0.0, 0.0  # hold time only


def _stored_params(command: int, p: tuple[float, float, float, float], fixed_wing: bool) -> tuple[float, ...] | None:
    """Params 1-4 as ArduPilot reads a stored item back; None for a command not modelled here."""
    c = mavlink
    if command == c.MAV_CMD_NAV_WAYPOINT:
        return _waypoint(p, fixed_wing)
    if command in (c.MAV_CMD_NAV_TAKEOFF, c.MAV_CMD_NAV_SPLINE_WAYPOINT):
        return _int(p[0], _UINT16), 0.0, 0.0, 0.0
    if command == c.MAV_CMD_NAV_LAND:
        return _int(p[0], _UINT16), 0.0, 0.0, _sign(p[3])
    if command == c.MAV_CMD_NAV_RETURN_TO_LAUNCH or command == c.MAV_CMD_DO_LAND_START:
        return 0.0, 0.0, 0.0, 0.0
    if command == c.MAV_CMD_NAV_LOITER_UNLIM:
        return 0.0, 0.0, _sign(p[2]) * _int(abs(p[2]), _UINT16), 0.0
    if command == c.MAV_CMD_NAV_LOITER_TIME:
        return _int(p[0], _UINT16), 0.0, _sign(p[2]), 1.0 if p[3] > 0 else 0.0
    if command == c.MAV_CMD_NAV_ATTITUDE_TIME:
        return (
            _int(p[0], _UINT16),
            _int(p[1], _INT16) if abs(p[1]) <= 180 else 0.0,
            _int(p[2], _INT8) if abs(p[2]) <= 90 else 0.0,
            _int(p[3], _INT16) if -180 <= p[3] <= 360 else 0.0,
        )
    if command == c.MAV_CMD_DO_CHANGE_SPEED:
        return _int(p[0], _UINT8), float32(p[1]), _int(p[2], _INT8), 0.0
    if command == c.MAV_CMD_DO_JUMP:
        return _int(p[0], _UINT16), _int(p[1], _INT16), 0.0, 0.0
    if command == c.MAV_CMD_CONDITION_DELAY:
        return float32(p[0]), 0.0, 0.0, 0.0
    if command == c.MAV_CMD_DO_SET_SERVO:
        return _int(p[0], _UINT8), _int(p[1], _UINT16), 0.0, 0.0
    return None


def _stored_z(item: MissionItem) -> float:
    """A location's altitude as ArduPilot keeps it: float32 metres x 100 truncated to whole centimetres."""
    if not math.isfinite(item.z):
        return item.z
    return float32(math.trunc(float32(float32(item.z) * 100.0)) / 100.0)


def ardupilot_stored(item: MissionItem, *, fixed_wing: bool = False) -> MissionItem | None:
    """``item`` as an ArduPilot vehicle reads it back after storing it (module docstring); None where the
    command is not modelled (then only its command, frame and position can be compared)."""
    params = _stored_params(item.command, (item.param1, item.param2, item.param3, item.param4), fixed_wing)
    if params is None:
        return None
    fields: dict[str, Any] = dict(zip(("param1", "param2", "param3", "param4"), params, strict=True))  # floats
    if command_has_location(item.command):
        fields["z"] = _stored_z(item)
    return dataclasses.replace(item, **fields)


def is_fixed_wing(mav_type: int) -> bool:
    """Whether ArduPilot runs its Plane firmware for this MAV_TYPE (waypoints keep other params)."""
    return mav_type in (
        mavlink.MAV_TYPE_FIXED_WING,
        mavlink.MAV_TYPE_VTOL_DUOROTOR,
        mavlink.MAV_TYPE_VTOL_QUADROTOR,
        mavlink.MAV_TYPE_VTOL_TILTROTOR,
    )
