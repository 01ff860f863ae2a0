"""Pre-upload checks of a mission against the arena/geofence and what the vehicle supports."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from groundstation.mission.items import Mission
from vehicle_sim.protocol.geodesy import Home, deg_to_e7, horizontal_distance_m
from vehicle_sim.protocol.mission_item import (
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
    FRAMES_GLOBAL,
    MISSION_TYPE_MISSION,
    MissionItem,
    command_has_location,
    command_name,
)

SUPPORTED_COMMANDS = frozenset(
    {
        CMD_NAV_WAYPOINT,
        CMD_NAV_LOITER_UNLIM,
        CMD_NAV_LOITER_TIME,
        CMD_NAV_RETURN_TO_LAUNCH,
        CMD_NAV_LAND,
        CMD_NAV_TAKEOFF,
        CMD_DO_CHANGE_SPEED,
        CMD_NAV_ATTITUDE_TIME,
        CMD_DO_JUMP,
    }
)
"""Mission commands the bundled SITL executes (the design's list); the default vehicle capability set."""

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
    """Where the vehicle may fly: horizontal radius around home and altitude band above home (None: unlimited)."""

    fence_radius_m: float | None = None
    alt_max_m: float | None = None
    alt_min_m: float = 0.0
    """Lowest altitude above home any waypoint may have (the floor); NAV_LAND is exempt."""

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
        """Limits from vehicle parameters FENCE_RADIUS (m from home) and FENCE_ALT_MAX (m); missing/<=0: fallback."""
        fallback = fallback or cls()
        radius = params.get(FENCE_RADIUS_PARAM)
        alt_max = params.get(FENCE_ALT_MAX_PARAM)
        return cls(
            fence_radius_m=float(radius) if radius is not None and radius > 0 else fallback.fence_radius_m,
            alt_max_m=float(alt_max) if alt_max is not None and alt_max > 0 else fallback.alt_max_m,
            alt_min_m=fallback.alt_min_m,
        )


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _item_problems(
    item: MissionItem, home: Home, limits: ArenaLimits, supported: frozenset[int] | None, count: int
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
        if item.frame not in FRAMES_GLOBAL:
            return problems + [f"{where}: frame {item.frame} unsupported (use 6 GLOBAL_RELATIVE_ALT_INT)"]
        if not _finite(item.z):
            return problems + [f"{where}: altitude {item.z} is not finite"]
        if not (-900_000_000 <= item.x <= 900_000_000 and -1_800_000_000 <= item.y <= 1_800_000_000):
            return problems + [f"{where}: lat/lon {item.x}, {item.y} (1e-7 deg) out of range"]
        alt_m = item.alt_rel_m(home.alt_m)
        if item.command != CMD_NAV_LAND and alt_m < limits.alt_min_m:
            problems.append(f"{where}: altitude {alt_m:.3f} m below the minimum {limits.alt_min_m:.3f} m")
        if limits.alt_max_m is not None and alt_m > limits.alt_max_m:
            problems.append(f"{where}: altitude {alt_m:.3f} m above the fence ceiling {limits.alt_max_m:.3f} m")
        if item.command == CMD_NAV_TAKEOFF and not alt_m > 0:
            problems.append(f"{where}: takeoff altitude {alt_m:.3f} m must be above home")
        at_current_position = (
            item.x == 0 and item.y == 0 and (deg_to_e7(home.lat_deg), deg_to_e7(home.lon_deg)) != (0, 0)
        )
        if limits.fence_radius_m is not None and not at_current_position:
            dist_m = horizontal_distance_m(item.lat_deg, item.lon_deg, home)
            if dist_m > limits.fence_radius_m:
                problems.append(
                    f"{where}: {dist_m:.3f} m from home, outside the fence radius {limits.fence_radius_m:.3f} m"
                )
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
    problems = []
    for item in mission.items[1:]:
        problems.extend(_item_problems(item, home, limits, supported, len(mission)))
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
