"""The mission a flight log holds, and what the vehicle reported of it: for showing the learned mission beside the
one flown.

Readers collect what they find (:class:`MissionRecorder`): missions transferred or stored (a telemetry log's
``MISSION_COUNT`` and ``MISSION_ITEM`` / ``MISSION_ITEM_INT`` in either direction, an upload or a download; a
DataFlash log's ``CMD`` records, which the autopilot writes for the whole mission when a log starts), and the
vehicle's reports (``MISSION_ITEM_REACHED``, the text ``Reached command #N`` of ArduCopter, a DataFlash ``CMD``
logged as a command starts). :meth:`MissionLog.for_flight` gives one flight its mission: the last complete one
stated before the flight ended (else the first after it), with the items reported reached during the flight.
A mission whose items never all arrived is used only when no complete one exists (some ground stations start
recording in the middle of a transfer).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from vehicle_sim.protocol.mission_item import FRAMES_AMSL

REACHED_TEXT = re.compile(r"reached (?:command|waypoint)\s*#\s*(\d+)", re.IGNORECASE)
"""ArduCopter's text on reaching a mission item (``Reached command #3``; older: ``Reached waypoint #3``)."""


@dataclass(frozen=True)
class LoggedItem:
    """One mission item as a log states it (positions in degrees; None where the command has no position)."""

    seq: int
    command: int
    lat_deg: float | None
    lon_deg: float | None
    z_m: float
    """Altitude as stored: above home, or above mean sea level when ``frame`` is a global (AMSL) frame."""
    frame: int | None = None
    """MAV_FRAME of the item, None when the log does not say (DataFlash before 4.x: above home)."""

    def alt_above_home_m(self, home_alt_m: float | None) -> float | None:
        """The item's height above home (None when it is stored above sea level and the home is unknown)."""
        if self.frame in FRAMES_AMSL:
            return None if home_alt_m is None else self.z_m - home_alt_m
        return self.z_m


@dataclass(frozen=True)
class LoggedMission:
    """A whole mission as found in a log, and when (boot clock) it was complete."""

    items: tuple[LoggedItem, ...]
    t_s: float
    boot: int
    source: str
    """How it was found: ``"upload"``, ``"download"`` (a telemetry log's transfers), ``"CMD"`` (DataFlash)."""
    complete: bool = True


@dataclass(frozen=True)
class MissionReport:
    """The vehicle reported item ``seq`` reached (or, ``started``, began flying it) at ``t_s`` of boot ``boot``."""

    t_s: float
    boot: int
    seq: int
    started: bool = False


@dataclass(frozen=True)
class FlightMission:
    """The mission of one flight: its items and the ones the vehicle reported reaching during the flight."""

    items: tuple[LoggedItem, ...]
    reached: frozenset[int]
    source: str
    reports: bool = True
    """Whether the log holds reports at all (without them ``reached`` says nothing)."""


@dataclass(frozen=True)
class MissionLog:
    """Every mission and report found in one log."""

    missions: tuple[LoggedMission, ...] = ()
    reports: tuple[MissionReport, ...] = ()

    def for_flight(self, boot: int, start_s: float, end_s: float) -> FlightMission | None:
        """The mission flown in ``[start_s, end_s]`` of ``boot`` (module docstring), or None."""
        mine = [m for m in self.missions if m.boot == boot and m.complete]
        if not mine:
            mine = [m for m in self.missions if m.boot == boot]
        if not mine:
            mine = list(self.missions)  # stated in another boot (a mission survives a reboot)
        if not mine:
            return None
        before = [m for m in mine if m.t_s <= end_s]
        chosen = max(before, key=lambda m: m.t_s) if before else min(mine, key=lambda m: m.t_s)
        during = [r for r in self.reports if r.boot == boot and start_s <= r.t_s <= end_s]
        reached = {r.seq for r in during if not r.started}
        if not any(not r.started for r in self.reports):  # only commands started: the ones before were done
            last = max((r.seq for r in during), default=0)
            started = {r.seq for r in during}
            reached = {k for k in started if k < last}
        return FlightMission(chosen.items, frozenset(reached), chosen.source, reports=bool(self.reports))


@dataclass
class MissionRecorder:
    """Collects missions and reports while a reader goes through a log in file order (module docstring)."""

    missions: list[LoggedMission] = field(default_factory=list)
    reports: list[MissionReport] = field(default_factory=list)
    _count: int | None = None
    _items: dict[int, LoggedItem] = field(default_factory=dict)
    _source: str = ""
    _last: tuple[float, int] = (0.0, 0)

    def count(self, n: int, source: str, t_s: float, boot: int) -> None:
        """A transfer of ``n`` items starts (MISSION_COUNT); an unfinished one before it is kept as incomplete."""
        self._flush(complete=False)
        self._count, self._items, self._source, self._last = n, {}, source, (t_s, boot)

    def expects(self, seq: int) -> bool:
        """Whether a transfer is under way that lacks item ``seq``."""
        return self._count is not None and seq not in self._items and 0 <= seq < self._count

    def item(self, item: LoggedItem, t_s: float, boot: int) -> None:
        """One item of the current transfer (kept aside as a transfer of unknown length when none was announced)."""
        if self._count is None and not self._items:
            self._source = "items"
        self._items[item.seq] = item
        self._last = (t_s, boot)
        if self._count is not None and len(self._items) == self._count and set(self._items) == set(range(self._count)):
            self._flush(complete=True)

    def reached(self, seq: int, t_s: float, boot: int, started: bool = False) -> None:
        """The vehicle reported item ``seq`` reached (``started``: it began flying it)."""
        self.reports.append(MissionReport(t_s, boot, seq, started))

    def clear(self) -> None:
        """MISSION_CLEAR_ALL: an unfinished transfer is dropped."""
        self._count, self._items = None, {}

    def _flush(self, complete: bool) -> None:
        if self._items:
            items = tuple(self._items[k] for k in sorted(self._items))
            self.missions.append(LoggedMission(items, *self._last, self._source or "items", complete=complete))
        self._count, self._items = None, {}

    def finish(self) -> MissionLog | None:
        """Everything found (None when the log holds no mission)."""
        self._flush(complete=False)
        if not self.missions:
            return None
        return MissionLog(tuple(self.missions), tuple(self.reports))
