"""MAVLink mission model (wire-level items) and the encoding of learned subgoals as a mission."""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.learning.subgoals import Subgoal
from groundstation.mission.stored import ardupilot_stored
from vehicle_sim.protocol.angles import wrap_angle
from vehicle_sim.protocol.geodesy import (
    DEFAULT_HOME,
    E7,
    Home,
    deg_to_e7,
    e7_to_deg,
    east_to_lon_deg,
    global_to_planar,
    lat_to_north_m,
)
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MissionItem,
    command_has_location,
    command_name,
    float32,
    home_item,
    same_float32,
)

SPEED_TYPE_GROUND = 1
"""DO_CHANGE_SPEED param1: ground speed."""
THROTTLE_NO_CHANGE = -1.0
"""DO_CHANGE_SPEED param3: leave throttle unchanged."""

ON_FLOOR_M = 0.15
"""A subgoal lower than this above home is on the floor: a place the vehicle was picked up, set down or touched
down, not a waypoint (:func:`subgoals_to_mission`)."""
MIN_TAKEOFF_ALT_M = 0.5
"""Default takeoff altitude is the first waypoint's altitude, but never below this."""


@dataclass(frozen=True)
class Mission:
    """A whole mission as the vehicle stores it: item 0 is home (ArduPilot convention), seq == index."""

    items: tuple[MissionItem, ...]
    provenance: dict | None = dataclasses.field(default=None, compare=False)
    """How the mission was learned (:mod:`groundstation.mission.provenance`), when it was; not part of what the
    vehicle stores, so not compared."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "items", tuple(self.items))
        for index, item in enumerate(self.items):
            if item.seq != index:
                raise ValueError(f"mission item at index {index} has seq {item.seq}")

    @classmethod
    def from_items(cls, items: Sequence[MissionItem]) -> Mission:
        """Build a mission from items in order, renumbering seq 0..n-1."""
        return cls(tuple(item.renumbered(i) for i, item in enumerate(items)))

    def __len__(self) -> int:
        return len(self.items)

    @property
    def home(self) -> Home:
        """Home position from item 0 (its altitude is AMSL for frames 0/5, as ArduPilot writes it)."""
        if not self.items:
            raise ValueError("empty mission has no home item")
        item = self.items[0]
        return Home(item.lat_deg, item.lon_deg, item.z)


class EndAction(str, enum.Enum):  # noqa: UP042 - str() and format() of its members as they were
    """What the vehicle does after the last subgoal."""

    LAND = "land"
    HOLD = "hold"
    RTL = "rtl"


@dataclass(frozen=True)
class MissionOptions:
    """How subgoals become mission items."""

    takeoff_alt_m: float | None = None
    """Takeoff altitude above home; None: the first waypoint's altitude, at least MIN_TAKEOFF_ALT_M."""
    hold_s: float = 1.0
    """NAV_WAYPOINT param1: time to hold at each subgoal."""
    acceptance_radius_m: float = 0.15
    """NAV_WAYPOINT param2: the subgoal counts as reached inside this sphere."""
    attitude_threshold_rad: float = math.radians(20.0)
    """A subgoal with |theta| above this gets a NAV_ATTITUDE_TIME item after its waypoint."""
    attitude_hold_s: float = 2.0
    """NAV_ATTITUDE_TIME param1: how long to hold the subgoal's roll (the item's timer includes the flip onto it,
    as ArduPilot's does; 2 s leaves the SITL about 1.3 s inverted back at the subgoal)."""
    end_action: EndAction = EndAction.LAND
    """land below the last subgoal (default), hold there (NAV_LOITER_UNLIM), or return to launch."""
    cruise_speed_m_s: float | None = None
    """If set, a DO_CHANGE_SPEED (ground speed) item after takeoff."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "end_action", EndAction(self.end_action))
        checks = [
            (
                self.takeoff_alt_m is None or (math.isfinite(self.takeoff_alt_m) and self.takeoff_alt_m > 0),
                f"takeoff altitude must be > 0 m, got {self.takeoff_alt_m}",
            ),
            (math.isfinite(self.hold_s) and self.hold_s >= 0, f"hold time must be >= 0 s, got {self.hold_s}"),
            (
                math.isfinite(self.acceptance_radius_m) and self.acceptance_radius_m > 0,
                f"acceptance radius must be > 0 m, got {self.acceptance_radius_m}",
            ),
            (
                math.isfinite(self.attitude_threshold_rad) and 0 <= self.attitude_threshold_rad < math.pi,
                f"attitude threshold must be in [0, pi) rad, got {self.attitude_threshold_rad}",
            ),
            (
                math.isfinite(self.attitude_hold_s) and 0 <= self.attitude_hold_s <= 65535,
                f"attitude hold must be in [0, 65535] s, got {self.attitude_hold_s}",
            ),
            (
                self.cruise_speed_m_s is None or (math.isfinite(self.cruise_speed_m_s) and self.cruise_speed_m_s > 0),
                f"cruise speed must be > 0 m/s, got {self.cruise_speed_m_s}",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)


def position_item(command: int, params: tuple[float, float, float, float], x: int, y: int, z: float) -> MissionItem:
    """A located item in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (x, y: degrees x 1e7; z: metres above home)."""
    return MissionItem(
        0, FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1, *params, x, y, float(z)
    )  # params made float there


def mission_frame_item(command: int, params: tuple[float, float, float, float]) -> MissionItem:
    """An item without a location (MAV_FRAME_MISSION)."""
    return MissionItem(0, FRAME_MISSION, command, 0, 1, *params, 0, 0, 0.0)  # params made float there


def checked_visits(sequence: Sequence[int], n_subgoals: int, home: Home) -> Home:
    """Home as it will be on the wire (1e-7 degrees), after checking that ``sequence`` names subgoals that exist
    (ValueError otherwise): the start of every subgoal encoder."""
    if not sequence:
        raise ValueError("no subgoal visits to turn into a mission (empty sequence)")
    for index in sequence:
        if not 0 <= index < n_subgoals:
            raise ValueError(f"sequence refers to subgoal {index}, but there are {n_subgoals} subgoals")
    return Home(e7_to_deg(deg_to_e7(home.lat_deg)), e7_to_deg(deg_to_e7(home.lon_deg)), home.alt_m)


def subgoals_to_mission(
    subgoals: Sequence[Subgoal],
    sequence: Sequence[int],
    home: Home = DEFAULT_HOME,
    options: MissionOptions | None = None,
) -> Mission:
    """Home, takeoff, [speed], one waypoint per visit (+ attitude hold if not level), end action. Visits on the
    floor (below :data:`ON_FLOOR_M`) are no waypoints: the last one is where the demonstrator set the vehicle
    down (the LAND goes there), the others where it was picked up or touched the floor, which the mission's own
    take-off and landing stand for."""
    options = options or MissionOptions()
    home = checked_visits(sequence, len(subgoals), home)
    lat_e7 = deg_to_e7(home.lat_deg)
    lon_home_e7 = deg_to_e7(home.lon_deg)
    visits = list(sequence)
    set_down = subgoals[visits.pop()] if len(visits) > 1 and subgoals[visits[-1]].up_m < ON_FLOOR_M else None
    visits = [k for k in visits if subgoals[k].up_m >= ON_FLOOR_M] or visits[:0]
    takeoff_alt_m = options.takeoff_alt_m
    if takeoff_alt_m is None:
        takeoff_alt_m = max(subgoals[visits[0]].up_m if visits else 0.0, MIN_TAKEOFF_ALT_M)

    items = [home_item(home), position_item(CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, 0.0), lat_e7, lon_home_e7, takeoff_alt_m)]
    if options.cruise_speed_m_s is not None:
        items.append(
            mission_frame_item(
                CMD_DO_CHANGE_SPEED, (SPEED_TYPE_GROUND, options.cruise_speed_m_s, THROTTLE_NO_CHANGE, 0.0)
            )
        )
    last_lon_e7, last_z_m = lon_home_e7, takeoff_alt_m
    for index in visits:
        goal = subgoals[index]
        last_lon_e7, last_z_m = deg_to_e7(east_to_lon_deg(goal.east_m, home)), float(goal.up_m)
        items.append(
            position_item(
                CMD_NAV_WAYPOINT, (options.hold_s, options.acceptance_radius_m, 0.0, 0.0), lat_e7, last_lon_e7, last_z_m
            )
        )
        roll_rad = float(wrap_angle(goal.roll_rad))
        if abs(roll_rad) > options.attitude_threshold_rad:
            items.append(
                mission_frame_item(CMD_NAV_ATTITUDE_TIME, (options.attitude_hold_s, math.degrees(roll_rad), 0.0, 0.0))
            )
    if options.end_action is EndAction.LAND:
        if set_down is not None:
            last_lon_e7 = deg_to_e7(east_to_lon_deg(set_down.east_m, home))
        items.append(position_item(CMD_NAV_LAND, (0.0, 0.0, 0.0, 0.0), lat_e7, last_lon_e7, 0.0))
    elif options.end_action is EndAction.HOLD:
        items.append(position_item(CMD_NAV_LOITER_UNLIM, (0.0, 0.0, 0.0, 0.0), lat_e7, last_lon_e7, last_z_m))
    else:
        items.append(mission_frame_item(CMD_NAV_RETURN_TO_LAUNCH, (0.0, 0.0, 0.0, 0.0)))
    return Mission.from_items(items)


@dataclass(frozen=True)
class PlanarItem:
    """A positional mission item in the planar frame, for reports (roll from a following NAV_ATTITUDE_TIME)."""

    seq: int
    command: int
    y_m: float
    z_m: float
    north_m: float
    """Offset north of the planar frame's east axis (0 for missions made from subgoals)."""
    roll_rad: float | None
    """Roll held after reaching this item (NAV_ATTITUDE_TIME), or None if none follows."""


