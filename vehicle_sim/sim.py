"""The vehicle process: physics + autopilot + MAVLink endpoint in one fixed-step loop.

Sim time advances in 20 ms ticks (8 physics steps at 400 Hz per tick, one
CasADi call); the autopilot, the message handlers and telemetry run between
ticks. ``speedup`` keeps sim time = speedup x wall time by sleeping (in
``select`` on the sockets) when ahead; ``math.inf`` runs as fast as the CPU allows.
``speedup`` is a ceiling, not a promise: when the process falls more than
``MAX_LAG_WALL_S`` behind (a busy machine), the clock is re-based instead of
caught up, so the vehicle never bursts a backlog of ticks and their telemetry
at a ground station.

The parts, each in its own module: :class:`~vehicle_sim.plant.physics.Plant` (planar physics) or
:class:`~vehicle_sim.plant.physics3d.Plant3D` (``model="quad3d"``, with its
:class:`~vehicle_sim.autopilot.guidance3d.Guidance3D`, wind and :class:`~vehicle_sim.mavlink.reports3d.Reporter3D`),
:class:`~vehicle_sim.autopilot.autopilot.Autopilot` (modes, arming, missions, fence, failsafe),
:class:`~vehicle_sim.mavlink.endpoint.Endpoint` (sockets, peers, signing),
:class:`~vehicle_sim.mavlink.dispatch.Dispatcher` (message handlers),
:class:`~vehicle_sim.mavlink.mission_server.MissionServer` (mission protocol) and
:class:`~vehicle_sim.mavlink.reports.Reporter` (telemetry). This module wires them and keeps time.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.autopilot import Autopilot, ItemReached, MissionCurrentChanged, StatusText
from vehicle_sim.autopilot.failsafe import LOST, REGAINED, GcsFailsafe
from vehicle_sim.autopilot.guidance3d import Guidance3D
from vehicle_sim.autopilot.kinematics import QUAD3D
from vehicle_sim.autopilot.params import QUAD3D_DEFAULTS, ParamStore
from vehicle_sim.carry import CarryTrack
from vehicle_sim.mavlink import telemetry as tm
from vehicle_sim.mavlink.dispatch import COMPID, SYSID, Dispatcher
from vehicle_sim.mavlink.endpoint import Endpoint, LinkSpec
from vehicle_sim.mavlink.guided import PlanarFrame
from vehicle_sim.mavlink.mission_server import MissionServer
from vehicle_sim.mavlink.peers import DEFAULT_MAX_PEERS, PEER_TIMEOUT_S, RateLimiter
from vehicle_sim.mavlink.reports import Reporter
from vehicle_sim.mavlink.reports3d import Reporter3D
from vehicle_sim.model.planar import DEFAULT_PARAMS, IY, IZ, N_STATE
from vehicle_sim.plant.control3d import SP3
from vehicle_sim.plant.disturbance import GpsError, Wind
from vehicle_sim.plant.physics import BlockPlant, PhysicsConfig, Plant
from vehicle_sim.plant.physics3d import Plant3D
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, Home
from vehicle_sim.protocol.geofence import parse_fence, parse_rally
from vehicle_sim.protocol.signing import Signing

MAX_LAG_WALL_S = 0.05
"""Largest wall-time backlog the loop catches up on; beyond it sim time slips (see module docstring)."""
M = mavlink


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
    carry_set_down_s: float | None = 3.0
    """Sim seconds after the playback ends (not looped) at which the carried vehicle is set down: lowered to the
    floor under its last position, upright, still, no longer carried, so it can be armed and flown from there
    (``carry: set down``). None: it stays where the hand left it."""
    params: dict[str, float] = field(default_factory=dict)
    max_peers: int = DEFAULT_MAX_PEERS
    peer_timeout_s: float = PEER_TIMEOUT_S
    signing_key: bytes | None = None
    model: str = "planar"
    """``planar`` (the default) or ``quad3d`` (the 3-D multirotor of :mod:`vehicle_sim.model.quad3d`)."""
    wind_m_s: float = 0.0
    """quad3d: steady wind speed (direction drawn from ``seed``)."""
    gust_m_s: float = 0.0
    """quad3d: standard deviation of the gusts."""
    gps_noise_m: float = 0.0
    """quad3d: standard deviation of the wandering GPS error, horizontal (1.5x vertical)."""


MODELS = ("planar", "quad3d")


def _check_model(opts: SimOptions) -> bool:
    """True for the 3-D vehicle; ValueError for an unknown model or a planar-only option with quad3d."""
    if opts.model not in MODELS:
        raise ValueError(f"unknown model {opts.model!r} (choose from {', '.join(MODELS)})")
    if opts.model == "quad3d" and opts.carry is not None:
        raise ValueError("--carry is a planar-vehicle mode (not with --model quad3d)")
    return opts.model == "quad3d"


class Vehicle:
    """The whole SITL vehicle; :meth:`run` is its main loop."""

    def __init__(self, opts: SimOptions, now: Callable[[], float] = time.monotonic) -> None:
        """``now``: the wall clock of the link timers (peer expiry, rate limits, mission retries, GCS failsafe);
        tests inject a fake one. Sim time is ``ticks``, advanced by :meth:`step`."""
        self.opts = opts
        self.home = opts.home
        three_d = _check_model(opts)
        overrides = {**QUAD3D_DEFAULTS, **opts.params} if three_d else dict(opts.params)
        overrides.setdefault("SIM_SPEEDUP", 0.0 if math.isinf(opts.speedup) else opts.speedup)
        self.params = ParamStore(overrides)
        self.cfg = PhysicsConfig()
        # one random stream per process: the wind (stepped every tick) must not depend on when telemetry is
        # asked for, so a seeded flight flies the same on a busy machine as on a quiet one
        wind_rng, gps_rng, report_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(opts.seed).spawn(3))
        self.wind = Wind(opts.wind_m_s, opts.gust_m_s, wind_rng) if three_d else None
        self.plant, self.ap = self._model(three_d)
        self.frame = PlanarFrame(self.home, math.inf) if three_d else PlanarFrame(self.home)
        self.failsafe = GcsFailsafe(now)
        self.endpoint = Endpoint(
            opts.links,
            SYSID,
            COMPID,
            max_peers=opts.max_peers,
            peer_timeout_s=opts.peer_timeout_s,
            signing=Signing(opts.signing_key),
            limiter=RateLimiter(now=now),
            now=now,
        )
        self.mission = MissionServer(
            send=lambda msg, link: self.endpoint.send(msg, link),
            home=lambda: self.home,
            current_items=lambda: self.ap.mission.items,
            current_plan_id=lambda: self.ap.mission.plan_id,
            accept=self.ap.new_mission,
            may_clear=self.ap.can_clear_mission,
            say=lambda text: self.ap.say(text),
            now=now,
            planar=not three_d,
            other_items=lambda mt: self.plans.get(mt, ()),
            accept_other=self._accept_plan,
            live_home=lambda: self.ap.home_location,
        )
        rates = dict(tm.DEFAULT_RATES_HZ)
        if opts.carry is not None:
            for k in (tm.ID_ATTITUDE, tm.ID_LOCAL_POSITION_NED, tm.ID_GLOBAL_POSITION_INT):
                rates[k] = tm.CARRY_POSE_RATE_HZ
        self.schedule = tm.Schedule(rates)
        reporter_args = (
            self.ap,
            self.plant,
            self.params,
            self.home,
            tm.Noise(np.random.default_rng(opts.seed)),
            lambda: self.t_s,
            time.time(),
        )
        self.reporter = (
            Reporter3D(*reporter_args, gps=GpsError(opts.gps_noise_m, gps_rng), rng=report_rng)
            if three_d
            else Reporter(*reporter_args)
        )
        self.dispatcher = Dispatcher(self)
        self.plans: dict[int, tuple] = {}
        """The stored MISSION_TYPE_FENCE and _RALLY items, as uploaded."""
        self.ap.unix_s = lambda: self.reporter.boot_unix_s + self.t_s
        self.ticks = 0
        self.running = True
        self.carry_t0: float | None = None
        self.carry_started = False
        self.carry_done = False
        self.carry_end_s: float | None = None
        self._wall0 = time.monotonic()
        self._sim0 = 0.0
        self._speedup = opts.speedup
        if opts.carry is not None:
            self.plant.set_state(opts.carry.state_at(0.0))

    def _model(self, three_d: bool) -> tuple[BlockPlant, Autopilot]:
        """The plant and the autopilot (with that model's kinematics and guidance)."""
        if three_d:
            plant: BlockPlant = Plant3D(self.cfg)
            ap = Autopilot(self.params, self.home, kinematics=QUAD3D, guidance=Guidance3D())
        else:
            plant = Plant(np.zeros(N_STATE), self.cfg, DEFAULT_PARAMS)
            ap = Autopilot(self.params, self.home, carried=self.opts.carry is not None)
        ap.x = plant.state  # the state the autopilot judges arming by until its first tick
        return plant, ap

    # ----- time ----------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Sim time since boot."""
        return self.ticks * self.cfg.block_s

    def set_speedup(self, k: float) -> None:
        """Change the speed-up from now on (0 or inf: as fast as possible; SIM_SPEEDUP semantics)."""
        self._wall0, self._sim0 = time.monotonic(), self.t_s
        self._speedup = math.inf if k == 0 else k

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
                        self.set_speedup(self._speedup)  # slip: re-base the clock, never burst
                self.step()
                if self.opts.duration_s is not None and self.t_s >= self.opts.duration_s - 1e-9:
                    break
        finally:
            self.endpoint.close()

    def poll_links(self) -> None:
        """Handle everything received, then the mission protocol's timers and the GCS failsafe."""
        for msg, link in self.endpoint.receive():
            try:
                self.dispatcher.handle(msg, link)
            except Exception as exc:  # noqa: BLE001 - bad input must never stop the vehicle
                self.report_bad(f"Ignored bad {msg.get_type()}: {type(exc).__name__}: {exc}")
        self.mission.poll()
        self._check_failsafe()
        self.flush_events()

    def _check_failsafe(self) -> None:
        event = self.failsafe.check(bool(self.params["FS_GCS_ENABLE"]), self.params["FS_GCS_TIMEOUT"])
        if event == LOST:
            self.ap.gcs_failsafe(int(self.params["FS_GCS_ENABLE"]))
        elif event == REGAINED:
            self.ap.gcs_failsafe_cleared()

    def step(self) -> None:
        """One tick: autopilot, physics block, telemetry."""
        dt = self.cfg.block_s
        if self.opts.carry is not None and self.ap.carried:
            self._carry_step()
        else:
            x = self.plant.state
            sp = self.ap.tick(self.t_s, x, self.plant.on_ground, dt)
            if self.wind is not None:
                sp[SP3["wind_n_m_s"] : SP3["wind_u_m_s"] + 1] = self.wind.step(dt)
            self.plant.advance(sp)
        self.ticks += 1
        for msg in self.reporter.messages(self.schedule.due(self.t_s)):
            self.endpoint.send(msg)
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
                    self.carry_end_s = self.t_s
        x = track.state_at(t)
        if self._set_down_due():
            x = self._set_down(x)
        self.plant.set_state(x)
        self.ap.tick(self.t_s, x, bool(x[IZ] <= 0.0), self.cfg.block_s)

    def _set_down_due(self) -> bool:
        delay = self.opts.carry_set_down_s
        return delay is not None and self.carry_end_s is not None and self.t_s >= self.carry_end_s + delay

    def _set_down(self, x: np.ndarray) -> np.ndarray:
        """The carried vehicle put on the floor under its last position, upright and still, and handed to the
        autopilot: from the next tick it is a vehicle on the ground like any other (it can be armed)."""
        down = np.zeros_like(x)
        down[IY] = x[IY]
        self.ap.carried = False
        self.ap.say("carry: set down")
        return down

    def _accept_plan(self, mission_type: int, items: tuple) -> None:
        """A complete fence or rally upload (FenceItemsError if the set is not one; nothing changes then)."""
        if mission_type == M.MAV_MISSION_TYPE_FENCE:
            self.ap.new_fence(parse_fence(items))
        else:
            self.ap.new_rally(parse_rally(items, self.ap.home_location.alt_m))
        self.plans[mission_type] = items

    # ----- services for the handlers -------------------------------------------------------
    def build(self, msg_id: int):
        """Message ``msg_id`` from the current state (None if not producible)."""
        return self.reporter.build(msg_id)

    def here(self) -> tuple[float, float]:
        """Current position (east y, up z) as of the last tick (GUIDED offsets are taken from it)."""
        return self.ap.y, self.ap.z

    def gcs_heartbeat(self) -> None:
        """A ground station heartbeat: in carried mode, start the playback (once) after ``carry_delay_s``."""
        # like a person who holds still a moment before starting: the recorder has time to subscribe
        if self.opts.carry is not None and self.carry_t0 is None:
            self.carry_t0 = self.t_s + self.opts.carry_delay_s

    def report_bad(self, text: str) -> None:
        """Input that made a handler raise: a STATUSTEXT and one line on stderr (the fuzz campaign counts them)."""
        self.ap.say(text[:50], M.MAV_SEVERITY_WARNING)
        print(f"vehicle-sim: {text}", file=sys.stderr, flush=True)

    # ----- outgoing ------------------------------------------------------------------------
    def flush_events(self) -> None:
        """Broadcast the autopilot's queued STATUSTEXTs, reached items and mission-current changes."""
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
            self.endpoint.send(self.reporter.mission_current())
