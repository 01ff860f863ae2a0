"""Telemetry: which messages stream at which rate (sim time), and how each is built from the state.

Rates are settable per message (SET_MESSAGE_INTERVAL) and per ArduPilot stream
group (REQUEST_DATA_STREAM). The reported pose carries small seeded Gaussian
noise (SIM_NOISE_POS / SIM_NOISE_ATT); the physics itself is noise free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.model.planar import IOMEGA, ITHETA, IVY, IVZ, IY, IZ
from vehicle_sim.protocol.angles import wrap_angle
from vehicle_sim.protocol.geodesy import Home, east_to_lon_deg

M = mavlink
ID_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
ID_SYS_STATUS = M.MAVLINK_MSG_ID_SYS_STATUS
ID_SYSTEM_TIME = M.MAVLINK_MSG_ID_SYSTEM_TIME
ID_GPS_RAW_INT = M.MAVLINK_MSG_ID_GPS_RAW_INT
ID_ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
ID_ATTITUDE_QUATERNION = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
ID_LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ID_GLOBAL_POSITION_INT = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
ID_MISSION_CURRENT = M.MAVLINK_MSG_ID_MISSION_CURRENT
ID_VFR_HUD = M.MAVLINK_MSG_ID_VFR_HUD
ID_EXTENDED_SYS_STATE = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
ID_HOME_POSITION = M.MAVLINK_MSG_ID_HOME_POSITION
ID_AUTOPILOT_VERSION = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION

DEFAULT_RATES_HZ: dict[int, float] = {
    ID_HEARTBEAT: 1.0,
    ID_SYS_STATUS: 1.0,
    ID_SYSTEM_TIME: 1.0,
    ID_GPS_RAW_INT: 1.0,
    ID_ATTITUDE: 10.0,
    ID_ATTITUDE_QUATERNION: 10.0,
    ID_LOCAL_POSITION_NED: 10.0,
    ID_GLOBAL_POSITION_INT: 10.0,
    ID_MISSION_CURRENT: 1.0,
    ID_VFR_HUD: 1.0,
    ID_EXTENDED_SYS_STATE: 1.0,
}
"""Default stream rates in Hz of sim time."""
CARRY_POSE_RATE_HZ = 25.0
"""Pose messages in carried mode (a motion-capture stream is recorded from them)."""

STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (ID_GPS_RAW_INT,),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (ID_SYS_STATUS, ID_GPS_RAW_INT, ID_MISSION_CURRENT),
    M.MAV_DATA_STREAM_POSITION: (ID_GLOBAL_POSITION_INT, ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (ID_ATTITUDE, ID_ATTITUDE_QUATERNION),
    M.MAV_DATA_STREAM_EXTRA2: (ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (ID_EXTENDED_SYS_STATE, ID_SYSTEM_TIME),
}
"""ArduPilot-style REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_ALL = every group)."""

CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
"""AUTOPILOT_VERSION capabilities: what this vehicle really implements (fence and rally items included)."""
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
)
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | M.FIRMWARE_VERSION_TYPE_DEV
"""vehicle_sim 0.1.0 (dev), encoded major|minor|patch|type as QGC decodes it."""


class Schedule:
    """Per-message intervals and next-due times, in sim seconds."""

    def __init__(self, rates_hz: dict[int, float]) -> None:
        self.defaults = dict(rates_hz)
        self.interval_s: dict[int, float] = {k: 1.0 / v for k, v in rates_hz.items() if v > 0}
        self.next_s: dict[int, float] = {k: 0.0 for k in self.interval_s}

    def set_interval(self, msg_id: int, interval_us: float, now_s: float) -> None:
        """SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, > 0 that interval."""
        if interval_us < 0:
            self.interval_s.pop(msg_id, None)
            self.next_s.pop(msg_id, None)
            return
        if interval_us == 0:
            rate = self.defaults.get(msg_id, 0.0)
            if rate <= 0:
                self.interval_s.pop(msg_id, None)
                self.next_s.pop(msg_id, None)
                return
            interval_s = 1.0 / rate
        else:
            interval_s = interval_us * 1e-6
        self.interval_s[msg_id] = interval_s
        self.next_s[msg_id] = now_s

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL reply value: -1 if not streamed."""
        s = self.interval_s.get(msg_id)
        return -1 if s is None else int(round(s * 1e6))

    def due(self, now_s: float) -> list[int]:
        """Message ids due at ``now_s`` (and reschedule them)."""
        out = []
        for k, t in self.next_s.items():
            if now_s + 1e-9 >= t:
                out.append(k)
                iv = self.interval_s[k]
                nt = t + iv
                self.next_s[k] = nt if nt > now_s else now_s + iv
        return out


@dataclass
class Noise:
    """Seeded measurement noise on the reported pose, drawn in batches for speed."""

    rng: np.random.Generator
    batch: int = 4096

    def __post_init__(self) -> None:
        self._buf = self.rng.standard_normal((self.batch, 2))
        self._i = 0

    def sample(self, pos_sigma_m: float, att_sigma_rad: float) -> tuple[float, float, float]:
        """(dy, dz, dtheta) noise."""
        if self._i + 2 > self.batch:
            self._buf = self.rng.standard_normal((self.batch, 2))
            self._i = 0
        a = self._buf[self._i]
        b = self._buf[self._i + 1]
        self._i += 2
        return pos_sigma_m * a[0], pos_sigma_m * a[1], att_sigma_rad * b[0]