def mission_to_planar(mission: Mission, home: Home | None = None) -> list[PlanarItem]:
    """Positional items after home in the planar frame around home (default: the mission's own home item)."""
    home = home or mission.home
    home_at_null_island = deg_to_e7(home.lat_deg) == 0 and deg_to_e7(home.lon_deg) == 0
    out: list[PlanarItem] = []
    for item in mission.items[1:]:
        if item.command == CMD_NAV_ATTITUDE_TIME and out and out[-1].roll_rad is None:
            out[-1] = dataclasses.replace(out[-1], roll_rad=math.radians(item.param2))
            continue
        if not item.has_location:
            continue
        if item.x == 0 and item.y == 0 and home_at_null_island is False:  # 0/0: "current position"
            continue
        y_m, z_m = global_to_planar(item.lat_deg, item.lon_deg, item.alt_rel_m(home.alt_m), home)
        out.append(PlanarItem(item.seq, item.command, y_m, z_m, lat_to_north_m(item.lat_deg, home), None))
    return out


_FRAME_CLASS = {
    FRAME_GLOBAL_INT: FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT_INT: FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}


ALT_STORED_TOL_M = 1e-4
"""How far a read-back altitude may be from ArduPilot's whole-centimetre copy of it (float32 rounding of its
centimetres-to-metres conversion)."""


