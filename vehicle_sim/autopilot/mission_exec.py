"""Mission executor: runs the stored items in AUTO, one at a time, and reports progress.

Semantics (see docs/vehicle_sim.md): CMD_NAV_WAYPOINT flies upright to the point,
completes after holding ``param1`` s inside the acceptance radius (``param2``,
0 -> WPNAV_RADIUS); CMD_NAV_TAKEOFF climbs vertically to ``z``; CMD_NAV_LAND flies to
lat/lon (if given) and descends, disarming on touchdown; CMD_NAV_RETURN_TO_LAUNCH
is RTL; CMD_NAV_LOITER_TIME holds ``param1`` s; CMD_NAV_LOITER_UNLIM holds forever;
CMD_NAV_ATTITUDE_TIME (42703) holds roll ``param2`` deg exactly for ``param1`` s at
climb rate ``x`` m/s (altitude held at entry if 0), horizontal position not
controlled (ArduCopter semantics) - except that a roll within 10 deg of upright
or inverted with climb rate 0 is a hover the vehicle can hold in place, so it
holds the entry position on that branch (flipping there in the roll's
direction) and the roll is what position hold needs, within a few degrees; CMD_DO_CHANGE_SPEED and CMD_DO_JUMP act at once. MISSION_ITEM_REACHED is
sent when each item completes, the last one included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.mission_store import item_target
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.mission_commands import (
    CMD_NAV_ARC_WAYPOINT,
    CMD_NAV_LOITER_TO_ALT,
    CMD_NAV_LOITER_TURNS,
    CMD_NAV_SPLINE_WAYPOINT,
)
from vehicle_sim.protocol.mission_item import (
    CMD_DO_JUMP,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    MissionItem,
)

NO_MISSION = mavlink.MISSION_STATE_NO_MISSION
NOT_STARTED = mavlink.MISSION_STATE_NOT_STARTED
ACTIVE = mavlink.MISSION_STATE_ACTIVE
PAUSED = mavlink.MISSION_STATE_PAUSED
COMPLETE = mavlink.MISSION_STATE_COMPLETE


@dataclass
class ItemRun:
    """Progress of the item being executed."""

    seq: int
    start_t_s: float
    start_y_m: float
    start_z_m: float
    y_m: float = 0.0
    z_m: float = 0.0
    start_n_m: float = 0.0
    n_m: float = 0.0
    yaw_rad: float = math.nan
    """Heading to hold at a waypoint (param4); NaN: face the direction of travel."""
    reached_t_s: float | None = None
    phase: str = ""
    circle_rad: float = 0.0
    """LOITER_TURNS: angle flown round the circle so far (radians)."""
    circle_at_rad: float = 0.0
    """LOITER_TURNS: where on the circle the target is (bearing from the centre, radians)."""


@dataclass
class ConditionRun:
    """A CONDITION item in progress: its item and when it started."""

    seq: int
    start_t_s: float
    yaw_rad: float = math.nan
    """CONDITION_YAW: the heading to reach."""


@dataclass
class Mission:
    """The stored mission and where the executor is in it."""

    items: tuple[MissionItem, ...] = ()
    """All items, home at seq 0 (as uploaded; the live home replaces it on download)."""
    current: int = 0
    state: int = NO_MISSION
    plan_id: int = 0
    jumps_left: dict[int, int] = field(default_factory=dict)
    do_next: int | None = None
    """The next DO / CONDITION item to run while the current navigation item flies (None: all done)."""
    condition: ConditionRun | None = None
    """The condition the DO items wait for."""

    @property
    def n_flight(self) -> int:
        """Number of flight items (excluding home)."""
        return max(0, len(self.items) - 1)

    @property
    def total(self) -> int:
        """MISSION_CURRENT.total: items excluding home, UINT16_MAX when there is no mission."""
        return self.n_flight if self.n_flight > 0 else 65535

    def replace(self, items: tuple[MissionItem, ...], plan_id: int) -> None:
        """Swap in a newly accepted mission (or clear it with ``()``); nothing here can fail half-way."""
        jumps = jump_counters(items)
        self.items = items
        self.plan_id = plan_id if len(items) > 1 else 0
        self.current = 1 if len(items) > 1 else 0
        self.state = NOT_STARTED if len(items) > 1 else NO_MISSION
        self.jumps_left = jumps

    def reset_jumps(self) -> None:
        """Reload every CMD_DO_JUMP repeat counter from its item."""
        self.jumps_left = jump_counters(self.items)


def jump_counters(items: tuple[MissionItem, ...]) -> dict[int, int]:
    """Repeat counter of every CMD_DO_JUMP (-1 = forever); a count that is not a number (refused at upload
    anyway) counts as 0, never raises."""
    return {it.seq: int(it.param2) if math.isfinite(it.param2) else 0 for it in items[1:] if it.command == CMD_DO_JUMP}


def hold_time_s(item: MissionItem) -> float:
    """Hold / loiter time of an item, seconds (NAV_DELAY's delay in seconds; its time-of-day form is
    :func:`delay_s`)."""
    if item.command in (CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME, CMD_NAV_ATTITUDE_TIME, CMD_NAV_SPLINE_WAYPOINT):
        return max(0.0, item.param1) if math.isfinite(item.param1) else 0.0
    return 0.0


def delay_s(item: MissionItem, unix_s: float) -> float:
    """NAV_DELAY: param1 seconds, or with param1 = -1 until the UTC time of day param2:param3:param4 (hour,
    minute, second; NaN or negative fields count as 0), at most a day ahead."""
    if item.param1 >= 0:
        return float(item.param1)
    fields = [v if math.isfinite(v) and v >= 0 else 0.0 for v in (item.param2, item.param3, item.param4)]
    target = fields[0] * 3600.0 + fields[1] * 60.0 + fields[2]
    now = unix_s % 86400.0
    return (target - now) % 86400.0


def circle_radius_m(item: MissionItem) -> float:
    """LOITER_TURNS radius: |param3| metres, 0 -> ArduCopter's CIRCLE_RADIUS default of 10 m."""
    return abs(item.param3) if math.isfinite(item.param3) and item.param3 != 0 else DEFAULT_CIRCLE_RADIUS_M


