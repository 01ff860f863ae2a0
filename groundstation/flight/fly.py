"""``gcs fly``: from a mission to a landed flight, followed on the link; interrupts, lost links and resuming.

Sequence (each step waits for the vehicle's answer and fails with a clear message, never hangs): ask streams;
validate the mission against the vehicle's arena; upload and verify by download; GUIDED, arm,
MAV_CMD_MISSION_START (ArduCopter's way of starting a mission, which our SITL follows); follow
MISSION_CURRENT / MISSION_ITEM_REACHED and position until the last item is done and (for a landing) the
vehicle has disarmed on the ground. ``resume_mission`` attaches to a vehicle already flying a mission instead
(no upload: the mission is downloaded, AUTO re-selected if the vehicle was paused, then followed the same way).

Lost link: silence from the vehicle for more than :data:`GAP_S` is a gap; after :data:`REOPEN_AFTER_S` the
connection is re-opened (and again every :data:`REOPEN_AFTER_S` while silent); when packets return, the streams
are asked again and following goes on. Each gap is kept in :attr:`FlightResult.gaps`. The flight fails only when
the silence lasts ``link_timeout_s`` (wall seconds; ``gcs fly --link-timeout``, default
:data:`DEFAULT_LINK_TIMEOUT_S`); the vehicle meanwhile flies on by itself (or follows its own GCS failsafe).

Interrupt (Ctrl-C, SIGTERM): :class:`Interrupted` raised in the follow loop; the vehicle is told to LOITER
(default), LAND, RTL, or left flying its mission (``continue``), and the result says what it is doing.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from groundstation.flight.log import FlightLog, flightlog_recorded
from groundstation.mavlink.link import Link, LinkError
from groundstation.mavlink.mission_client import UploadResult, download, upload
from groundstation.mission.items import Mission, mission_to_planar
from groundstation.mission.validate import ArenaLimits, validate_mission
from groundstation.wire.dialect import mavlink
from groundstation.wire.telemetry import MissionCurrent, Status, StatusText, VehicleState
from groundstation.wire.tlog import TlogWriter
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.mission_commands import NAV_COMMANDS
from vehicle_sim.protocol.mission_item import (
    CMD_DO_JUMP,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_WAYPOINT,
    command_name,
)

STREAMS_HZ = {  # message id: rate in vehicle (sim) time
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 2.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
}
FOLLOWED = (
    "MISSION_ITEM_REACHED",
    "MISSION_CURRENT",
    "EXTENDED_SYS_STATE",
    "HEARTBEAT",
    "LOCAL_POSITION_NED",
    "STATUSTEXT",
)
"""Vehicle messages the flight monitor reads."""
HOLD_COMMANDS = frozenset({CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME, CMD_NAV_ATTITUDE_TIME})
"""Items whose param1 is a hold time in seconds."""
GAP_S = 1.5
"""Silence from the vehicle longer than this is reported as a gap (its heartbeat alone comes at 1 Hz)."""
REOPEN_AFTER_S = 3.0
"""Silence after which the connection is re-opened, and the interval between further attempts."""
DEFAULT_LINK_TIMEOUT_S = 30.0
"""Silence (wall seconds) after which a flight counts as failed."""
DISARM_GRACE_S = 2.0
REACHED_GRACE_S = 1.0
"""How long after MISSION_CURRENT says COMPLETE the last item's MISSION_ITEM_REACHED is waited for (so the report
has it), before the flight counts as done without it."""
INTERRUPT_ACTIONS = ("loiter", "land", "rtl", "continue")


class FlightFailed(RuntimeError):
    """The flight could not be completed; the message says why (exit status 1)."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a flight (a KeyboardInterrupt, so no ``except Exception`` swallows it)."""

    def __init__(self, signal_name: str = "SIGINT") -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name


