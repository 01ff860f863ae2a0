"""COMMAND_LONG and COMMAND_INT: every command addressed to the vehicle gets exactly one COMMAND_ACK.

Each supported command has a short handler in :data:`HANDLERS` that reads its parameters through
:class:`CommandArgs` (a parameter that must be a number and is NaN, infinite, fractional or out of range is
refused with MAV_RESULT_DENIED, never raised on) and returns a :class:`Reply`; an unknown command is
UNSUPPORTED. A handler that raises anyway (a bug) is answered MAV_RESULT_FAILED and reported, so a sender is
never left retrying into silence. The command table (see docs/vehicle_sim.md) uses pymavlink's MAV_CMD names.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.autopilot import FORCE_ARM_MAGIC, FORCE_DISARM_MAGIC, Autopilot
from vehicle_sim.autopilot.modes import LAND, RTL
from vehicle_sim.mavlink import guided
from vehicle_sim.mavlink import telemetry as tm
from vehicle_sim.protocol.mission_item import FRAMES_AMSL, FRAMES_GLOBAL

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
FAILED = M.MAV_RESULT_FAILED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED

REQUESTABLE = frozenset(
    {
        tm.ID_HEARTBEAT,
        tm.ID_SYS_STATUS,
        tm.ID_SYSTEM_TIME,
        tm.ID_GPS_RAW_INT,
        tm.ID_ATTITUDE,
        tm.ID_ATTITUDE_QUATERNION,
        tm.ID_LOCAL_POSITION_NED,
        tm.ID_GLOBAL_POSITION_INT,
        tm.ID_MISSION_CURRENT,
        tm.ID_VFR_HUD,
        tm.ID_EXTENDED_SYS_STATE,
        tm.ID_HOME_POSITION,
        tm.ID_AUTOPILOT_VERSION,
    }
)
"""Messages MAV_CMD_REQUEST_MESSAGE can produce."""
NOT_STREAMABLE = frozenset({tm.ID_HOME_POSITION, tm.ID_AUTOPILOT_VERSION})
"""Requestable once, but not given a stream rate."""


@dataclass(frozen=True)
class CommandArgs:
    """One COMMAND_LONG / COMMAND_INT: param1..7 (COMMAND_INT's x/y are the raw int32) and the frame."""

    command: int
    p: tuple[float, ...]
    frame: int | None
    """None for COMMAND_LONG."""

    @classmethod
    def of(cls, msg) -> CommandArgs:
        """From a received COMMAND_LONG or COMMAND_INT."""
        if msg.get_type() == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            return cls(int(msg.command), tuple(float(v) for v in p), int(msg.frame))
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return cls(int(msg.command), tuple(float(v) for v in p), None)

    def whole(self, index: int, lo: float, hi: float, unset: int | None = None) -> int | None:
        """param<index> as an int if it is a whole number in [lo, hi]; ``unset`` for NaN; None (refuse) otherwise."""
        v = self.p[index - 1]
        if math.isnan(v):
            return unset
        if not (math.isfinite(v) and lo <= v <= hi and v == int(v)):
            return None
        return int(v)


@dataclass(frozen=True)
class Reply:
    """A command's result, and a message to send the requester after the ACK (or None)."""

    result: int
    follow: object | None = None


class CommandContext(Protocol):
    """What the handlers may use of the vehicle."""

    ap: Autopilot
    frame: guided.PlanarFrame
    schedule: tm.Schedule

    @property
    def t_s(self) -> float:
        """Simulated time, seconds."""
        ...

    def build(self, msg_id: int) -> object | None:
        """Message ``msg_id`` from the current state (for a follow-up reply)."""


Handler = Callable[[CommandContext, CommandArgs], Reply]


def _set_mode(ctx: CommandContext, a: CommandArgs) -> Reply:
    base = a.whole(1, 0, 255)
    mode = a.whole(2, 0, 2**32 - 1)
    if base is None or mode is None or not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return Reply(DENIED)
    return Reply(ctx.ap.set_mode(mode))


def _arm_disarm(ctx: CommandContext, a: CommandArgs) -> Reply:
    """ArduPilot's ``handle_command_component_arm_disarm``: p1 1 arms (p2 2989 skips the checks), p1 0 disarms
    (p2 21196 even in the air); each magic number forces its own direction only."""
    if a.p[0] == 1.0:
        return Reply(ctx.ap.arm(a.p[1] == FORCE_ARM_MAGIC))
    if a.p[0] == 0.0:
        return Reply(ctx.ap.disarm(a.p[1] == FORCE_DISARM_MAGIC))
    return Reply(DENIED)


def _takeoff(ctx: CommandContext, a: CommandArgs) -> Reply:
    alt = a.p[6]
    if a.frame is not None and a.frame in FRAMES_AMSL:
        alt -= ctx.ap.home_location.alt_m
    return Reply(ctx.ap.takeoff(alt))


def _set_home(ctx: CommandContext, a: CommandArgs) -> Reply:
    """MAV_CMD_DO_SET_HOME as ArduPilot's ``handle_command_do_set_home``: p1 = 1, or lat = lon = 0, is the
    current location; otherwise p5/p6/p7 (COMMAND_LONG: degrees and metres AMSL; COMMAND_INT: x/y degrees x 1e7
    in its frame, an altitude above home relative to the current one). A location that is not one (not finite,
    out of range, a local frame) is DENIED; one the vehicle refuses (over 50 km from its origin, off the planar
    vehicle's line) FAILED, as ArduPilot's ``set_home`` failing."""
    ap = ctx.ap
    if a.p[0] == 1.0:
        return Reply(ACCEPTED if not ap.set_home_here() else FAILED)
    if a.frame is None:
        lat, lon, alt, frame = a.p[4], a.p[5], a.p[6], M.MAV_FRAME_GLOBAL
    else:
        lat, lon, alt, frame = a.p[4] * 1e-7, a.p[5] * 1e-7, a.p[6], a.frame
    if lat == 0 and lon == 0:
        return Reply(ACCEPTED if not ap.set_home_here() else FAILED)
    if frame not in FRAMES_GLOBAL or not all(math.isfinite(v) for v in (lat, lon, alt)):
        return Reply(DENIED)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return Reply(DENIED)
    alt_amsl = alt if frame in FRAMES_AMSL else ap.home_location.alt_m + alt
    refusal = ap.set_home(lat, lon, alt_amsl)
    if refusal:
        ap.say(f"Set home failed: {refusal}"[:50], M.MAV_SEVERITY_WARNING)
        return Reply(FAILED)
    return Reply(ACCEPTED)


def _land(ctx: CommandContext, a: CommandArgs) -> Reply:
    return Reply(ctx.ap.set_mode(LAND) if ctx.ap.flying else FAILED)


def _rtl(ctx: CommandContext, a: CommandArgs) -> Reply:
    return Reply(ctx.ap.set_mode(RTL) if ctx.ap.flying else FAILED)


def _mission_start(ctx: CommandContext, a: CommandArgs) -> Reply:
    first = a.whole(1, 0, 65535, unset=0)
    return Reply(DENIED if first is None else ctx.ap.mission_start(first))


def _set_mission_current(ctx: CommandContext, a: CommandArgs) -> Reply:
    seq = a.whole(1, -1, 65535, unset=-1)
    if seq is None:
        return Reply(DENIED)
    return Reply(ACCEPTED if ctx.ap.set_current(seq, reset=a.p[1] == 1.0) else DENIED)


def _change_speed(ctx: CommandContext, a: CommandArgs) -> Reply:
    return Reply(ctx.ap.change_speed(a.p[0], a.p[1]))


def _reposition(ctx: CommandContext, a: CommandArgs) -> Reply:
    return Reply(guided.reposition(ctx.ap, ctx.frame, a.p, a.frame))


def _get_home(ctx: CommandContext, a: CommandArgs) -> Reply:
    return Reply(ACCEPTED, ctx.build(tm.ID_HOME_POSITION))


def _request_message(ctx: CommandContext, a: CommandArgs) -> Reply:
    mid = a.whole(1, 0, 2**24 - 1)
    if mid is None or mid not in REQUESTABLE:
        return Reply(DENIED)
    return Reply(ACCEPTED, ctx.build(mid))


def _capabilities(ctx: CommandContext, a: CommandArgs) -> Reply:
    return Reply(ACCEPTED, ctx.build(tm.ID_AUTOPILOT_VERSION) if a.p[0] == 1.0 else None)


def _set_message_interval(ctx: CommandContext, a: CommandArgs) -> Reply:
    mid = a.whole(1, 0, 2**24 - 1)
    interval_us = a.p[1]
    if (
        mid is None
        or mid not in REQUESTABLE
        or mid in NOT_STREAMABLE
        or not math.isfinite(interval_us)
        or interval_us < -1
    ):
        return Reply(DENIED)
    ctx.schedule.set_interval(mid, interval_us, ctx.t_s)
    return Reply(ACCEPTED)


def _get_message_interval(ctx: CommandContext, a: CommandArgs) -> Reply:
    mid = a.whole(1, 0, 2**24 - 1)
    if mid is None or mid not in REQUESTABLE:
        return Reply(DENIED)
    return Reply(ACCEPTED, M.MAVLink_message_interval_message(mid, ctx.schedule.interval_us(mid)))


HANDLERS: dict[int, Handler] = {
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_GET_HOME_POSITION: _get_home,
    M.MAV_CMD_DO_SET_HOME: _set_home,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _capabilities,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
}
"""The supported commands; everything else is answered UNSUPPORTED."""


def execute(ctx: CommandContext, a: CommandArgs, report: Callable[[str], None]) -> Reply:
    """Run one command; never raises (a handler's exception is reported and answered FAILED)."""
    handler = HANDLERS.get(a.command)
    if handler is None:
        return Reply(UNSUPPORTED)
    try:
        return handler(ctx, a)
    except Exception as exc:  # noqa: BLE001 - a bug must still be answered, never leave the sender retrying
        report(f"Ignored bad COMMAND {a.command}: {type(exc).__name__}: {exc}")
        return Reply(FAILED)
