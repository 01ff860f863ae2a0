"""``gcs fly``: from a demonstration (or a mission file) to a landed flight, a tlog and a report.

Sequence (each step waits for the vehicle's answer and fails with a clear
message, never hangs): connect and discover the autopilot; ask streams; ask
home and the arena (FENCE_RADIUS, FENCE_ALT_MAX); learn and build the mission
(or read it); validate; upload and verify by download; GUIDED, arm,
MAV_CMD_MISSION_START (ArduCopter's way of starting a mission, which our SITL
follows); watch MISSION_CURRENT / MISSION_ITEM_REACHED and position until the
last item is done and (for a landing) the vehicle has disarmed on the ground.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from groundstation.flight.log import FlightLog, flightlog_from_tlog
from groundstation.mavlink.link import Link, LinkError, mavlink
from groundstation.mavlink.mission_client import UploadResult, upload
from groundstation.mavlink.tlog import TlogWriter
from groundstation.mission.items import Mission, mission_to_planar
from groundstation.mission.validate import ArenaLimits, validate_mission
from vehicle_sim.model.geodesy import Home
from vehicle_sim.model.mission_item import CMD_NAV_LAND, CMD_NAV_LOITER_UNLIM, CMD_NAV_RETURN_TO_LAUNCH, command_name

LANDED_STATE_ON_GROUND = 1
MISSION_STATE_COMPLETE = 5
STREAMS_HZ = {  # message id: rate in vehicle (sim) time
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 2.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
}


class FlightFailed(RuntimeError):
    """The flight could not be completed; the message says why (exit status 1)."""


@dataclass
class FlightResult:
    """What happened, for the report."""

    mission: Mission
    home: Home
    limits: ArenaLimits
    upload: UploadResult
    flight_s: float = 0.0
    """Wall time from the start command to the end of the mission (landed and disarmed for a landing)."""
    vehicle_flight_s: float = 0.0
    """Vehicle time of the same interval."""
    completed: bool = False
    failure: str | None = None
    log: FlightLog | None = None
    events: list[str] = field(default_factory=list)


def request_streams(link: Link) -> None:
    """Ask the telemetry a flight needs, at vehicle-time rates (refusals are tolerated: streams may exist)."""
    for msg_id, hz in STREAMS_HZ.items():
        try:
            link.set_message_interval(msg_id, hz)
        except LinkError:
            pass


def read_limits(link: Link, fallback: ArenaLimits) -> ArenaLimits:
    """The vehicle's arena from its FENCE_* parameters, the fallback where it has none."""
    params: dict[str, float] = {}
    for name in ("FENCE_RADIUS", "FENCE_ALT_MAX"):
        try:
            params[name] = link.param_read(name)
        except LinkError:
            pass
    return ArenaLimits.from_params(params, fallback)


def _end_command(mission: Mission) -> int:
    return mission.items[-1].command


