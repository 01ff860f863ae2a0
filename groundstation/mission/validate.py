"""Pre-upload checks of a mission against the vehicle's geofence, as ArduPilot (and PX4) apply theirs, and
against what the vehicle supports.

The fence is the vehicle's parameters (:meth:`ArenaLimits.from_params`): ArduPilot's FENCE_ENABLE and FENCE_TYPE
bits (1 maximum altitude FENCE_ALT_MAX, 2 circle FENCE_RADIUS, 4 polygons and circles, 8 minimum altitude
FENCE_ALT_MIN; ``libraries/AC_Fence``), or PX4's GF_ACTION / GF_MAX_HOR_DIST / GF_MAX_VER_DIST; with none of
those, the caller's fallback. ``--fence-radius`` / ``--fence-alt-max`` are the user's own limits, a cap applied
with the vehicle's (the smaller wins; they never lift the vehicle's). Only items the vehicle flies to are fenced
(:data:`~vehicle_sim.protocol.mission_commands.FENCED_COMMANDS`: an ROI is a place to look at). A refusal names
the item, the limit and the parameter to change.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from groundstation.mission.items import Mission
from vehicle_sim.protocol.geodesy import Home, deg_to_e7, horizontal_distance_m, horizontal_offset_m
from vehicle_sim.protocol.geofence import Fence, LocalFence
from vehicle_sim.protocol.mission_commands import FENCED_COMMANDS
from vehicle_sim.protocol.mission_commands import SUPPORTED_COMMANDS as VEHICLE_COMMANDS
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_DO_JUMP,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_MISSION,
    FRAMES_GLOBAL,
    FRAMES_TERRAIN,
    MISSION_TYPE_MISSION,
    MissionItem,
    command_has_location,
    command_name,
)

SUPPORTED_COMMANDS = VEHICLE_COMMANDS
"""Mission commands the bundled SITL executes (ArduCopter's set: :mod:`vehicle_sim.protocol.mission_commands`);
the default vehicle capability set."""
FENCE_TYPE_ALT_MAX, FENCE_TYPE_CIRCLE, FENCE_TYPE_POLYGON, FENCE_TYPE_ALT_MIN = 1, 2, 4, 8
"""ArduPilot's FENCE_TYPE bits (``AC_FENCE_TYPE_*``)."""
DEFAULT_FENCE_TYPE = FENCE_TYPE_ALT_MAX | FENCE_TYPE_CIRCLE | FENCE_TYPE_POLYGON
"""What a vehicle that reports FENCE_RADIUS but no FENCE_TYPE is taken to enforce (ArduCopter's default 7)."""

FLOAT32_MAX = 3.4028234663852886e38
"""Largest finite float32: MAVLink's float fields cannot carry more."""

FENCE_RADIUS_PARAM = "FENCE_RADIUS"
FENCE_ALT_MAX_PARAM = "FENCE_ALT_MAX"


class MissionRejected(Exception):
    """A mission failed validation; the message is one line with every reason."""

    def __init__(self, reasons: Iterable[str]) -> None:
        self.reasons = tuple(reasons)
        super().__init__("mission rejected: " + "; ".join(self.reasons))


@dataclass(frozen=True)
class ArenaLimits:
    """Where the vehicle may fly: horizontal radius around home and altitude band above home (None: unlimited),
    polygon/circle zones, and the parameter that sets each limit (named in refusals)."""

    fence_radius_m: float | None = None
    alt_max_m: float | None = None
    alt_min_m: float = 0.0
    """Lowest altitude above home any waypoint may have (the floor); NAV_LAND is exempt."""
    fence_alt_min_m: float | None = None
    """The minimum-altitude fence (ArduPilot FENCE_ALT_MIN with FENCE_TYPE bit 8): items after the take-off
    below it are refused (TAKEOFF and LAND are exempt, as the vehicle lets them through)."""
    zones: Fence = Fence()
    """Inclusion / exclusion polygons and circles (a plan's geoFence, uploaded with it)."""
    zones_enforced: bool = True
    """The vehicle enforces polygon / circle zones (ArduPilot FENCE_TYPE bit 4 with FENCE_ENABLE; PX4 always)."""
    radius_param: str = "FENCE_RADIUS"
    alt_max_param: str = "FENCE_ALT_MAX"
    alt_min_param: str = "FENCE_ALT_MIN"

    def __post_init__(self) -> None:
        for name in ("fence_radius_m", "alt_max_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value}")
        if not math.isfinite(self.alt_min_m):
            raise ValueError(f"alt_min_m must be finite, got {self.alt_min_m}")
        if self.alt_max_m is not None and self.alt_max_m <= self.alt_min_m:
            raise ValueError(f"alt_max_m {self.alt_max_m} must exceed alt_min_m {self.alt_min_m}")

    @classmethod
    def from_params(cls, params: Mapping[str, float], fallback: ArenaLimits | None = None) -> ArenaLimits:
        """The vehicle's fence from its parameters (module docstring); a limit it does not report, or reports as
        0 (ArduPilot's "none"), is the fallback's; a fence it switches off (FENCE_ENABLE 0, a FENCE_TYPE without
        the bit, PX4's GF_ACTION 0) is no limit at all."""
        fallback = fallback or cls()
        if any(name in params for name in PX4_FENCE_PARAMS):
            return _px4_limits(params, fallback)
        enabled = params.get("FENCE_ENABLE", 1) != 0
        types = int(params.get("FENCE_TYPE", DEFAULT_FENCE_TYPE)) if enabled else 0
        radius = params.get(FENCE_RADIUS_PARAM)
        alt_max = params.get(FENCE_ALT_MAX_PARAM)
        alt_min = params.get("FENCE_ALT_MIN")
        known = radius is not None or "FENCE_ENABLE" in params
        return cls(
            fence_radius_m=_limit(radius, types & FENCE_TYPE_CIRCLE, fallback.fence_radius_m, known),
            alt_max_m=_limit(alt_max, types & FENCE_TYPE_ALT_MAX, fallback.alt_max_m, known),
            alt_min_m=fallback.alt_min_m,
            fence_alt_min_m=float(alt_min) if alt_min is not None and types & FENCE_TYPE_ALT_MIN else None,
            zones=fallback.zones,
            zones_enforced=bool(types & FENCE_TYPE_POLYGON) or not known,
        )

    def capped(self, radius_m: float | None = None, alt_max_m: float | None = None) -> ArenaLimits:
        """These limits with the user's own (``--fence-radius`` / ``--fence-alt-max``) applied too: the smaller
        wins, and is the one a refusal names."""
        out = self
        if radius_m is not None and (out.fence_radius_m is None or radius_m < out.fence_radius_m):
            out = dataclasses.replace(out, fence_radius_m=radius_m, radius_param="--fence-radius")
        if alt_max_m is not None and (out.alt_max_m is None or alt_max_m < out.alt_max_m):
            out = dataclasses.replace(out, alt_max_m=alt_max_m, alt_max_param="--fence-alt-max")
        return out

    def with_zones(self, zones: Fence) -> ArenaLimits:
        """These limits with ``zones`` (the plan's geoFence, uploaded with the mission) checked too."""
        return dataclasses.replace(self, zones=zones)


PX4_FENCE_PARAMS = ("GF_ACTION", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST")
"""PX4's geofence: GF_ACTION 0 is "none" (no fence); GF_MAX_HOR_DIST / GF_MAX_VER_DIST 0 are "no limit"."""


def _limit(value: float | None, bit: int, fallback: float | None, known: bool) -> float | None:
    """One ArduPilot limit: the parameter when its bit is on and it is > 0; none when the vehicle says so."""
    if not known:
        return fallback
    if not bit:
        return None
    return float(value) if value is not None and value > 0 else fallback


def _px4_limits(params: Mapping[str, float], fallback: ArenaLimits) -> ArenaLimits:
    if params.get("GF_ACTION", 1) == 0:
        return ArenaLimits(alt_min_m=fallback.alt_min_m, zones=fallback.zones, zones_enforced=False)
    radius, alt = params.get("GF_MAX_HOR_DIST", 0), params.get("GF_MAX_VER_DIST", 0)
    return ArenaLimits(
        fence_radius_m=float(radius) if radius > 0 else None,
        alt_max_m=float(alt) if alt > 0 else None,
        alt_min_m=fallback.alt_min_m,
        zones=fallback.zones,
        radius_param="GF_MAX_HOR_DIST",
        alt_max_param="GF_MAX_VER_DIST",
    )


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _item_problems(
    item: MissionItem,
    home: Home,
    limits: ArenaLimits,
    supported: frozenset[int] | None,
    count: int,
    zones: LocalFence | None = None,
) -> list[str]:
    where = f"item {item.seq} ({command_name(item.command)})"
    if supported is not None and item.command not in supported:
        return [f"{where}: command {item.command} not supported by the vehicle"]
    problems = []
    if item.mission_type != MISSION_TYPE_MISSION:
        problems.append(f"{where}: mission_type {item.mission_type} is not a mission item")
    if any(math.isinf(p) for p in item.params) or math.isnan(item.param1) or math.isnan(item.param2):
        problems.append(f"{where}: params must be finite (NaN allowed only in param3/param4), got {item.params}")
    elif any(abs(v) > FLOAT32_MAX for v in (*item.params, item.z) if math.isfinite(v)):
        problems.append(
            f"{where}: params and altitude must fit a float32 (|value| <= {FLOAT32_MAX:.4g}), "
            f"got {item.params} and {item.z}"
        )
    positional = command_has_location(item.command)
    if positional:
        if item.frame not in FRAMES_GLOBAL | FRAMES_TERRAIN | {FRAME_MISSION}:
            return problems + [f"{where}: frame {item.frame} unsupported (use 6 GLOBAL_RELATIVE_ALT_INT)"]
        if not _finite(item.z):
            return problems + [f"{where}: altitude {item.z} is not finite"]
        if not (-900_000_000 <= item.x <= 900_000_000 and -1_800_000_000 <= item.y <= 1_800_000_000):
            return problems + [f"{where}: lat/lon {item.x}, {item.y} (1e-7 deg) out of range"]
        if item.command in FENCED_COMMANDS:
            problems.extend(_fence_problems(item, where, home, limits, zones))
    elif item.frame not in FRAMES_GLOBAL | {FRAME_MISSION}:
        problems.append(f"{where}: frame {item.frame} unsupported (use 2 MISSION)")
    if item.command in (CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME) and item.param1 < 0:
        problems.append(f"{where}: hold time {item.param1} s must be >= 0")
    if item.command == CMD_NAV_WAYPOINT and item.param2 < 0:
        problems.append(f"{where}: acceptance radius {item.param2} m must be >= 0")
    if item.command == CMD_NAV_ATTITUDE_TIME:
        if not 0 <= item.param1 <= 65535:
            problems.append(f"{where}: hold time {item.param1} s outside [0, 65535]")
        if not abs(item.param2) <= 180:
            problems.append(f"{where}: roll {item.param2} deg outside [-180, 180]")
    if item.command == CMD_DO_JUMP and not (
        item.param1.is_integer()
        and 1 <= item.param1 < count
        and item.param1 != item.seq
        and item.param2.is_integer()
        and item.param2 >= -1
    ):
        problems.append(
            f"{where}: jump to item {item.param1:g} (repeat {item.param2:g}) is not a jump to another "
            f"item 1..{count - 1}, repeated -1 (forever) or more times"
        )
    if item.command == CMD_DO_CHANGE_SPEED and not (item.param2 > 0 or item.param2 in (-1.0, -2.0)):
        problems.append(f"{where}: speed {item.param2} m/s must be > 0 (or -1/-2)")
    return problems


def _fence_problems(
    item: MissionItem, where: str, home: Home, limits: ArenaLimits, zones: LocalFence | None
) -> list[str]:
    """Why an item the vehicle flies to is outside the fence (module docstring), naming the parameter."""
    problems = []
    # MAV_FRAME_MISSION on a location: an absolute altitude, as ArduPilot's AP_Mission reads it
    alt_m = item.z - home.alt_m if item.frame == FRAME_MISSION else item.alt_rel_m(home.alt_m)
    if item.command != CMD_NAV_LAND and alt_m < limits.alt_min_m:
        problems.append(f"{where}: altitude {alt_m:.3f} m below the minimum {limits.alt_min_m:.3f} m")
    if (
        limits.fence_alt_min_m is not None
        and item.command not in (CMD_NAV_LAND, CMD_NAV_TAKEOFF)
        and alt_m < limits.fence_alt_min_m
    ):
        problems.append(
            f"{where}: altitude {alt_m:.3f} m below the minimum-altitude fence {limits.fence_alt_min_m:.3f} m "
            f"({limits.alt_min_param}; or clear FENCE_TYPE bit 8)"
        )
    if limits.alt_max_m is not None and alt_m > limits.alt_max_m:
        problems.append(
            f"{where}: altitude {alt_m:.3f} m above the fence ceiling {limits.alt_max_m:.3f} m ({limits.alt_max_param})"
        )
    if item.command == CMD_NAV_TAKEOFF and not alt_m > 0:
        problems.append(f"{where}: takeoff altitude {alt_m:.3f} m must be above home")
    at_current_position = item.x == 0 and item.y == 0 and (deg_to_e7(home.lat_deg), deg_to_e7(home.lon_deg)) != (0, 0)
    if at_current_position:
        return problems
    if limits.fence_radius_m is not None:
        dist_m = horizontal_distance_m(item.lat_deg, item.lon_deg, home)
        if dist_m > limits.fence_radius_m:
            problems.append(
                f"{where}: {dist_m:.3f} m from home, outside the fence radius {limits.fence_radius_m:.3f} m "
                f"({limits.radius_param})"
            )
    if zones is not None and not zones.empty:
        zone = zones.breach(*horizontal_offset_m(item.lat_deg, item.lon_deg, home))
        if zone:
            problems.append(f"{where}: outside the geofence's {zone} (the plan's geoFence; FENCE_TYPE bit 4)")
    return problems


def mission_problems(
    mission: Mission,
    limits: ArenaLimits,
    supported_commands: Iterable[int] | None = SUPPORTED_COMMANDS,
    home: Home | None = None,
) -> list[str]:
    """Every reason the mission must not be uploaded (empty list: fine); home defaults to the mission's item 0.
    ``supported_commands`` None: any command (the vehicle answers for what it cannot do)."""
    if len(mission) == 0:
        return ["mission has no items (item 0 must be home)"]
    first = mission.items[0]
    if first.command != CMD_NAV_WAYPOINT or first.frame not in FRAMES_GLOBAL:
        return [
            f"item 0 must be the home position (NAV_WAYPOINT in a global frame), got "
            f"{command_name(first.command)} frame {first.frame}"
        ]
    if len(mission) == 1:
        return ["mission has no items after home"]
    try:
        home = home or mission.home
    except ValueError as exc:
        return [f"item 0 (home): {exc}"]
    supported = None if supported_commands is None else frozenset(supported_commands)
    zones = LocalFence.of(limits.zones, home) if limits.zones_enforced and not limits.zones.empty else None
    problems = []
    for item in mission.items[1:]:
        problems.extend(_item_problems(item, home, limits, supported, len(mission), zones))
    return problems


def validate_mission(
    mission: Mission,
    limits: ArenaLimits,
    supported_commands: Iterable[int] | None = SUPPORTED_COMMANDS,
    home: Home | None = None,
) -> None:
    """Raise MissionRejected naming every problem, or return if the mission may be uploaded."""
    problems = mission_problems(mission, limits, supported_commands, home)
    if problems:
        raise MissionRejected(problems)
