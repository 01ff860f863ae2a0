"""A flight as plain arrays, from a telemetry log (ours, MAVProxy's, or any autopilot's).

Only the vehicle's own messages are used: the first heartbeat from a system
that is not a ground station (autopilot != INVALID) identifies it. Messages
this module does not know are skipped; ones that are missing leave their
arrays empty. Times: ``t_boot_s`` from the vehicle's ``time_boot_ms`` where the
message has it; events without a boot time get the latest boot time seen.
Positions are planar: ``y`` = LOCAL_POSITION_NED east, ``z`` = -down; ``north_m`` keeps LOCAL_POSITION_NED
north alongside (0 for the planar vehicle) for 3-D flights.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from groundstation.mission import provenance
from groundstation.mission.items import Mission
from groundstation.wire.telemetry import (
    Attitude,
    GlobalPosition,
    HomePosition,
    Hud,
    ItemReached,
    LocalPosition,
    MissionCurrent,
    Status,
    StatusText,
    StatusTextAssembler,
    Telemetry,
    decode,
    is_vehicle_heartbeat,
)
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.mission_item import MissionItem

if TYPE_CHECKING:
    from groundstation.wire.tlog import TlogWriter


@dataclass(frozen=True)
class Event:
    """Something that happened, for the event log of a review."""

    t_boot_s: float
    t_unix_s: float
    text: str
    level: str = "INFO"


@dataclass
class FlightLog:
    """Vehicle telemetry of one flight, column-wise."""

    sysid: int | None = None
    compid: int | None = None
    home: Home | None = None
    position: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    """(n, 6): t_boot_s, t_unix_s, y_m, z_m, vy_m_s, vz_m_s from LOCAL_POSITION_NED."""
    north_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(n,): LOCAL_POSITION_NED north (x) of each ``position`` row."""
    attitude: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    """(n, 6): t_boot_s, t_unix_s, roll_rad, rollspeed_rad_s, pitch_rad, yaw_rad from ATTITUDE."""
    global_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    """(n, 5): t_boot_s, t_unix_s, lat_deg, lon_deg, relative_alt_m from GLOBAL_POSITION_INT."""
    hud: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    """(n, 4): t_boot_s, t_unix_s, groundspeed_m_s, climb_m_s from VFR_HUD."""
    mission_current: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    """(n, 4): t_boot_s, t_unix_s, seq, mission_state from MISSION_CURRENT."""
    reached: list[tuple[float, float, int]] = field(default_factory=list)
    """(t_boot_s, t_unix_s, seq) of every MISSION_ITEM_REACHED."""
    events: list[Event] = field(default_factory=list)
    mission: Mission | None = None
    """The last complete mission seen on the link (uploaded or downloaded), if any."""
    messages: int = 0
    """MAVLink messages read (0: the file held none)."""
    provenance: dict | None = None
    """How the flown mission was learned (demonstration, learning settings), as ``gcs fly`` notes it in its tlog
    (see :mod:`groundstation.mission.provenance`); None when the log has no such note."""

    @property
    def reached_seqs(self) -> set[int]:
        """Mission items the vehicle reported reached."""
        return {seq for _, _, seq in self.reached}