@dataclass(frozen=True)
class Pose:
    """The pose and rates as reported (noise included)."""

    y_m: float
    z_m: float
    theta_rad: float
    vy_m_s: float
    vz_m_s: float
    omega_rad_s: float


def reported_pose(x: np.ndarray, noise: tuple[float, float, float]) -> Pose:
    """Pose with noise added; theta wrapped to (-pi, pi]."""
    return Pose(
        float(x[IY]) + noise[0],
        float(x[IZ]) + noise[1],
        float(wrap_angle(float(x[ITHETA]) + noise[2])),
        float(x[IVY]),
        float(x[IVZ]),
        float(x[IOMEGA]),
    )


def attitude(t_ms: int, p: Pose):
    """ATTITUDE: roll = theta, pitch = yaw = 0 (the planar frame of docs/architecture.md)."""
    return M.MAVLink_attitude_message(t_ms, p.theta_rad, 0.0, 0.0, p.omega_rad_s, 0.0, 0.0)


def attitude_quaternion(t_ms: int, p: Pose):
    """ATTITUDE_QUATERNION: a rotation by theta about the north axis."""
    h = 0.5 * p.theta_rad
    return M.MAVLink_attitude_quaternion_message(
        t_ms, math.cos(h), math.sin(h), 0.0, 0.0, p.omega_rad_s, 0.0, 0.0, [0.0] * 4
    )


def local_position_ned(t_ms: int, p: Pose):
    """LOCAL_POSITION_NED: north 0, east y, down -z (and the same for the velocity)."""
    return M.MAVLink_local_position_ned_message(t_ms, 0.0, p.y_m, -p.z_m, 0.0, p.vy_m_s, -p.vz_m_s)


def global_position_int(t_ms: int, p: Pose, home: Home, home_up_m: float = 0.0):
    """GLOBAL_POSITION_INT: the origin's latitude, longitude east of it by y, altitude origin + z (mm), relative
    altitude above home (``home_up_m``: home's height above the origin)."""
    return M.MAVLink_global_position_int_message(
        t_ms,
        int(round(home.lat_deg * 1e7)),
        int(round(east_to_lon_deg(p.y_m, home) * 1e7)),
        int(round((home.alt_m + p.z_m) * 1000.0)),
        int(round((p.z_m - home_up_m) * 1000.0)),
        0,
        int(round(p.vy_m_s * 100.0)),
        int(round(-p.vz_m_s * 100.0)),
        0,
    )


def gps_raw_int(t_us: int, p: Pose, home: Home):
    """GPS_RAW_INT: a 3D fix at the reported position, course east or west."""
    speed = abs(p.vy_m_s)
    cog = 65535 if speed < 0.05 else (9000 if p.vy_m_s > 0 else 27000)
    return M.MAVLink_gps_raw_int_message(
        t_us,
        M.GPS_FIX_TYPE_3D_FIX,
        int(round(home.lat_deg * 1e7)),
        int(round(east_to_lon_deg(p.y_m, home) * 1e7)),
        int(round((home.alt_m + p.z_m) * 1000.0)),
        100,
        100,
        int(round(speed * 100.0)),
        cog,
        12,
    )


def vfr_hud(p: Pose, home: Home, throttle_pct: int):
    """VFR_HUD: ground speed, altitude AMSL, climb rate, throttle percent."""
    speed = abs(p.vy_m_s)
    return M.MAVLink_vfr_hud_message(speed, speed, 0, throttle_pct, home.alt_m + p.z_m, p.vz_m_s)


def sys_status(prearm_ok: bool, armed: bool, fence_enabled: bool, fence_breached: bool):
    """SYS_STATUS: sensor bits (PREARM_CHECK healthy when the checks pass, GEOFENCE), no battery simulated."""
    fence = M.MAV_SYS_STATUS_GEOFENCE
    health = SENSORS | (M.MAV_SYS_STATUS_PREARM_CHECK if prearm_ok else 0) | (0 if fence_breached else fence)
    present = SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK | fence
    enabled = SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK | (fence if fence_enabled else 0)
    if not armed:
        enabled &= ~M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    # No battery is simulated: voltage UINT16_MAX, current -1, remaining -1 mean "not measured".
    return M.MAVLink_sys_status_message(present, enabled, health, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)


def system_time(unix_us: int, t_ms: int):
    """SYSTEM_TIME: the wall clock at boot plus sim time (what a GPS would give), and the time since boot."""
    return M.MAVLink_system_time_message(unix_us, t_ms)


def home_position(home: Home, t_us: int):
    """HOME_POSITION at ``home`` (the origin, or where DO_SET_HOME moved it)."""
    return M.MAVLink_home_position_message(
        int(round(home.lat_deg * 1e7)),
        int(round(home.lon_deg * 1e7)),
        int(round(home.alt_m * 1000.0)),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        t_us,
    )


def autopilot_version():
    """AUTOPILOT_VERSION with the capabilities this vehicle really implements."""
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES,
        FLIGHT_SW_VERSION,
        0,
        0,
        0,
        list(b"vehsim01"),
        [0] * 8,
        [0] * 8,
        0,
        0,
        0x5653494D00000001,
        [0] * 18,
    )