@dataclass(frozen=True)
class LinkGap:
    """A stretch of silence from the vehicle during the flight."""

    start_s: float
    """Wall seconds after the mission start at which the last packet before the gap arrived."""
    duration_s: float
    t_boot_s: float
    """Vehicle time of the last packet before the gap."""

    def as_json(self) -> dict[str, float]:
        """JSON form."""
        return dataclasses.asdict(self)


@dataclass
class FlightResult:
    """What happened, for the report."""

    mission: Mission
    home: Home | None
    limits: ArenaLimits | None
    upload: UploadResult | None
    """None for a resumed flight (nothing was uploaded)."""
    flight_s: float = 0.0
    """Wall time from the start command to the end of the mission (landed and disarmed for a landing)."""
    vehicle_flight_s: float = 0.0
    """Vehicle time of the same interval."""
    completed: bool = False
    failure: str | None = None
    """Why the flight did not complete (None when it did)."""
    log: FlightLog | None = None
    events: list[str] = field(default_factory=list)
    """What happened on the way, in order (link gaps, re-opened connections, the interrupt and its action)."""
    gaps: list[LinkGap] = field(default_factory=list)
    reopens: int = 0
    resumed: bool = False
    interrupted: dict[str, str] | None = None
    """{"signal", "action", "vehicle"} when the flight was interrupted."""


def request_streams(link: Link, *, timeout_s: float = 1.5, retries: int = 5) -> None:
    """Ask the telemetry a flight needs, at vehicle-time rates (refusals are tolerated: streams may exist)."""
    for msg_id, hz in STREAMS_HZ.items():
        try:
            link.command_long(
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / hz), timeout_s=timeout_s, retries=retries
            )
        except LinkError:
            pass


MISSION_MODES = frozenset({"AUTO", "MISSION"})
"""Mode names (:func:`groundstation.wire.telemetry.mode_name`) in which a vehicle flies its mission."""
REBOOT_BACK_S = 1.0
"""The vehicle's boot time going back by more than this, and by more than half of it, means it rebooted (a
packet reordered on the link goes back less; on a sped-up SITL a second of its time is a few wall ms)."""
NO_MISSION = 65535
"""MISSION_CURRENT.total when the vehicle has no mission."""


def estimate_flight_s(mission: Mission, speed_m_s: float = 0.5) -> float:
    """Generous vehicle-time budget: path length at a slow speed, holds, takeoff and landing."""
    planar = mission_to_planar(mission)
    path = sum(
        math.hypot(b.north_m - a.north_m, b.y_m - a.y_m, b.z_m - a.z_m)
        for a, b in zip(planar, planar[1:], strict=False)
    )
    holds = sum(max(0.0, it.param1) for it in mission.items[1:] if it.command in HOLD_COMMANDS)
    top = max((p.z_m for p in planar), default=1.0)
    return 60.0 + path / speed_m_s + holds + 2 * top / 0.3


