"""The one telemetry decoder: a vehicle's MAVLink messages as planar poses, armed state, flight mode, landed
state and current / reached mission items.

Planar frame (the design card): ``y`` = LOCAL_POSITION_NED east, ``z`` = -down, ``theta`` = ATTITUDE roll.
Pose sources, as a vehicle or a motion-capture rig provides them:

* ``LOCAL_POSITION_NED`` (y, z, vy, vz) with the roll and roll rate of the latest ``ATTITUDE`` at or before it;
* ``ATT_POS_MOCAP`` (x north, y east, z down, attitude quaternion): roll from the quaternion (ZYX Euler),
  velocities left to the ingest's differentiation.

Mode names come from pymavlink's tables (``mavutil.mode_mapping_acm`` for copters, by MAV_TYPE), never from a
table of our own. :func:`decode` turns one message into one typed value; :class:`VehicleState` folds those values
into "what the vehicle is doing now"; :class:`PoseAssembler` pairs positions with attitudes into pose samples.
Used by the demonstration ingest of tlogs, ``gcs record``, the flight monitor of ``gcs fly`` and the flight-log
reader of ``gcs review``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from groundstation.wire.dialect import mavlink, mavutil
from vehicle_sim.protocol.geodesy import Home

POSE_MESSAGES = frozenset({"LOCAL_POSITION_NED", "ATTITUDE", "ATT_POS_MOCAP"})


# ------------------------------------------------------------------------------------------------ values


@dataclass(frozen=True)
class LocalPosition:
    """LOCAL_POSITION_NED in the planar frame."""

    t_boot_s: float
    y_m: float
    z_m: float
    vy_m_s: float
    vz_m_s: float


@dataclass(frozen=True)
class Attitude:
    """ATTITUDE roll (the planar theta) and roll rate, pitch and yaw (a 3-D vehicle's heading)."""

    t_boot_s: float
    roll_rad: float
    rollspeed_rad_s: float
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class MocapPose:
    """ATT_POS_MOCAP in the planar frame (its time is the sender's ``time_usec``)."""

    t_s: float
    y_m: float
    z_m: float
    theta_rad: float


@dataclass(frozen=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT: degrees and metres above home."""

    t_boot_s: float
    lat_deg: float
    lon_deg: float
    relative_alt_m: float


@dataclass(frozen=True)
class Hud:
    """VFR_HUD speeds."""

    groundspeed_m_s: float
    climb_m_s: float


@dataclass(frozen=True)
class Status:
    """A vehicle HEARTBEAT: armed flag and flight mode (custom mode number and pymavlink's name for it)."""

    armed: bool
    custom_mode: int
    mode: str


@dataclass(frozen=True)
class MissionCurrent:
    """MISSION_CURRENT: the item being flown and the MISSION_STATE (0 when the vehicle does not send it)."""

    t_boot_s: float | None
    seq: int
    state: int
    total: int = 0
    """Items on the vehicle after home (0: not sent, 65535: no mission)."""


@dataclass(frozen=True)
class ItemReached:
    """MISSION_ITEM_REACHED."""

    seq: int


@dataclass(frozen=True)
class LandedState:
    """EXTENDED_SYS_STATE landed state (MAV_LANDED_STATE)."""

    state: int

    @property
    def on_ground(self) -> bool:
        """MAV_LANDED_STATE_ON_GROUND."""
        return self.state == mavlink.MAV_LANDED_STATE_ON_GROUND


@dataclass(frozen=True)
class HomePosition:
    """HOME_POSITION."""

    home: Home


@dataclass(frozen=True)
class StatusText:
    """STATUSTEXT: severity (MAV_SEVERITY, 0 = emergency) and text."""

    severity: int
    text: str

    @property
    def is_error(self) -> bool:
        """Severity ERROR or worse."""
        return self.severity <= mavlink.MAV_SEVERITY_ERROR

    @property
    def is_warning(self) -> bool:
        """Severity WARNING or worse."""
        return self.severity <= mavlink.MAV_SEVERITY_WARNING


Telemetry = (
    LocalPosition
    | Attitude
    | MocapPose
    | GlobalPosition
    | Hud
    | Status
    | MissionCurrent
    | ItemReached
    | LandedState
    | HomePosition
    | StatusText
)


# ------------------------------------------------------------------------------------------------ decoding


def mode_name(mav_type: int, custom_mode: int) -> str:
    """pymavlink's name of an ArduPilot custom mode for this vehicle type (``mode 42`` if it has none)."""
    mapping = mavutil.mode_mapping_bynumber(mav_type) or mavutil.mode_mapping_acm
    return mapping.get(int(custom_mode), f"mode {int(custom_mode)}")


def mode_number(mav_type: int, name: str) -> int | None:
    """ArduPilot custom-mode number of a mode name for this vehicle type (None if pymavlink knows no such mode)."""
    mapping = mavutil.mode_mapping_byname(mav_type) or {v: k for k, v in mavutil.mode_mapping_acm.items()}
    number = mapping.get(name.upper())
    return None if number is None else int(number)


def known_modes(mav_type: int) -> list[str]:
    """Mode names pymavlink knows for this vehicle type."""
    return sorted(mavutil.mode_mapping_byname(mav_type) or {})


def roll_from_quaternion(w: float, x: float, y: float, z: float) -> float:
    """Roll (rotation about the body x / north axis) of a unit quaternion, ZYX Euler convention."""
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


def is_vehicle_heartbeat(msg: Any) -> bool:
    """True for a HEARTBEAT from a vehicle (not a GCS, gimbal, ADS-B or onboard computer, autopilot valid)."""
    if msg.get_type() != "HEARTBEAT" or msg.get_srcSystem() == 0:
        return False
    if msg.get_srcComponent() == mavlink.MAV_COMP_ID_GIMBAL:
        return False
    if msg.type in (
        mavlink.MAV_TYPE_GCS,
        mavlink.MAV_TYPE_GIMBAL,
        mavlink.MAV_TYPE_ADSB,
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
    ):
        return False
    return msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID


def statustext_of(msg: Any) -> str:
    """The text of a STATUSTEXT without its NUL padding."""
    return str(msg.text).rstrip("\x00")


def _boot_s(msg: Any) -> float:
    return msg.time_boot_ms / 1000.0


_DECODERS: dict[str, Callable[[Any], Telemetry]] = {
    "LOCAL_POSITION_NED": lambda m: LocalPosition(_boot_s(m), float(m.y), -float(m.z), float(m.vy), -float(m.vz)),
    "ATTITUDE": lambda m: Attitude(_boot_s(m), float(m.roll), float(m.rollspeed), float(m.pitch), float(m.yaw)),
    "ATT_POS_MOCAP": lambda m: MocapPose(
        m.time_usec / 1e6, float(m.y), -float(m.z), roll_from_quaternion(*(float(v) for v in m.q))
    ),
    "GLOBAL_POSITION_INT": lambda m: GlobalPosition(_boot_s(m), m.lat / 1e7, m.lon / 1e7, m.relative_alt / 1000.0),
    "VFR_HUD": lambda m: Hud(float(m.groundspeed), float(m.climb)),
    "HEARTBEAT": lambda m: Status(
        bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), int(m.custom_mode), mode_name(m.type, m.custom_mode)
    ),
    "MISSION_CURRENT": lambda m: MissionCurrent(
        None, int(m.seq), int(getattr(m, "mission_state", 0) or 0), int(getattr(m, "total", 0) or 0)
    ),
    "MISSION_ITEM_REACHED": lambda m: ItemReached(int(m.seq)),
    "EXTENDED_SYS_STATE": lambda m: LandedState(int(m.landed_state)),
    "HOME_POSITION": lambda m: HomePosition(Home(m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)),
    "STATUSTEXT": lambda m: StatusText(int(m.severity), statustext_of(m)),
}
TELEMETRY_MESSAGES = frozenset(_DECODERS)
"""Message types :func:`decode` understands."""


def decode(msg: Any) -> Telemetry | None:
    """The typed value of one vehicle message, or None for a message this decoder does not use (or a HEARTBEAT
    of something that is not a vehicle, or values that make no sense, such as a home off the globe)."""
    kind = msg.get_type()
    decoder = _DECODERS.get(kind)
    if decoder is None or (kind == "HEARTBEAT" and not is_vehicle_heartbeat(msg)):
        return None
    try:
        return decoder(msg)
    except (ValueError, TypeError, AttributeError):
        return None


# ------------------------------------------------------------------------------------------------ state


@dataclass
class VehicleState:
    """What the vehicle is doing, folded from its telemetry (feed it with :meth:`update`, in arrival order)."""

    t_boot_s: float = 0.0
    """Latest vehicle boot time seen (seconds)."""
    armed: bool | None = None
    custom_mode: int | None = None
    mode: str | None = None
    landed_state: int = mavlink.MAV_LANDED_STATE_UNDEFINED
    current_seq: int = 0
    mission_state: int = 0
    reached: set[int] = field(default_factory=set)
    position: tuple[float, float] | None = None
    """Latest planar (y_m, z_m)."""
    roll_rad: float | None = None
    home: Home | None = None
    seen_airborne: bool = False
    """Ever reported in the air (landed state, or more than ``AIRBORNE_ALT_M`` above home)."""

    AIRBORNE_ALT_M = 0.2

    def update(self, msg: Any) -> Telemetry | None:
        """Fold one message in; returns its decoded value (None if it carries nothing for the state)."""
        value = decode(msg)
        if hasattr(msg, "time_boot_ms"):
            self.t_boot_s = msg.time_boot_ms / 1000.0
        if isinstance(value, Status):
            self.armed, self.custom_mode, self.mode = value.armed, value.custom_mode, value.mode
        elif isinstance(value, LocalPosition):
            self.position = (value.y_m, value.z_m)
            self.seen_airborne |= value.z_m > self.AIRBORNE_ALT_M
        elif isinstance(value, Attitude):
            self.roll_rad = value.roll_rad
        elif isinstance(value, MissionCurrent):
            self.current_seq, self.mission_state = value.seq, value.state
        elif isinstance(value, ItemReached):
            self.reached.add(value.seq)
        elif isinstance(value, LandedState):
            self.landed_state = value.state
            self.seen_airborne |= value.state in (
                mavlink.MAV_LANDED_STATE_IN_AIR,
                mavlink.MAV_LANDED_STATE_TAKEOFF,
                mavlink.MAV_LANDED_STATE_LANDING,
            )
        elif isinstance(value, HomePosition):
            self.home = value.home
        return value

    @property
    def mission_complete(self) -> bool:
        """MISSION_CURRENT reports MISSION_STATE_COMPLETE."""
        return self.mission_state == mavlink.MISSION_STATE_COMPLETE

    @property
    def on_ground(self) -> bool:
        """EXTENDED_SYS_STATE says on the ground."""
        return self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


class StatusTextAssembler:
    """Joins STATUSTEXT chunks into whole texts (MAVLink 2: ``id`` names a long text, ``chunk_seq`` orders its
    chunks, a chunk shorter than the 50-character field is the last; ``id`` 0 is a text of one chunk)."""

    MAX_PENDING = 16

    def __init__(self) -> None:
        self._pending: dict[tuple[int, int, int], dict[int, str]] = {}

    def add(self, msg: Any) -> str | None:
        """Take one STATUSTEXT; the whole text once its last chunk is in, else None."""
        text = statustext_of(msg)
        text_id = int(getattr(msg, "id", 0) or 0)
        if text_id == 0:
            return text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), text_id)
        chunks = self._pending.setdefault(key, {})
        chunks[int(getattr(msg, "chunk_seq", 0) or 0)] = text
        if len(self._pending) > self.MAX_PENDING:
            self._pending.pop(next(iter(self._pending)))
        last = [seq for seq, chunk in chunks.items() if len(chunk) < STATUSTEXT_CHUNK]
        if not last or set(chunks) != set(range(min(last) + 1)):
            return None
        del self._pending[key]
        return "".join(chunks[seq] for seq in range(min(last) + 1))