class FlightLogBuilder:
    """Feed ``(t_unix_s, msg)`` pairs in time order; ``build()`` returns the :class:`FlightLog`."""

    def __init__(self, vehicle_sysid: int | None = None) -> None:
        self.log = FlightLog(sysid=vehicle_sysid)
        self._rows: dict[str, list[tuple[float, ...]]] = {
            k: [] for k in ("position", "attitude", "global_position", "hud", "mission_current")
        }
        self._t_boot = 0.0
        self._status: Status | None = None
        self._items: dict[int, MissionItem] = {}
        self._count: int | None = None
        self._texts = StatusTextAssembler()
        self._north: list[float] = []

    def _from_vehicle(self, msg: Any) -> bool:
        if self.log.sysid is None:
            if is_vehicle_heartbeat(msg):
                self.log.sysid, self.log.compid = msg.get_srcSystem(), msg.get_srcComponent()
            else:
                return False
        return msg.get_srcSystem() == self.log.sysid

    def add(self, t_unix_s: float, msg: Any) -> None:
        """Take one message (sent or received) of the log."""
        self.log.messages += 1
        kind = msg.get_type()
        if kind in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM"):
            self._mission_traffic(kind, msg)  # both directions: uploads and downloads
            return
        if kind == "STATUSTEXT":
            record = provenance.from_text(self._texts.add(msg) or "")
            if record is not None:  # the ground station's note of how the mission was learned
                self.log.provenance = record
                return
        if not self._from_vehicle(msg):
            return
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self._t_boot = boot_ms / 1000.0
        if kind != "HEARTBEAT" or msg.get_srcComponent() == self.log.compid:
            value = decode(msg)
            if isinstance(value, LocalPosition):
                self._north.append(float(msg.x))
            self._add_value(self._t_boot, t_unix_s, value)

    def _add_value(self, t: float, t_unix_s: float, value: Telemetry | None) -> None:
        if isinstance(value, LocalPosition):
            self._rows["position"].append((t, t_unix_s, value.y_m, value.z_m, value.vy_m_s, value.vz_m_s))
        elif isinstance(value, Attitude):
            self._rows["attitude"].append(
                (t, t_unix_s, value.roll_rad, value.rollspeed_rad_s, value.pitch_rad, value.yaw_rad)
            )
        elif isinstance(value, GlobalPosition):
            self._rows["global_position"].append((t, t_unix_s, value.lat_deg, value.lon_deg, value.relative_alt_m))
        elif isinstance(value, Hud):
            self._rows["hud"].append((t, t_unix_s, value.groundspeed_m_s, value.climb_m_s))
        elif isinstance(value, MissionCurrent):
            self._rows["mission_current"].append((t, t_unix_s, value.seq, value.state))
        elif isinstance(value, ItemReached):
            self.log.reached.append((t, t_unix_s, value.seq))
            self.log.events.append(Event(t, t_unix_s, f"reached mission item {value.seq}"))
        elif isinstance(value, HomePosition):
            self.log.home = value.home
        elif isinstance(value, StatusText):
            self.log.events.append(Event(t, t_unix_s, value.text, "WARN" if value.is_warning else "INFO"))
        elif isinstance(value, Status) and (value.custom_mode, value.armed) != self._mode_key:
            self.log.events.append(Event(t, t_unix_s, f"{value.mode}, {'armed' if value.armed else 'disarmed'}"))
            self._status = value

    @property
    def _mode_key(self) -> tuple[int, bool] | None:
        return None if self._status is None else (self._status.custom_mode, self._status.armed)

    def _mission_traffic(self, kind: str, msg: Any) -> None:
        if getattr(msg, "mission_type", 0):
            return
        if kind == "MISSION_COUNT":
            self._count = int(msg.count)
            self._items = {}
            return
        item = MissionItem.from_message(msg)
        self._items[item.seq] = item
        if self._count is not None and len(self._items) == self._count and set(self._items) == set(range(self._count)):
            try:
                self.log.mission = Mission(tuple(self._items[k] for k in range(self._count)))
            except ValueError:
                pass

    def build(self) -> FlightLog:
        """The flight log of everything added so far."""
        for name, rows in self._rows.items():
            width = getattr(self.log, name).shape[1]
            setattr(self.log, name, np.array(rows, dtype=np.float64).reshape(-1, width))
        self.log.north_m = np.array(self._north, dtype=np.float64)
        return self.log


def flightlog_from_messages(messages: Iterable[tuple[float, Any]]) -> FlightLog:
    """Build a :class:`FlightLog` from ``(t_unix_s, msg)`` pairs."""
    builder = FlightLogBuilder()
    for t, msg in messages:
        builder.add(t, msg)
    return builder.build()


def flightlog_from_tlog(path: str) -> FlightLog:
    """Read a .tlog file into a :class:`FlightLog`."""
    from groundstation.wire.tlog import read_tlog

    return flightlog_from_messages(read_tlog(path))


def flightlog_recorded(tlog: TlogWriter) -> FlightLog:
    """The :class:`FlightLog` of everything a tlog writer was given (its file and what it kept in memory after
    the file could not take more)."""
    from groundstation.wire.tlog import recorded_messages

    return flightlog_from_messages(recorded_messages(tlog))