class FlightMonitor:
    """Follows a mission from the vehicle's messages; no I/O, time injected (``now`` is monotonic seconds).

    :meth:`handle` takes each message, :meth:`check` says whether the flight is over (True), still going (False)
    or failed (raises FlightFailed).
    """

    def __init__(
        self,
        mission: Mission,
        *,
        now: float,
        link_timeout_s: float = DEFAULT_LINK_TIMEOUT_S,
        timeout_s: float | None = None,
        vehicle_budget_s: float | None = None,
    ) -> None:
        self.mission = mission
        self.last_seq = len(mission) - 1
        navigation = [seq for seq, item in enumerate(mission.items) if seq > 0 and item.command in NAV_COMMANDS]
        self.last_nav_seq = navigation[-1] if navigation else self.last_seq
        """The last navigation item: the DO and CONDITION items after it run (and are reported reached) while it
        flies, so the flight is over when it is, not when they are."""
        self.end = mission.items[self.last_nav_seq].command
        self._loops_back = any(item.command == CMD_DO_JUMP for item in mission.items[self.last_nav_seq + 1 :])
        """A DO_JUMP after the last navigation item sends the vehicle round again: only MISSION_CURRENT's
        COMPLETE ends such a mission."""
        self.state = VehicleState(armed=True)
        self.link_timeout_s = link_timeout_s
        self.timeout_s = timeout_s
        """Wall-time budget (None: the vehicle-time budget applies)."""
        self.vehicle_budget_s = vehicle_budget_s if vehicle_budget_s is not None else estimate_flight_s(mission)
        self.failure: str | None = None
        self.gaps: list[LinkGap] = []
        self.t0 = now
        self.boot0: float | None = None
        self.last_rx = now
        self._planar = {p.seq: p for p in mission_to_planar(mission)}
        self._disarmed_since: float | None = None
        self._latest_boot_s = -math.inf
        """The latest vehicle boot time seen (a reboot starts it again)."""
        self._now = now
        """The latest time given (handle, check)."""
        self._complete_since: float | None = None
        """When MISSION_CURRENT first said COMPLETE (the last item's MISSION_ITEM_REACHED may trail it)."""
        self._seen_mission_mode = False
        """The vehicle has reported its mission mode since the start (only then can it leave it)."""
        self.north_m = 0.0
        """LOCAL_POSITION_NED north of the latest position (the planar vehicle's is 0)."""

    def handle(self, msg: Any, now: float) -> LinkGap | None:
        """Take one vehicle message; returns the gap it ends, if the vehicle had been silent for over GAP_S."""
        gap = None
        if now - self.last_rx > GAP_S:
            gap = LinkGap(self.last_rx - self.t0, now - self.last_rx, self.state.t_boot_s)
            self.gaps.append(gap)
        self.last_rx = self._now = now
        if msg.get_type() == "LOCAL_POSITION_NED":
            self.north_m = float(msg.x)
        value = self.state.update(msg)
        if hasattr(msg, "time_boot_ms"):
            back_s = self._latest_boot_s - self.state.t_boot_s
            if back_s > REBOOT_BACK_S and back_s > self._latest_boot_s / 2 and not self.failure:
                self.failure = (
                    f"the vehicle rebooted at item {self.current}/{self.last_seq} (its boot time went "
                    f"from {self._latest_boot_s:.1f} s to {self.state.t_boot_s:.1f} s)"
                )
            self._latest_boot_s = max(self._latest_boot_s, self.state.t_boot_s)
        if self.boot0 is None and hasattr(msg, "time_boot_ms"):
            self.boot0 = self.state.t_boot_s
        if isinstance(value, StatusText) and value.is_error:
            self.failure = f"vehicle: {value.text}"
        self._check_ownership(value)
        return gap

    def _check_ownership(self, value: object) -> None:
        """The flight is no longer ours to follow when the vehicle leaves its mission mode while armed (a pilot or
        another ground station took over) or reports a mission of another length (another one was uploaded)."""
        if self.failure or self.done():
            return
        where = f"at item {self.current}/{self.last_seq}"
        if isinstance(value, Status):
            if value.mode in MISSION_MODES:
                # armed only: a vehicle left disarmed in AUTO by an earlier mission has not started ours
                self._seen_mission_mode = self._seen_mission_mode or bool(value.armed)
            elif self._seen_mission_mode and value.armed:
                self.failure = (
                    f"the vehicle left {' / '.join(sorted(MISSION_MODES))} for {value.mode} {where}: "
                    "a pilot or another ground station took over"
                )
        elif isinstance(value, MissionCurrent) and value.total not in (0, NO_MISSION) and value.total != self.last_seq:
            self.failure = (
                f"the vehicle's mission changed {where}: it has {value.total} items after home, "
                f"ours {self.last_seq} (another ground station uploaded or cleared one)"
            )

    @property
    def current(self) -> int:
        """The item the vehicle is flying."""
        return self.state.current_seq

    @property
    def vehicle_elapsed_s(self) -> float:
        """Vehicle time since the first message."""
        return self.state.t_boot_s - (self.boot0 if self.boot0 is not None else self.state.t_boot_s)

    def done(self) -> bool:
        """The mission is finished (and, for a landing, the vehicle disarmed)."""
        reached = self.state.reached
        reported = self.last_nav_seq in reached
        finished_items = (self.state.mission_complete and (reported or self._complete_for_s() > REACHED_GRACE_S)) or (
            not self._loops_back and reported and self.last_seq in reached
        )
        if self.end in (CMD_NAV_LAND, CMD_NAV_RETURN_TO_LAUNCH):
            return finished_items and not self.state.armed
        if self.end == CMD_NAV_LOITER_UNLIM:
            return (
                self.current == self.last_nav_seq
                and self.last_nav_seq - 1 in reached
                and (distance_m := self.distance_to_current_m()) is not None
                and distance_m <= self._radius(self.current)
            )
        return finished_items

    def _complete_for_s(self) -> float:
        """How long (monotonic seconds, as ``now`` is given) the vehicle has reported its mission complete."""
        if not self.state.mission_complete:
            self._complete_since = None
            return 0.0
        if self._complete_since is None:
            self._complete_since = self._now
        return self._now - self._complete_since

    def _radius(self, seq: int) -> float:
        item = self.mission.items[seq]
        return item.param2 if item.param2 > 0 else 0.15

    def distance_to_current_m(self) -> float | None:
        """Distance from the vehicle to the current item's position (None if either is unknown)."""
        p = self._planar.get(self.current)
        if p is None or self.state.position is None:
            return None
        return math.hypot(self.north_m - p.north_m, self.state.position[0] - p.y_m, self.state.position[1] - p.z_m)

    def silent_for_s(self, now: float) -> float:
        """Wall seconds since the last vehicle message."""
        return now - self.last_rx

    def _disarmed_early(self, now: float) -> bool:
        """Disarmed after take-off with the mission unfinished, for longer than DISARM_GRACE_S (a reached
        message may trail the heartbeat that reports the disarm at touchdown)."""
        if not (self.state.seen_airborne and not self.state.armed and not self.done()):
            self._disarmed_since = None
            return False
        if self._disarmed_since is None:
            self._disarmed_since = now
        return now - self._disarmed_since > DISARM_GRACE_S

    def check(self, now: float) -> bool:
        """True when the flight is over; FlightFailed (the reason) when it cannot be."""
        self._now = max(self._now, now)
        if self.done():
            return True
        where = f"item {self.current}/{self.last_seq}"
        if self.failure:
            raise FlightFailed(self.failure)
        if self._disarmed_early(now):
            raise FlightFailed(f"vehicle disarmed at {where} before the mission was done")
        if self.silent_for_s(now) > self.link_timeout_s:
            raise FlightFailed(
                f"link lost: nothing from the vehicle for {self.silent_for_s(now):.1f} s "
                f"(link timeout {self.link_timeout_s:g} s) at {where}"
            )
        if self.timeout_s is not None and now - self.t0 > self.timeout_s:
            raise FlightFailed(f"flight did not finish within {self.timeout_s:.0f} s (stuck at {where})")
        if self.timeout_s is None and self.vehicle_elapsed_s > self.vehicle_budget_s:
            raise FlightFailed(
                f"flight did not finish within {self.vehicle_budget_s:.0f} s of vehicle time (stuck at {where})"
            )
        return False

    def progress_line(self) -> str:
        """One line on where the flight is."""
        away = self.distance_to_current_m()
        where = "" if away is None else f", {away:.2f} m away"
        alt = "" if self.state.position is None else f", alt {self.state.position[1]:.2f} m"
        cmd = command_name(self.mission.items[self.current].command) if self.current < len(self.mission) else "?"
        return f"item {self.current}/{self.last_seq} {cmd}{where}{alt}, t {self.state.t_boot_s:.1f} s"