STATUSTEXT_CHUNK = 50
"""Characters in one STATUSTEXT text field."""


# ------------------------------------------------------------------------------------------------ poses


@dataclass(frozen=True)
class PoseSample:
    """One demonstration sample: time, pose and (if known) its rates."""

    t_s: float
    y_m: float
    z_m: float
    theta_rad: float
    vy_m_s: float = math.nan
    vz_m_s: float = math.nan
    omega_rad_s: float = math.nan

    @property
    def has_rates(self) -> bool:
        """Whether the velocities were measured (not NaN)."""
        return not (math.isnan(self.vy_m_s) or math.isnan(self.vz_m_s) or math.isnan(self.omega_rad_s))


class PoseAssembler:
    """Feed pose messages from one vehicle in arrival order; :meth:`add` returns a sample when one is complete."""

    def __init__(self) -> None:
        self._attitude: Attitude | None = None

    def add(self, msg: Any) -> PoseSample | None:
        """Take one message; return a new sample if it completes one."""
        return self.add_value(decode(msg))

    def add_value(self, value: Telemetry | None) -> PoseSample | None:
        """Take one decoded value; return a new sample if it completes one."""
        if isinstance(value, Attitude):
            self._attitude = value
        elif isinstance(value, LocalPosition) and self._attitude is not None:
            att = self._attitude
            return PoseSample(
                value.t_boot_s, value.y_m, value.z_m, att.roll_rad, value.vy_m_s, value.vz_m_s, att.rollspeed_rad_s
            )
        elif isinstance(value, MocapPose):
            return PoseSample(value.t_s, value.y_m, value.z_m, value.theta_rad)
        return None


def samples_to_arrays(samples: Iterable[PoseSample]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(t_s, pose[N,3], vel[N,3] or None)``; repeated time stamps keep the last sample."""
    by_time: dict[float, PoseSample] = {}
    for s in samples:
        by_time[s.t_s] = s
    ordered = [by_time[t] for t in sorted(by_time)]
    t = np.array([s.t_s for s in ordered])
    pose = np.array([[s.y_m, s.z_m, s.theta_rad] for s in ordered]).reshape(-1, 3)
    if ordered and all(s.has_rates for s in ordered):
        vel = np.array([[s.vy_m_s, s.vz_m_s, s.omega_rad_s] for s in ordered])
        return t, pose, vel
    return t, pose, None
