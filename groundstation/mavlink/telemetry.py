"""Planar poses from MAVLink pose messages, for demonstrations recorded from telemetry.

Two sources, as a motion-capture rig or a vehicle would provide them:

* ``LOCAL_POSITION_NED`` (y = east, z = -down, vy, vz) with the roll of the
  latest ``ATTITUDE`` (roll, rollspeed) at or before it, matched on the
  vehicle's ``time_boot_ms``;
* ``ATT_POS_MOCAP`` (x north, y east, z down and an attitude quaternion): roll
  from the quaternion (ZYX Euler), velocities left to the ingest's
  differentiation.

Used by ``gcs record`` (live) and by ``gcs learn FILE.tlog`` (from a log).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

POSE_MESSAGES = frozenset({"LOCAL_POSITION_NED", "ATTITUDE", "ATT_POS_MOCAP"})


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


def roll_from_quaternion(w: float, x: float, y: float, z: float) -> float:
    """Roll (rotation about the body x / north axis) of a unit quaternion, ZYX Euler convention."""
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


class PoseAssembler:
    """Feed pose messages from one vehicle in arrival order; :meth:`add` returns a sample when one is complete."""

    def __init__(self) -> None:
        self._roll: tuple[float, float, float] | None = None  # t_boot_s, roll, rollspeed

    def add(self, msg: Any) -> PoseSample | None:
        """Take one message; return a new sample if it completes one."""
        kind = msg.get_type()
        if kind == "ATTITUDE":
            self._roll = (msg.time_boot_ms / 1000.0, float(msg.roll), float(msg.rollspeed))
            return None
        if kind == "LOCAL_POSITION_NED":
            if self._roll is None:
                return None
            _, roll, rollspeed = self._roll
            return PoseSample(msg.time_boot_ms / 1000.0, float(msg.y), -float(msg.z), roll,
                              float(msg.vy), -float(msg.vz), rollspeed)
        if kind == "ATT_POS_MOCAP":
            q = [float(v) for v in msg.q]
            return PoseSample(msg.time_usec / 1e6, float(msg.y), -float(msg.z), roll_from_quaternion(*q))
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