def item_differences(
    sent: MissionItem, got: MissionItem, *, ardupilot: bool = False, fixed_wing: bool = False
) -> list[str]:
    """Fields where a downloaded item differs from the uploaded one (float32 params, INT/non-INT frames alike).

    ``ardupilot``: a field also matches as ArduPilot stores it (:mod:`groundstation.mission.stored`: whole
    seconds and degrees, centimetre altitudes, params it does not keep read back as 0), and the params of a
    command that model does not cover are not compared."""
    diffs = []
    if sent.command != got.command:
        return [f"command {sent.command} != {got.command}"]
    frames_ok = _FRAME_CLASS.get(sent.frame, sent.frame) == _FRAME_CLASS.get(got.frame, got.frame) or (
        not sent.has_location and not command_has_location(got.command)
    )
    if not frames_ok:
        diffs.append(f"frame {sent.frame} != {got.frame}")
    if bool(sent.autocontinue) != bool(got.autocontinue):
        diffs.append(f"autocontinue {sent.autocontinue} != {got.autocontinue}")
    stored = ardupilot_stored(sent, fixed_wing=fixed_wing) if ardupilot else None
    names = ("z",) if ardupilot and stored is None else ("param1", "param2", "param3", "param4", "z")
    for name in names:
        a, b = getattr(sent, name), getattr(got, name)
        if same_float32(a, b) or (stored is not None and _stored_match(name, getattr(stored, name), b)):
            continue
        diffs.append(f"{name} {a!r} != {b!r}")
    for name in ("x", "y"):
        a, b = getattr(sent, name), getattr(got, name)
        if a != b:
            diffs.append(f"{name} {a} != {b}")
    if sent.mission_type != got.mission_type:
        diffs.append(f"mission_type {sent.mission_type} != {got.mission_type}")
    return diffs


def _stored_match(name: str, stored: float, got: float) -> bool:
    if name == "z" and math.isfinite(stored) and math.isfinite(got):
        return abs(stored - got) <= ALT_STORED_TOL_M
    return same_float32(stored, got)


def mission_differences(
    sent: Mission, got: Mission, from_seq: int = 1, *, ardupilot: bool = False, fixed_wing: bool = False
) -> list[str]:
    """Human-readable differences between two missions from seq `from_seq` on (1: skip the vehicle's own home);
    ``ardupilot``/``fixed_wing`` as in :func:`item_differences`."""
    if len(sent) != len(got):
        return [f"item count {len(sent)} != {len(got)}"]
    out = []
    for a, b in zip(sent.items[from_seq:], got.items[from_seq:], strict=True):
        for diff in item_differences(a, b, ardupilot=ardupilot, fixed_wing=fixed_wing):
            out.append(f"seq {a.seq} ({command_name(a.command)}): {diff}")
    return out


def stored_changes(sent: Mission, got: Mission, from_seq: int = 1) -> list[str]:
    """Params and altitudes the vehicle gave back changed though the read-back check accepted them (what
    ArduPilot does not keep, or keeps rounded): worth telling the user, e.g. a hold time of 0.5 s kept as 0 s."""
    out = []
    for a, b in zip(sent.items[from_seq:], got.items[from_seq:], strict=False):
        if a.command != b.command:
            continue
        changed = [
            f"{name} {getattr(a, name):g} -> {getattr(b, name):g}"
            for name in ("param1", "param2", "param3", "param4", "z")
            if not same_float32(getattr(a, name), getattr(b, name))
        ]
        if changed:
            out.append(f"seq {a.seq} ({command_name(a.command)}): " + ", ".join(changed))
    return out


__all__ = [
    "E7",
    "EndAction",
    "Mission",
    "MissionItem",
    "MissionOptions",
    "PlanarItem",
    "command_has_location",
    "command_name",
    "float32",
    "home_item",
    "item_differences",
    "mission_differences",
    "mission_to_planar",
    "same_float32",
    "stored_changes",
    "subgoals_to_mission",
]
