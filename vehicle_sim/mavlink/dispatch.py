"""Routes every received MAVLink message to its handler: one short method per message type.

Order: our own echoed packets are dropped; a HEARTBEAT from the ground station whose sysid is SYSID_MYGCS
feeds the GCS failsafe; messages addressed to another system or component are ignored (target 0 = broadcast
is ours); ArduPilot's guided-goto item, then the mission protocol, then the table its ``handlers`` table.
Replies go to the requester's link only; state changes that every ground station must see (MISSION_CURRENT,
PARAM_VALUE after a set) are broadcast to the stream destinations and to the requester.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.autopilot import DENIED, Autopilot
from vehicle_sim.autopilot.failsafe import GcsFailsafe
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.mavlink import commands, guided
from vehicle_sim.mavlink import telemetry as tm
from vehicle_sim.mavlink.endpoint import Endpoint, Link
from vehicle_sim.mavlink.mission_server import MissionServer
from vehicle_sim.mavlink.peers import is_gcs_heartbeat
from vehicle_sim.mavlink.reports import Reporter

M = mavlink
SYSID, COMPID = 1, 1
"""The vehicle's MAVLink identity (autopilot component 1)."""


class VehicleServices(Protocol):
    """What the dispatcher needs of the vehicle (implemented by :class:`vehicle_sim.sim.Vehicle`)."""

    ap: Autopilot
    params: ParamStore
    endpoint: Endpoint
    mission: MissionServer
    schedule: tm.Schedule
    reporter: Reporter
    frame: guided.PlanarFrame
    failsafe: GcsFailsafe

    @property
    def t_s(self) -> float:
        """Simulated time, seconds."""
        ...

    def build(self, msg_id: int) -> object | None:
        """Message ``msg_id`` from the current state."""

    def here(self) -> tuple[float, float]:
        """Current planar position (y, z)."""

    def set_speedup(self, k: float) -> None:
        """SIM_SPEEDUP changed (0 = as fast as possible)."""

    def gcs_heartbeat(self) -> None:
        """A ground-station heartbeat arrived."""

    def report_bad(self, text: str) -> None:
        """Input made a handler raise: say so."""


