"""Attitude conventions of the 3-D vehicle, one place for the whole project.

* Body frame FRD (x forward, y right, z down), world frame NED, as MAVLink, ArduPilot and PX4 use.
* Attitude quaternion ``q = (w, x, y, z)`` (Hamilton product) rotating body vectors into NED:
  ``v_ned = R(q) v_frd``. This is MAVLink ATTITUDE_QUATERNION's and PX4 ``vehicle_attitude.q``'s convention.
* Euler angles are ZYX (yaw, then pitch, then roll), as in MAVLink ATTITUDE: ``R = Rz(yaw) Ry(pitch) Rx(roll)``;
  yaw is measured from north toward east.

The project's 3-D *position* frame is north, east, up of home; only its third axis differs from NED (up = -down),
so attitudes are always expressed against NED and never against the left-handed (north, east, up) triad.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def quaternion_from_euler(roll_rad, pitch_rad, yaw_rad) -> np.ndarray:
    """Unit quaternion(s) ``(..., 4)`` of ZYX Euler angles (arrays broadcast)."""
    cr, sr = np.cos(np.asarray(roll_rad) / 2), np.sin(np.asarray(roll_rad) / 2)
    cp, sp = np.cos(np.asarray(pitch_rad) / 2), np.sin(np.asarray(pitch_rad) / 2)
    cy, sy = np.cos(np.asarray(yaw_rad) / 2), np.sin(np.asarray(yaw_rad) / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def euler_from_quaternion(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` in radians of quaternion(s) ``(..., 4)`` (normalised first).

    Yaw and roll come from atan2, so they lie in (-pi, pi]; pitch in [-pi/2, pi/2] (clipped at the poles).
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def dcm_from_quaternion_sx(q: ca.SX) -> ca.SX:
    """Rotation matrix ``R(q)`` (3 x 3, body FRD -> NED) of a unit quaternion, as a CasADi expression."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quaternion_product_sx(a: ca.SX | ca.DM, b: ca.SX) -> ca.SX:
    """Hamilton product ``a * b`` of two quaternions ``(w, x, y, z)``, as a CasADi expression."""
    aw, av = a[0], a[1:4]
    bw, bv = b[0], b[1:4]
    return ca.vertcat(aw * bw - ca.dot(av, bv), aw * bv + bw * av + ca.cross(av, bv))


def quaternion_conjugate_sx(q: ca.SX | ca.DM) -> ca.SX | ca.DM:
    """Conjugate (the inverse of a unit quaternion), as a CasADi expression."""
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])