@dataclass
class FollowOptions:
    """How a flight is followed."""

    progress: Callable[[str], None] = lambda text: None
    timeout_s: float | None = None
    """Wall-time budget of the flight (None: a vehicle-time budget from the mission)."""
    link_timeout_s: float = DEFAULT_LINK_TIMEOUT_S
    on_interrupt: str = "loiter"
    clock: Callable[[], float] = time.monotonic
    milestone: Callable[[str], object] = lambda name: None  # (what it returns is ignored)
    """Called at ``"uploaded"`` (the mission on the vehicle, verified) and ``"started"`` (armed, mission started)."""
    confirm_by_heartbeat: bool = True
    """Wait for the vehicle's next HEARTBEAT to show the mode and the arming (up to a second each at ArduPilot's
    1 Hz) besides the ACCEPTED COMMAND_ACKs; False: the ACKs suffice, and the flight's monitor still fails the
    flight if the heartbeats then disagree (``gcs teach``, whose loop is timed from the demonstration's end)."""


def _recover(link: Link, result: FlightResult, options: FollowOptions, gap: LinkGap) -> None:
    """Packets are back after a gap: note it, and ask the streams again (a vehicle may have dropped us)."""
    text = f"link back after {gap.duration_s:.1f} s of silence (vehicle time {gap.t_boot_s:.1f} s)"
    result.events.append(text)
    options.progress(text)
    request_streams(link, timeout_s=0.5, retries=1)