class FlightMonitor:
    """Follows the mission on the link; :meth:`step` returns True when the flight is over."""

    def __init__(self, link: Link, mission: Mission, progress: Callable[[str], None]) -> None:
        self.link = link
        self.mission = mission
        self.progress = progress
        self.last_seq = len(mission) - 1
        self.end = _end_command(mission)
        self.reached: set[int] = set()
        self.current = 0
        self.state = 0
        self.landed_state = 0
        self.armed = True
        self.position: tuple[float, float] | None = None
        self.t_boot_s = 0.0
        self.failure: str | None = None
        self._planar = {p.seq: p for p in mission_to_planar(mission)}
        self._last_progress = 0.0
        self._last_vehicle_rx = time.monotonic()
        self._seen_airborne = False
        self._disarmed_since: float | None = None

    def handle(self, msg) -> None:
        kind = msg.get_type()
        self._last_vehicle_rx = time.monotonic()
        if hasattr(msg, "time_boot_ms"):
            self.t_boot_s = msg.time_boot_ms / 1000.0
        if kind == "MISSION_ITEM_REACHED":
            self.reached.add(int(msg.seq))
        elif kind == "MISSION_CURRENT":
            self.current, self.state = int(msg.seq), int(getattr(msg, "mission_state", 0) or 0)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
            if self.landed_state != LANDED_STATE_ON_GROUND:
                self._seen_airborne = True
        elif kind == "HEARTBEAT":
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "LOCAL_POSITION_NED":
            self.position = (float(msg.y), -float(msg.z))
            if -float(msg.z) > 0.2:
                self._seen_airborne = True
        elif kind == "STATUSTEXT" and msg.severity <= mavlink.MAV_SEVERITY_ERROR:
            self.failure = f"vehicle: {str(msg.text).rstrip(chr(0))}"

    def done(self) -> bool:
        finished_items = self.last_seq in self.reached or self.state == MISSION_STATE_COMPLETE
        if self.end in (CMD_NAV_LAND, CMD_NAV_RETURN_TO_LAUNCH):
            return finished_items and not self.armed
        if self.end == CMD_NAV_LOITER_UNLIM:
            return self.current == self.last_seq and self.last_seq - 1 in self.reached and self._near_current()
        return finished_items

    def _near_current(self) -> bool:
        p = self._planar.get(self.current)
        if p is None or self.position is None:
            return False
        item = self.mission.items[self.current]
        radius = item.param2 if item.param2 > 0 else 0.15
        return math.hypot(self.position[0] - p.y_m, self.position[1] - p.z_m) <= radius

    def report_progress(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_progress < 1.0:
            return
        self._last_progress = now
        where = ""
        p = self._planar.get(self.current)
        if p is not None and self.position is not None:
            where = f", {math.hypot(self.position[0] - p.y_m, self.position[1] - p.z_m):.2f} m away"
        alt = f", alt {self.position[1]:.2f} m" if self.position is not None else ""
        cmd = command_name(self.mission.items[self.current].command) if self.current < len(self.mission) else "?"
        self.progress(f"item {self.current}/{self.last_seq} {cmd}{where}{alt}, t {self.t_boot_s:.1f} s")

    def silent_for_s(self) -> float:
        return time.monotonic() - self._last_vehicle_rx

    def disarmed_early(self, grace_s: float = 2.0) -> bool:
        """Disarmed after take-off with the mission unfinished, for longer than ``grace_s`` (a reached
        message may trail the heartbeat that reports the disarm at touchdown)."""
        unfinished = self._seen_airborne and not self.armed and not self.done()
        now = time.monotonic()
        if not unfinished:
            self._disarmed_since = None
            return False
        if self._disarmed_since is None:
            self._disarmed_since = now
        return now - self._disarmed_since > grace_s


def estimate_flight_s(mission: Mission, speed_m_s: float = 0.5) -> float:
    """Generous vehicle-time budget: path length at a slow speed, holds, takeoff and landing."""
    planar = mission_to_planar(mission)
    path = sum(math.hypot(b.y_m - a.y_m, b.z_m - a.z_m) for a, b in zip(planar, planar[1:], strict=False))
    holds = sum(max(0.0, it.param1) for it in mission.items[1:] if it.command in (16, 19, 42703))
    top = max((p.z_m for p in planar), default=1.0)
    return 60.0 + path / speed_m_s + holds + 2 * top / 0.3


def fly_mission(link: Link, mission: Mission, *, speedup: float, progress: Callable[[str], None],
                limits_fallback: ArenaLimits, timeout_s: float | None = None,
                prepared: tuple[Home, ArenaLimits] | None = None) -> FlightResult:
    """Validate, upload, verify, start and follow a mission until it is done. Raises FlightFailed."""
    home, limits = prepared or (link.request_home(), read_limits(link, limits_fallback))
    validate_mission(mission, limits, home=home)
    progress(f"uploading {len(mission)} items...")
    up = upload(link, mission, verify=True)
    progress(f"uploaded and verified {up.items} items in {up.upload_s:.3f} s")
    result = FlightResult(mission=mission, home=home, limits=limits, upload=up)
    # Default budget in vehicle time (a busy machine slows a SITL down; that is not a stuck flight);
    # an explicit timeout_s is wall time.
    vehicle_budget_s = estimate_flight_s(mission)
    kinds = ("MISSION_ITEM_REACHED", "MISSION_CURRENT", "EXTENDED_SYS_STATE", "HEARTBEAT", "LOCAL_POSITION_NED",
             "STATUSTEXT")
    monitor = FlightMonitor(link, mission, progress)
    with link.subscribe(kinds) as sub:
        link.set_mode("GUIDED", confirm_timeout_s=5.0)
        link.arm(confirm_timeout_s=5.0)
        t0 = time.monotonic()
        boot0 = None
        link.mission_start(1, len(mission) - 1)
        progress("mission started")
        while True:
            msg = sub.get(0.2)
            while msg is not None:
                monitor.handle(msg)
                if boot0 is None and hasattr(msg, "time_boot_ms"):
                    boot0 = msg.time_boot_ms / 1000.0
                msg = sub.get(0.0)
            monitor.report_progress()
            if monitor.done():
                break
            if monitor.failure:
                raise FlightFailed(monitor.failure)
            if monitor.disarmed_early():
                raise FlightFailed(f"vehicle disarmed at item {monitor.current}/{monitor.last_seq} before the "
                                   f"mission was done")
            if monitor.silent_for_s() > 5.0:
                raise FlightFailed(f"link lost: nothing from the vehicle for {monitor.silent_for_s():.1f} s")
            if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                raise FlightFailed(f"flight did not finish within {timeout_s:.0f} s (stuck at item "
                                   f"{monitor.current}/{monitor.last_seq})")
            if timeout_s is None and boot0 is not None and monitor.t_boot_s - boot0 > vehicle_budget_s:
                raise FlightFailed(f"flight did not finish within {vehicle_budget_s:.0f} s of vehicle time (stuck "
                                   f"at item {monitor.current}/{monitor.last_seq})")
    monitor.report_progress(force=True)
    result.flight_s = time.monotonic() - t0
    result.vehicle_flight_s = monitor.t_boot_s - (boot0 or monitor.t_boot_s)
    result.completed = True
    return result


def finish_log(result: FlightResult, tlog: TlogWriter) -> FlightResult:
    """Close the tlog and parse it back into the result (the report is built from the recorded log)."""
    tlog.close()
    return dataclasses.replace(result, log=flightlog_from_tlog(str(tlog.path)))


def default_tlog_path(stem: str) -> Path:
    """``<stem>-YYYYmmdd-HHMMSS.tlog`` in the current directory: never overwrites an earlier flight."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path(f"{stem}-{stamp}.tlog")
    k = 1
    while path.exists():
        path = Path(f"{stem}-{stamp}-{k}.tlog")
        k += 1
    return path
