"""The vehicle process: physics + autopilot + MAVLink endpoint in one fixed-step loop.

Sim time advances in 20 ms ticks (8 physics steps at 400 Hz per tick, one
CasADi call); the autopilot, the message handlers and telemetry run between
ticks. ``speedup`` keeps sim time = speedup x wall time by sleeping (in
``select`` on the sockets) when ahead; ``math.inf`` runs as fast as the CPU allows.
``speedup`` is a ceiling, not a promise: when the process falls more than
``MAX_LAG_WALL_S`` behind (a busy machine), the clock is re-based instead of
caught up, so the vehicle never bursts a backlog of ticks and their telemetry
at a ground station.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.autopilot import (
    ACCEPTED,
    DENIED,
    FAILED,
    FORCE_MAGIC,
    GUIDED,
    Autopilot,
    ItemReached,
    MissionCurrentChanged,
    StatusText,
)
from vehicle_sim.autopilot.mission_store import NORTH_TOLERANCE_M
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.carry import CarryTrack
from vehicle_sim.mavlink import telemetry as tm
from vehicle_sim.mavlink.endpoint import Endpoint, LinkSpec
from vehicle_sim.mavlink.mission_server import MissionServer
from vehicle_sim.model.geodesy import DEFAULT_HOME, Home, lat_to_north_m, lon_to_east_m
from vehicle_sim.model.mission_item import FRAMES_AMSL, FRAMES_GLOBAL, MissionItem
from vehicle_sim.model.planar import DEFAULT_PARAMS, IZ, N_STATE
from vehicle_sim.plant.physics import PhysicsConfig, Plant

SYSID, COMPID = 1, 1
MAX_LAG_WALL_S = 0.05
"""Largest wall-time backlog the loop catches up on; beyond it sim time slips (see module docstring)."""
M = mavlink
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED

REQUESTABLE = {
    tm.ID_HEARTBEAT, tm.ID_SYS_STATUS, tm.ID_GPS_RAW_INT, tm.ID_ATTITUDE, tm.ID_ATTITUDE_QUATERNION,
    tm.ID_LOCAL_POSITION_NED, tm.ID_GLOBAL_POSITION_INT, tm.ID_MISSION_CURRENT, tm.ID_VFR_HUD,
    tm.ID_EXTENDED_SYS_STATE, tm.ID_HOME_POSITION, tm.ID_AUTOPILOT_VERSION,
}
"""Messages MAV_CMD_REQUEST_MESSAGE can produce."""


@dataclass
class SimOptions:
    """Everything the command line sets."""

    links: list[LinkSpec] = field(default_factory=lambda: [LinkSpec("udpout", "127.0.0.1", 14550)])
    speedup: float = 1.0
    home: Home = DEFAULT_HOME
    seed: int = 0
    duration_s: float | None = None
    carry: CarryTrack | None = None
    carry_loop: bool = False
    carry_delay_s: float = 2.0
    """Sim seconds between the first ground-station heartbeat and the start of the carried playback."""
    params: dict[str, float] = field(default_factory=dict)


class Vehicle:
    """The whole SITL vehicle; :meth:`run` is its main loop."""

    def __init__(self, opts: SimOptions) -> None:
        self.opts = opts
        self.home = opts.home
        overrides = dict(opts.params)
        overrides.setdefault("SIM_SPEEDUP", 0.0 if math.isinf(opts.speedup) else opts.speedup)
        self.params = ParamStore(overrides)
        self.cfg = PhysicsConfig()
        self.plant = Plant(np.zeros(N_STATE), self.cfg, DEFAULT_PARAMS)
        self.ap = Autopilot(self.params, self.home, carried=opts.carry is not None)
        self.endpoint = Endpoint(opts.links, SYSID, COMPID)
        self.mission = MissionServer(
            send=lambda msg, link: self.endpoint.send(msg, link),
            home=lambda: self.home,
            current_items=lambda: self.ap.mission.items,
            current_plan_id=lambda: self.ap.mission.plan_id,
            accept=self.ap.new_mission,
            may_clear=self.ap.can_clear_mission,
            say=lambda text: self.ap.say(text),
        )
        rates = dict(tm.DEFAULT_RATES_HZ)
        if opts.carry is not None:
            for k in (tm.ID_ATTITUDE, tm.ID_LOCAL_POSITION_NED, tm.ID_GLOBAL_POSITION_INT):
                rates[k] = tm.CARRY_POSE_RATE_HZ
        self.schedule = tm.Schedule(rates)
        self.noise = tm.Noise(np.random.default_rng(opts.seed))
        self.ticks = 0
        self.running = True
        self.carry_t0: float | None = None
        self.carry_started = False
        self.carry_done = False
        self._wall0 = time.monotonic()
        self._sim0 = 0.0
        self._speedup = opts.speedup
        if opts.carry is not None:
            self.plant.set_state(opts.carry.state_at(0.0))

    # ----- time ----------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.ticks * self.cfg.block_s

    def _set_speedup(self, k: float) -> None:
        self._wall0, self._sim0 = time.monotonic(), self.t_s
        self._speedup = k

    # ----- main loop -----------------------------------------------------------------------
    def run(self) -> None:
        """Run until stopped (signal, or ``duration_s`` of sim time)."""
        self._wall0, self._sim0 = time.monotonic(), self.t_s
        try:
            while self.running:
                self.poll_links()
                if not math.isinf(self._speedup):
                    ahead_s = (self.t_s - self._sim0) / self._speedup - (time.monotonic() - self._wall0)
                    if ahead_s > 0:
                        self.endpoint.wait(min(ahead_s, 0.05))
                        continue
                    if ahead_s < -MAX_LAG_WALL_S:
                        self._set_speedup(self._speedup)  # slip: re-base the clock, never burst
                self.step()
                if self.opts.duration_s is not None and self.t_s >= self.opts.duration_s - 1e-9:
                    break
        finally:
            self.endpoint.close()

    def poll_links(self) -> None:
        """Handle everything received, then the mission protocol's timers."""
        for msg, link in self.endpoint.receive():
            try:
                self.handle(msg, link)
            except Exception as exc:  # noqa: BLE001 - bad input must never stop the vehicle
                self.ap.say(f"Ignored bad {msg.get_type()}: {type(exc).__name__}", M.MAV_SEVERITY_WARNING)
        self.mission.poll()
        self.flush_events()

    def step(self) -> None:
        """One tick: autopilot, physics block, telemetry."""
        dt = self.cfg.block_s
        if self.opts.carry is not None:
            self._carry_step()
        else:
            x = self.plant.state
            sp = self.ap.tick(self.t_s, x, self.plant.on_ground, dt)
            self.plant.advance(sp)
        self.ticks += 1
        self.send_due()
        self.flush_events()

    def _carry_step(self) -> None:
        track = self.opts.carry
        assert track is not None
        t = 0.0
        if self.carry_t0 is not None and self.t_s >= self.carry_t0:
            if not self.carry_started:
                self.carry_started = True
                self.ap.say("carry: started")
            t = self.t_s - self.carry_t0
            if t >= track.duration_s and not self.carry_done:
                self.ap.say("carry: finished")
                if self.opts.carry_loop:
                    self.carry_t0 = self.t_s
                    self.ap.say("carry: started")
                    t = 0.0
                else:
                    self.carry_done = True
        x = track.state_at(t)
        self.plant.set_state(x)
        self.ap.tick(self.t_s, x, bool(x[IZ] <= 0.0), self.cfg.block_s)

    # ----- outgoing ------------------------------------------------------------------------
    def flush_events(self) -> None:
        ev, self.ap.events = self.ap.events, []
        mc = False
        for e in ev:
            if isinstance(e, StatusText):
                self.endpoint.send(M.MAVLink_statustext_message(e.severity, e.text.encode()[:50], 0, 0))
            elif isinstance(e, ItemReached):
                self.endpoint.send(M.MAVLink_mission_item_reached_message(e.seq))
            elif isinstance(e, MissionCurrentChanged):
                mc = True
        if mc:
            self.endpoint.send(self.msg_mission_current())

    def msg_heartbeat(self):
        status = M.MAV_STATE_ACTIVE if self.ap.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, self.ap.base_mode(), self.ap.mode, status, 3)

    def msg_mission_current(self):
        m = self.ap.mission
        mode = 1 if self.ap.mode == 3 else 2
        return M.MAVLink_mission_current_message(m.current, m.total, m.state, mode)

    def _pose(self) -> tm.Pose:
        pos_sigma = self.params["SIM_NOISE_POS"]
        att_sigma = math.radians(self.params["SIM_NOISE_ATT"])
        return tm.reported_pose(self.plant.state, self.noise.sample(pos_sigma, att_sigma))

    def build(self, msg_id: int, pose: tm.Pose | None = None):
        """Build message ``msg_id`` from the current state (None if not producible)."""
        t_ms = int(round(self.t_s * 1000.0))
        if msg_id == tm.ID_HEARTBEAT:
            return self.msg_heartbeat()
        if msg_id == tm.ID_MISSION_CURRENT:
            return self.msg_mission_current()
        if msg_id == tm.ID_SYS_STATUS:
            return tm.sys_status(not self.ap.prearm_failure() and not self.ap.carried, self.ap.armed,
                                 bool(self.params["FENCE_ENABLE"]), self.ap.fence_breached)
        if msg_id == tm.ID_EXTENDED_SYS_STATE:
            return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, self.ap.landed_state)
        if msg_id == tm.ID_HOME_POSITION:
            return tm.home_position(self.home, int(self.t_s * 1e6))
        if msg_id == tm.ID_AUTOPILOT_VERSION:
            return tm.autopilot_version()
        p = pose or self._pose()
        if msg_id == tm.ID_ATTITUDE:
            return tm.attitude(t_ms, p)
        if msg_id == tm.ID_ATTITUDE_QUATERNION:
            return tm.attitude_quaternion(t_ms, p)
        if msg_id == tm.ID_LOCAL_POSITION_NED:
            return tm.local_position_ned(t_ms, p)
        if msg_id == tm.ID_GLOBAL_POSITION_INT:
            return tm.global_position_int(t_ms, p, self.home)
        if msg_id == tm.ID_GPS_RAW_INT:
            return tm.gps_raw_int(int(self.t_s * 1e6), p, self.home)
        if msg_id == tm.ID_VFR_HUD:
            thr = abs(float(self.plant.thrust_mean_n.sum())) / (2.0 * DEFAULT_PARAMS.thrust_max_n) * 100.0
            return tm.vfr_hud(p, self.home, int(round(min(100.0, thr))))
        return None

    def send_due(self) -> None:
        due = self.schedule.due(self.t_s)
        if not due:
            return
        pose = None
        for k in due:
            if pose is None and k in (tm.ID_ATTITUDE, tm.ID_ATTITUDE_QUATERNION, tm.ID_LOCAL_POSITION_NED,
                                      tm.ID_GLOBAL_POSITION_INT, tm.ID_GPS_RAW_INT, tm.ID_VFR_HUD):
                pose = self._pose()
            msg = self.build(k, pose)
            if msg is not None:
                self.endpoint.send(msg)

    def ack(self, command: int, result: int, src: tuple[int, int], link) -> None:
        self.endpoint.send(M.MAVLink_command_ack_message(command, result, 0, 0, src[0], src[1]), link)

    def param_value(self, name: str):
        d = self.params.definition(name)
        assert d is not None
        return M.MAVLink_param_value_message(name.encode(), self.params[name], d.ptype, len(self.params), self.params.index_of(name))

    # ----- incoming ------------------------------------------------------------------------
    @staticmethod
    def for_us(msg) -> bool:
        """Target filter: target_system 0/1 and target_component 0/1 where the message has them."""
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, SYSID):
            return False
        tc = getattr(msg, "target_component", None)
        return tc is None or tc in (0, COMPID)

    def handle(self, msg, link) -> None:
        """Dispatch one received message."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (SYSID, COMPID):
            return  # our own packets echoed back (e.g. by a router)
        t = msg.get_type()
        if t == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS or msg.autopilot == M.MAV_AUTOPILOT_INVALID:
                self._gcs_heartbeat()
            return
        if not self.for_us(msg):
            return
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM") and int(msg.current) in (2, 3) and self.mission.upload is None:
            self._guided_item(msg, src, link)
            return
        if self.mission.handle(msg, link):
            return
        if t == "COMMAND_LONG":
            self._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7],
                          None, src, link)
        elif t == "COMMAND_INT":
            self._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z],
                          msg.frame, src, link)
        elif t == "SET_MODE":
            if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = DENIED
            else:
                result = self.ap.set_mode(int(msg.custom_mode))
            self.ack(M.MAVLINK_MSG_ID_SET_MODE, result, src, link)
        elif t == "MISSION_SET_CURRENT":
            if self.ap.set_current(int(msg.seq)):
                self.endpoint.send(self.msg_mission_current())
        elif t == "PARAM_REQUEST_LIST":
            for d in self.params.defs:
                self.endpoint.send(self.param_value(d.name), link)
        elif t == "PARAM_REQUEST_READ":
            name = self.params.name_at(msg.param_index) if msg.param_index >= 0 else _param_name(msg.param_id)
            if name is not None and self.params.definition(name) is not None:
                self.endpoint.send(self.param_value(name), link)
        elif t == "PARAM_SET":
            self._param_set(_param_name(msg.param_id), float(msg.param_value), link)
        elif t == "REQUEST_DATA_STREAM":
            self._data_stream(int(msg.req_stream_id), float(msg.req_message_rate), bool(msg.start_stop))
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            self._position_target_local(msg)
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            self._position_target_global(msg)
        elif t == "TIMESYNC":
            if msg.tc1 == 0:
                self.endpoint.send(M.MAVLink_timesync_message(int(self.t_s * 1e9), msg.ts1), link)

    def _gcs_heartbeat(self) -> None:
        # like a person who holds still a moment before starting: the recorder has time to subscribe
        if self.opts.carry is not None and self.carry_t0 is None:
            self.carry_t0 = self.t_s + self.opts.carry_delay_s

    def _param_set(self, name: str, value: float, link) -> None:
        if self.params.definition(name) is None:
            self.ap.say(f"Param set: unknown {name}"[:50], M.MAV_SEVERITY_WARNING)
            return  # no PARAM_VALUE for a name the vehicle does not have (spec)
        ok, reason = self.params.set(name, value)
        if not ok:
            self.ap.say(f"Param set refused: {reason}"[:50], M.MAV_SEVERITY_WARNING)
            self.endpoint.send(self.param_value(name), link)  # the unchanged value: the set did not take
            return
        if name == "SIM_SPEEDUP":
            self._set_speedup(math.inf if value == 0 else value)
        self.endpoint.send(self.param_value(name))  # broadcast, as the protocol asks

    def _data_stream(self, stream_id: int, rate_hz: float, start: bool) -> None:
        groups = tm.STREAM_GROUPS.keys() if stream_id == M.MAV_DATA_STREAM_ALL else [stream_id]
        for g in groups:
            for mid in tm.STREAM_GROUPS.get(g, ()):
                if start and rate_hz > 0:
                    self.schedule.set_interval(mid, 1e6 / rate_hz, self.t_s)
                else:
                    self.schedule.set_interval(mid, -1, self.t_s)

    def _planar_of_global(self, lat_deg: float, lon_deg: float, alt_m: float, frame: int) -> tuple[float | None, float | None]:
        """(y, z) of a global position; None for an axis that cannot be used."""
        y = None
        if math.isfinite(lon_deg) and not (lat_deg == 0 and lon_deg == 0):
            if abs(lat_to_north_m(lat_deg, self.home)) > NORTH_TOLERANCE_M:
                return None, None
            y = lon_to_east_m(lon_deg, self.home)
        z = None
        if math.isfinite(alt_m):
            z = alt_m - self.home.alt_m if frame in FRAMES_AMSL else alt_m
        return y, z

    def _guided_item(self, msg, src, link) -> None:
        """ArduPilot's guided "goto" item (current = 2; 3 = altitude only), answered with MISSION_ACK."""
        item = MissionItem.from_message(msg)
        ok = False
        if item.frame in FRAMES_GLOBAL:
            y, z = self._planar_of_global(item.lat_deg, item.lon_deg, item.z, item.frame)
            if int(msg.current) == 3:
                y = None
            ok = (y is not None or int(msg.current) == 3) and self.ap.guided_position(y, z)
        result = M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR
        self.endpoint.send(M.MAVLink_mission_ack_message(src[0], src[1], result, 0), link)

    def _position_target_local(self, msg) -> None:
        mask = int(msg.type_mask)
        frame = int(msg.coordinate_frame)
        if frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            return
        pos_ignored = mask & 0b111 == 0b111
        vel_ignored = mask & 0b111000 == 0b111000
        offset = frame != M.MAV_FRAME_LOCAL_NED
        x = self.plant.state
        if not pos_ignored:
            y = float(msg.y) + (float(x[0]) if offset else 0.0)
            z = -float(msg.z) + (float(x[1]) if offset else 0.0)
            self.ap.guided_position(y if math.isfinite(y) else None, z if math.isfinite(z) else None)
        elif not vel_ignored:
            vy, vz = float(msg.vy), -float(msg.vz)
            if math.isfinite(vy) and math.isfinite(vz):
                self.ap.guided_velocity(vy, vz)

    def _position_target_global(self, msg) -> None:
        mask = int(msg.type_mask)
        frame = int(msg.coordinate_frame)
        if frame not in FRAMES_GLOBAL:
            return
        if mask & 0b111 != 0b111:
            y, z = self._planar_of_global(msg.lat_int * 1e-7, msg.lon_int * 1e-7, float(msg.alt), frame)
            if y is not None or z is not None:
                self.ap.guided_position(y, z)
        elif mask & 0b111000 != 0b111000:
            self.ap.guided_velocity(float(msg.vy), -float(msg.vz))

    def _command(self, command: int, p: list[float], frame: int | None, src, link) -> None:
        """COMMAND_LONG / COMMAND_INT: always answered with a COMMAND_ACK."""
        result = UNSUPPORTED
        follow = None
        ap = self.ap
        c = M
        if command == c.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & c.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = DENIED
            else:
                result = ap.set_mode(int(p[1]))
        elif command == c.MAV_CMD_COMPONENT_ARM_DISARM:
            force = p[1] in FORCE_MAGIC
            if p[0] == 1.0:
                result = ap.arm(force)
            elif p[0] == 0.0:
                result = ap.disarm(force)
            else:
                result = DENIED
        elif command == c.MAV_CMD_NAV_TAKEOFF:
            alt = p[6]
            if frame is not None and frame in FRAMES_AMSL:
                alt -= self.home.alt_m
            result = ap.takeoff(alt)
        elif command == c.MAV_CMD_NAV_LAND:
            result = ap.set_mode(9) if ap.flying else FAILED
        elif command == c.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = ap.set_mode(6) if ap.flying else FAILED
        elif command == c.MAV_CMD_MISSION_START:
            result = ap.mission_start(int(p[0]) if math.isfinite(p[0]) else 0)
        elif command == c.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = int(p[0]) if math.isfinite(p[0]) else -1
            result = ACCEPTED if ap.set_current(seq, reset=p[1] == 1.0) else DENIED
        elif command == c.MAV_CMD_DO_CHANGE_SPEED:
            result = ap.change_speed(p[0], p[1])
        elif command == c.MAV_CMD_DO_REPOSITION:
            result = self._reposition(p, frame)
        elif command == c.MAV_CMD_GET_HOME_POSITION:
            result, follow = ACCEPTED, tm.ID_HOME_POSITION
        elif command == c.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            result, follow = (ACCEPTED, mid) if mid in REQUESTABLE else (DENIED, None)
        elif command == c.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, follow = (ACCEPTED, tm.ID_AUTOPILOT_VERSION) if p[0] == 1.0 else (ACCEPTED, None)
        elif command == c.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            interval = p[1]
            if mid not in REQUESTABLE or mid in (tm.ID_HOME_POSITION, tm.ID_AUTOPILOT_VERSION) or not math.isfinite(interval):
                result = DENIED
            else:
                self.schedule.set_interval(mid, interval, self.t_s)
                result = ACCEPTED
        elif command == c.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            if mid in REQUESTABLE:
                self.ack(command, ACCEPTED, src, link)
                self.endpoint.send(M.MAVLink_message_interval_message(mid, self.schedule.interval_us(mid)), link)
                return
            result = DENIED
        self.ack(command, result, src, link)
        if follow is not None:
            msg = self.build(follow)
            if msg is not None:
                self.endpoint.send(msg, link)
        self.flush_events()

    def _reposition(self, p: list[float], frame: int | None) -> int:
        """DO_REPOSITION: GUIDED goto (p2 bit 0 switches to GUIDED); lat/lon in p5/p6 (x 1e7 in COMMAND_INT)."""
        if frame is None:
            lat, lon, fr = p[4], p[5], M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        else:
            lat, lon, fr = p[4] * 1e-7, p[5] * 1e-7, frame
        if fr not in FRAMES_GLOBAL:
            return DENIED
        y, z = self._planar_of_global(lat, lon, p[6], fr)
        if y is None and z is None:
            return DENIED
        if self.ap.mode != GUIDED:
            if not int(p[1]) & 1 if math.isfinite(p[1]) else True:
                return FAILED
            if self.ap.set_mode(GUIDED) != ACCEPTED:
                return FAILED
        return ACCEPTED if self.ap.guided_position(y, z) else FAILED


def _param_name(raw) -> str:
    """param_id as text (pymavlink may hand bytes or str, NUL padded)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0].strip()