def _follow(link: Link, sub: Any, monitor: FlightMonitor, result: FlightResult, options: FollowOptions) -> None:
    """Feed the monitor until the flight is over; re-open a silent connection every REOPEN_AFTER_S."""
    clock = options.clock
    last_progress = last_reopen = -math.inf
    while True:
        msg = sub.get(0.2)
        while msg is not None:
            gap = monitor.handle(msg, clock())
            if gap is not None:
                _recover(link, result, options, gap)
            msg = sub.get(0.0)
        now = clock()
        if now - last_progress >= 1.0:
            last_progress = now
            options.progress(monitor.progress_line())
        if monitor.check(now):
            return
        silent = monitor.silent_for_s(now)
        if silent > REOPEN_AFTER_S and now - last_reopen > REOPEN_AFTER_S:
            last_reopen = now
            try:
                link.reopen()
                result.reopens += 1
                result.events.append(f"connection re-opened after {silent:.1f} s of silence")
            except LinkError as exc:
                result.events.append(f"re-opening the connection failed: {exc}")


def _followed(link: Link, result: FlightResult, options: FollowOptions, start: Callable[[], None]) -> FlightResult:
    """Start (``start``) and follow the flight; a failure or an interrupt becomes the result's failure."""
    now = options.clock()
    monitor = FlightMonitor(result.mission, now=now, link_timeout_s=options.link_timeout_s, timeout_s=options.timeout_s)
    if link.heartbeat is not None:
        monitor.handle(link.heartbeat, now)
    try:
        with link.subscribe(FOLLOWED) as sub:  # before the start: no early MISSION_ITEM_REACHED is missed
            monitor.t0 = options.clock()  # wall and vehicle time both count from here (boot0: first message)
            start()
            monitor.last_rx = options.clock()
            _follow(link, sub, monitor, result, options)
        result.completed = True
    except FlightFailed as exc:
        result.failure = str(exc)
        result.events.append(f"failed: {exc}")
    except KeyboardInterrupt as exc:
        signal_name = exc.signal_name if isinstance(exc, Interrupted) else "SIGINT"
        vehicle = interrupt_action(link, options.on_interrupt, monitor)
        result.interrupted = {"signal": signal_name, "action": options.on_interrupt, "vehicle": vehicle}
        result.failure = f"interrupted ({signal_name}): {vehicle}"
        result.events.append(result.failure)
    finally:
        result.gaps = list(monitor.gaps)
        result.flight_s = options.clock() - monitor.t0
        result.vehicle_flight_s = monitor.vehicle_elapsed_s
    options.progress(monitor.progress_line())
    return result