DEFAULT_CIRCLE_RADIUS_M = 10.0


def acceptance_radius_m(item: MissionItem, default_m: float) -> float:
    """CMD_NAV_WAYPOINT param2 if positive, else the parameter default."""
    if item.command == CMD_NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 > 0:
        return float(item.param2)
    return default_m


GOTO_COMMANDS = frozenset(
    {
        CMD_NAV_WAYPOINT,
        CMD_NAV_LOITER_TIME,
        CMD_NAV_LOITER_UNLIM,
        CMD_NAV_LAND,
        CMD_NAV_LOITER_TURNS,
        CMD_NAV_SPLINE_WAYPOINT,
        CMD_NAV_LOITER_TO_ALT,
        CMD_NAV_ARC_WAYPOINT,
    }
)
"""Navigation items that fly to their location (lat = lon = 0: where the vehicle is; altitude 0: the altitude it
is at, as ArduCopter's ``ModeAuto::loc_from_cmd``)."""


def start_item(
    item: MissionItem, t_s: float, here_m: tuple[float, float, float], home: Home, home_up_m: float = 0.0
) -> ItemRun:
    """Begin executing ``item`` from the current position ``here_m`` (north, east, up of the origin ``home``;
    ``home_up_m``: the current home's height above it)."""
    n_m, y_m, z_m = here_m
    run = ItemRun(item.seq, t_s, y_m, z_m, y_m, z_m, start_n_m=n_m, n_m=n_m)
    if item.command in GOTO_COMMANDS:
        tgt = item_target(item, home, home_up_m)
        if tgt.y_m is not None:
            run.n_m, run.y_m = tgt.n_m, tgt.y_m
        keep_alt = tgt.z_m is None or (item.z == 0.0 and item.command != CMD_NAV_LAND)
        run.z_m = z_m if keep_alt or tgt.z_m is None else tgt.z_m  # keep_alt covers None; said again for mypy
    elif item.command == CMD_NAV_TAKEOFF:
        tgt = item_target(item, home, home_up_m)
        run.z_m = z_m if tgt.z_m is None else tgt.z_m
    if item.command in (CMD_NAV_WAYPOINT, CMD_NAV_SPLINE_WAYPOINT) and math.isfinite(item.param4):
        run.yaw_rad = math.radians(item.param4)
    if item.command == CMD_NAV_LAND:
        far = math.hypot(run.n_m - n_m, run.y_m - y_m) > 0.05
        run.phase = "approach" if far else "descend"
    return run