def param_name(raw) -> str:
    """param_id as text (pymavlink may hand bytes or str, NUL padded)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0].strip()


def for_us(msg) -> bool:
    """Target filter: target_system 0/1 and target_component 0/1 where the message has them."""
    ts = getattr(msg, "target_system", None)
    if ts is not None and ts not in (0, SYSID):
        return False
    tc = getattr(msg, "target_component", None)
    return tc is None or tc in (0, COMPID)


class Dispatcher:
    """Handles one received message at a time for the vehicle ``v``."""

    def __init__(self, v: VehicleServices) -> None:
        self.v = v
        self.handlers: dict[str, Callable[[object, Link], None]] = {
            "COMMAND_LONG": self._command,
            "COMMAND_INT": self._command,
            "SET_MODE": self._set_mode,
            "MISSION_SET_CURRENT": self._mission_set_current,
            "PARAM_REQUEST_LIST": self._param_list,
            "PARAM_REQUEST_READ": self._param_read,
            "PARAM_SET": self._param_set,
            "REQUEST_DATA_STREAM": self._data_stream,
            "SET_POSITION_TARGET_LOCAL_NED": self._target_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self._target_global,
            "TIMESYNC": self._timesync,
            "SETUP_SIGNING": self._setup_signing,
        }

    def handle(self, msg, link: Link) -> None:
        """Dispatch one received message."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (SYSID, COMPID):
            return  # our own packets echoed back (e.g. by a router)
        t = msg.get_type()
        if t == "HEARTBEAT":
            self._heartbeat(msg)
            return
        if not for_us(msg):
            return
        if (
            t in ("MISSION_ITEM_INT", "MISSION_ITEM")
            and int(msg.current) in guided.GUIDED_ITEM_CURRENT
            and self.v.mission.upload is None
        ):
            self._guided_item(msg, src, link)
            return
        if self.v.mission.handle(msg, link):
            return
        handler = self.handlers.get(t)
        if handler is not None:
            handler(msg, link)

    # ----- link ----------------------------------------------------------------------------
    def _heartbeat(self, msg) -> None:
        if not is_gcs_heartbeat(msg):
            return
        if msg.get_srcSystem() == int(self.v.params["SYSID_MYGCS"]):
            self.v.failsafe.heard()
        self.v.gcs_heartbeat()

    def _timesync(self, msg, link: Link) -> None:
        if msg.tc1 == 0:
            self.v.endpoint.send(M.MAVLink_timesync_message(int(self.v.t_s * 1e9), msg.ts1), link)

    def _setup_signing(self, msg, link: Link) -> None:
        signing = self.v.endpoint.signing
        text = signing.setup_signing_effect(msg).encode()
        self.v.endpoint.broadcast(M.MAVLink_statustext_message(M.MAV_SEVERITY_NOTICE, text, 0, 0), also=link)
        signing.setup_signing(msg)

    # ----- commands and modes --------------------------------------------------------------
    def _ack(self, command: int, result: int, msg, link: Link) -> None:
        ack = M.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        self.v.endpoint.send(ack, link)

    def _command(self, msg, link: Link) -> None:
        args = commands.CommandArgs.of(msg)
        reply = commands.execute(self.v, args, self.v.report_bad)
        self._ack(args.command, reply.result, msg, link)
        if reply.follow is not None:
            self.v.endpoint.send(reply.follow, link)

    def _set_mode(self, msg, link: Link) -> None:
        if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = DENIED
        else:
            result = self.v.ap.set_mode(int(msg.custom_mode))
        self._ack(M.MAVLINK_MSG_ID_SET_MODE, result, msg, link)  # ArduPilot answers SET_MODE with a COMMAND_ACK

    def _mission_set_current(self, msg, link: Link) -> None:
        if self.v.ap.set_current(int(msg.seq)):
            self.v.endpoint.broadcast(self.v.reporter.mission_current(), also=link)

    # ----- guided targets ------------------------------------------------------------------
    def _refused(self, what: str, exc: guided.TargetRefused, link: Link) -> None:
        text = f"{what} refused: {exc}"[:50]
        self.v.endpoint.send(M.MAVLink_statustext_message(M.MAV_SEVERITY_WARNING, text.encode(), 0, 0), link)

    def _target_local(self, msg, link: Link) -> None:
        try:
            guided.position_target_local(self.v.ap, self.v.frame, msg, self.v.here())
        except guided.TargetRefused as exc:
            self._refused("Guided target", exc, link)

    def _target_global(self, msg, link: Link) -> None:
        try:
            guided.position_target_global(self.v.ap, self.v.frame, msg)
        except guided.TargetRefused as exc:
            self._refused("Guided target", exc, link)

    def _guided_item(self, msg, src: tuple[int, int], link: Link) -> None:
        """ArduPilot's guided "goto" item (current = 2; 3 = altitude only), answered with MISSION_ACK."""
        result = M.MAV_MISSION_ACCEPTED
        try:
            guided.guided_item(self.v.ap, self.v.frame, msg)
        except guided.TargetRefused as exc:
            self._refused("Guided goto", exc, link)
            result = M.MAV_MISSION_ERROR
        self.v.endpoint.send(M.MAVLink_mission_ack_message(src[0], src[1], result, 0), link)

    # ----- parameters and streams ----------------------------------------------------------
    def _param_value(self, name: str):
        params = self.v.params
        d = params.definition(name)
        assert d is not None
        return M.MAVLink_param_value_message(name.encode(), params[name], d.ptype, len(params), params.index_of(name))

    def _param_list(self, msg, link: Link) -> None:
        for d in self.v.params.defs:
            self.v.endpoint.send(self._param_value(d.name), link)

    def _param_read(self, msg, link: Link) -> None:
        params = self.v.params
        name = params.name_at(msg.param_index) if msg.param_index >= 0 else param_name(msg.param_id)
        if name is not None and params.definition(name) is not None:
            self.v.endpoint.send(self._param_value(name), link)

    def _param_set(self, msg, link: Link) -> None:
        name, value = param_name(msg.param_id), float(msg.param_value)
        params = self.v.params
        if params.definition(name) is None:
            self.v.ap.say(f"Param set: unknown {name}"[:50], M.MAV_SEVERITY_WARNING)
            return  # no PARAM_VALUE for a name the vehicle does not have (spec)
        ok, reason = params.set(name, value)
        if not ok:
            self.v.ap.say(f"Param set refused: {reason}"[:50], M.MAV_SEVERITY_WARNING)
            self.v.endpoint.send(self._param_value(name), link)  # the unchanged value: the set did not take
            return
        if name == "SIM_SPEEDUP":
            self.v.set_speedup(value)
        self.v.endpoint.broadcast(self._param_value(name), also=link)  # broadcast, as the protocol asks

    def _data_stream(self, msg, link: Link) -> None:
        stream_id, rate_hz, start = int(msg.req_stream_id), float(msg.req_message_rate), bool(msg.start_stop)
        groups = tm.STREAM_GROUPS.keys() if stream_id == M.MAV_DATA_STREAM_ALL else [stream_id]
        for g in groups:
            for mid in tm.STREAM_GROUPS.get(g, ()):
                self.v.schedule.set_interval(mid, 1e6 / rate_hz if start and rate_hz > 0 else -1, self.v.t_s)
