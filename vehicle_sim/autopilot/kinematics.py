"""What the autopilot needs to know of a vehicle model's state vector: where it is, how tilted, its heading.

The autopilot (modes, missions, fence, failsafes) works in metres north, east and up of home for every
model; each model's adapter reads those out of its own state vector. The planar vehicle lives on the east
axis (north is always 0, heading east-west is not a thing it has), the quad3d one everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from vehicle_sim.model import quad3d
from vehicle_sim.model.planar import ITHETA, IY, IZ
from vehicle_sim.protocol.angles import wrap_angle


class Kinematics(Protocol):
    """Reads a model's state vector for the autopilot."""

    @property
    def planar(self) -> bool:
        """True for a vehicle confined to the east axis (missions must lie on it)."""
        ...

    def position(self, x: np.ndarray) -> tuple[float, float, float]:
        """(north_m, east_m, up_m) of home."""
        ...

    def tilt_rad(self, x: np.ndarray) -> float:
        """Angle of the thrust axis from the vertical (the pre-arm level check)."""
        ...

    def yaw_rad(self, x: np.ndarray) -> float:
        """Heading from north toward east (0 for the planar vehicle)."""
        ...


@dataclass(frozen=True)
class PlanarKinematics:
    """The planar state ``(y, z, theta, ...)``: north 0, east y, up z, tilt |theta| wrapped."""

    planar: bool = True

    def position(self, x: np.ndarray) -> tuple[float, float, float]:
        """(0, y, z)."""
        return 0.0, float(x[IY]), float(x[IZ])

    def tilt_rad(self, x: np.ndarray) -> float:
        """|theta| wrapped to [0, pi]."""
        return abs(float(wrap_angle(x[ITHETA])))

    def yaw_rad(self, x: np.ndarray) -> float:
        """Always 0: the planar vehicle has no heading of its own."""
        del x
        return 0.0


@dataclass(frozen=True)
class Quad3DKinematics:
    """The quad3d state (:data:`vehicle_sim.model.quad3d.STATE_NAMES`)."""

    planar: bool = False

    def position(self, x: np.ndarray) -> tuple[float, float, float]:
        """(north, east, up) straight from the state."""
        return float(x[0]), float(x[1]), float(x[2])

    def tilt_rad(self, x: np.ndarray) -> float:
        """acos of the body z axis' vertical component (``1 - 2 (qx^2 + qy^2)`` of the unit quaternion)."""
        q = x[quad3d.QUAT] / np.linalg.norm(x[quad3d.QUAT])
        return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))))

    def yaw_rad(self, x: np.ndarray) -> float:
        """ZYX yaw of the attitude quaternion (:func:`yaw_of_quaternion`)."""
        return yaw_of_quaternion(x[quad3d.QUAT])


def yaw_of_quaternion(q) -> float:
    """ZYX yaw of a quaternion ``(w, x, y, z)``, in (-pi, pi]: the scalar form of
    :func:`vehicle_sim.model.rotation.euler_from_quaternion`'s yaw (the numpy one costs ~10x more per call)."""
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


PLANAR = PlanarKinematics()
QUAD3D = Quad3DKinematics()