def interrupt_action(link: Link, action: str, monitor: FlightMonitor) -> str:
    """Carry out ``--on-interrupt`` (loiter, land, rtl, continue); returns what the vehicle is doing now."""
    where = f"at item {monitor.current}/{monitor.last_seq}"
    if action == "continue":
        return f"left flying its mission in {monitor.state.mode or 'its mode'} {where}"
    mode = {"loiter": "LOITER", "land": "LAND", "rtl": "RTL"}[action]
    try:
        link.set_mode(mode, confirm_timeout_s=5.0)
    except LinkError as exc:
        return f"asked to {mode} {where} but did not confirm ({exc}); check it"
    return f"in {mode} {where}"


def fly_mission(
    link: Link, mission: Mission, *, home: Home, limits: ArenaLimits, options: FollowOptions | None = None
) -> FlightResult:
    """Validate, upload, verify, start and follow a mission until it is done, failed or interrupted.

    Raises FlightFailed / MissionRejected / LinkError only before the vehicle is started (nothing flew);
    afterwards the outcome is in the result (``completed``, ``failure``, ``interrupted``)."""
    options = options or FollowOptions()
    validate_mission(mission, limits, home=home)
    options.progress(f"uploading {len(mission)} items...")
    up = upload(link, mission, verify=True)
    options.milestone("uploaded")
    options.progress(f"uploaded and verified {up.items} items in {up.upload_s:.3f} s")
    result = FlightResult(mission=mission, home=home, limits=limits, upload=up)
    for change in up.vehicle_changes:
        options.progress(f"note: the vehicle keeps {change}")
        result.events.append(f"the vehicle keeps {change}")

    confirm_s = 5.0 if options.confirm_by_heartbeat else None

    def start() -> None:
        link.set_mode("GUIDED", confirm_timeout_s=confirm_s)
        link.arm(confirm_timeout_s=confirm_s)
        link.mission_start()  # 0, 0: the whole mission (ArduCopter refuses any other first/last item)
        options.milestone("started")
        options.progress("mission started")

    return _followed(link, result, options, start)


def resume_mission(link: Link, *, options: FollowOptions | None = None) -> FlightResult:
    """Attach to a vehicle flying (or paused in) a mission: download it, re-select AUTO if the vehicle is not in
    it, and follow it to the end. FlightFailed if the vehicle is not armed (nothing to resume)."""
    options = options or FollowOptions()
    hb = link.wait_heartbeat(lambda hb: True, 5.0, "heard")
    if not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
        raise FlightFailed("nothing to resume: the vehicle is disarmed (start a flight with gcs fly MISSION)")
    mission = download(link).mission
    options.progress(f"resuming: the vehicle has a mission of {len(mission)} items")
    result = FlightResult(mission=mission, home=None, limits=None, upload=None, resumed=True)

    def start() -> None:
        auto = link.mode_number("AUTO")
        if link.heartbeat is None or link.heartbeat.custom_mode != auto:
            link.set_mode("AUTO", confirm_timeout_s=5.0)
            result.events.append("AUTO re-selected to resume the mission")
        options.progress("following the mission")

    return _followed(link, result, options, start)


def finish_log(result: FlightResult, tlog: TlogWriter) -> FlightResult:
    """Close the tlog and parse it back into the result (the report is built from the recorded log, with the
    records a full disk left in memory: ``tlog.error``)."""
    tlog.close()
    return dataclasses.replace(result, log=flightlog_recorded(tlog))


def default_tlog_path(stem: str) -> Path:
    """``<stem>-YYYYmmdd-HHMMSS.tlog`` in the current directory: never overwrites an earlier flight."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path(f"{stem}-{stamp}.tlog")
    k = 1
    while path.exists():
        path = Path(f"{stem}-{stamp}-{k}.tlog")
        k += 1
    return path
