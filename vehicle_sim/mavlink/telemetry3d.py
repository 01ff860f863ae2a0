"""Telemetry of the 3-D vehicle: the pose messages built from the quad3d state, as ArduCopter sends them.

Positions: LOCAL_POSITION_NED north, east, down of home; GLOBAL_POSITION_INT latitude and longitude from
the tangent-plane offsets (:func:`vehicle_sim.protocol.geodesy.global_from_offsets`), altitude AMSL and
relative to home, ground velocity in cm/s NED and the heading in centidegrees [0, 36000). ATTITUDE: ZYX
roll, pitch, yaw of the attitude quaternion and the body rates. The reported position carries the GPS
error (:class:`vehicle_sim.plant.disturbance.GpsError`) plus white noise; the physics is noise free.
The builders have the names and signatures of the planar ones in :mod:`vehicle_sim.mavlink.telemetry`, so the
reporter takes either module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.model import quad3d
from vehicle_sim.model.rotation import euler_from_quaternion, quaternion_from_euler
from vehicle_sim.protocol.geodesy import Home, global_from_offsets

M = mavlink


@dataclass(frozen=True)
class Pose3D:
    """The pose and rates as reported (noise included); angles in radians, ZYX Euler, yaw in (-pi, pi]."""

    north_m: float
    east_m: float
    up_m: float
    v_north_m_s: float
    v_east_m_s: float
    v_up_m_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_rad_s: tuple[float, float, float]

    @property
    def ground_speed_m_s(self) -> float:
        """Horizontal speed."""
        return math.hypot(self.v_north_m_s, self.v_east_m_s)


def reported_pose_3d(x: np.ndarray, pos_error_m: np.ndarray, att_error_rad: np.ndarray) -> Pose3D:
    """Pose of quad3d state ``x`` with a position error (north, east, up) and an attitude error (roll, pitch, yaw)."""
    roll, pitch, yaw = (float(a) for a in euler_from_quaternion(x[quad3d.QUAT]))
    yaw = math.remainder(yaw + float(att_error_rad[2]), 2.0 * math.pi)
    pos = x[quad3d.POS] + pos_error_m
    vel = x[quad3d.VEL]
    p, q, r = (float(v) for v in x[quad3d.RATES])
    return Pose3D(
        float(pos[0]),
        float(pos[1]),
        float(pos[2]),
        float(vel[0]),
        float(vel[1]),
        float(vel[2]),
        roll + float(att_error_rad[0]),
        pitch + float(att_error_rad[1]),
        yaw,
        (p, q, r),
    )


def _heading_cdeg(yaw_rad: float) -> int:
    return int(round(math.degrees(yaw_rad) * 100.0)) % 36000


def _lat_lon_e7(p: Pose3D, home: Home) -> tuple[int, int]:
    lat, lon = global_from_offsets(p.north_m, p.east_m, home)
    return int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7))


def attitude(t_ms: int, p: Pose3D):
    """ATTITUDE: roll, pitch, yaw and the body rates."""
    return M.MAVLink_attitude_message(t_ms, p.roll_rad, p.pitch_rad, p.yaw_rad, *p.rates_rad_s)


def attitude_quaternion(t_ms: int, p: Pose3D):
    """ATTITUDE_QUATERNION of the reported Euler angles (body FRD -> NED)."""
    q = quaternion_from_euler(p.roll_rad, p.pitch_rad, p.yaw_rad)
    return M.MAVLink_attitude_quaternion_message(t_ms, *(float(v) for v in q), *p.rates_rad_s, [0.0] * 4)


def local_position_ned(t_ms: int, p: Pose3D):
    """LOCAL_POSITION_NED of home."""
    return M.MAVLink_local_position_ned_message(
        t_ms, p.north_m, p.east_m, -p.up_m, p.v_north_m_s, p.v_east_m_s, -p.v_up_m_s
    )


def global_position_int(t_ms: int, p: Pose3D, home: Home, home_up_m: float = 0.0):
    """GLOBAL_POSITION_INT: lat, lon (1e7 deg), altitude AMSL and above home (mm), velocity (cm/s NED), heading."""
    lat, lon = _lat_lon_e7(p, home)
    return M.MAVLink_global_position_int_message(
        t_ms,
        lat,
        lon,
        int(round((home.alt_m + p.up_m) * 1000.0)),
        int(round((p.up_m - home_up_m) * 1000.0)),
        int(round(p.v_north_m_s * 100.0)),
        int(round(p.v_east_m_s * 100.0)),
        int(round(-p.v_up_m_s * 100.0)),
        _heading_cdeg(p.yaw_rad),
    )


def gps_raw_int(t_us: int, p: Pose3D, home: Home):
    """GPS_RAW_INT: a 3D fix at the reported position, ground speed and course over ground."""
    lat, lon = _lat_lon_e7(p, home)
    speed = p.ground_speed_m_s
    cog = 65535 if speed < 0.05 else _heading_cdeg(math.atan2(p.v_east_m_s, p.v_north_m_s))
    return M.MAVLink_gps_raw_int_message(
        t_us,
        M.GPS_FIX_TYPE_3D_FIX,
        lat,
        lon,
        int(round((home.alt_m + p.up_m) * 1000.0)),
        100,
        150,
        int(round(speed * 100.0)),
        cog,
        14,
    )


def vfr_hud(p: Pose3D, home: Home, throttle_pct: int):
    """VFR_HUD: ground speed (also as airspeed: no air data is simulated), heading in degrees, altitude AMSL, climb."""
    speed = p.ground_speed_m_s
    return M.MAVLink_vfr_hud_message(
        speed, speed, _heading_cdeg(p.yaw_rad) // 100, throttle_pct, home.alt_m + p.up_m, p.v_up_m_s
    )
