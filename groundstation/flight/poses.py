"""Where a demonstrator's pose comes from while they demonstrate, as world poses in arrival order.

* A vehicle's own estimate: LOCAL_POSITION_NED (north, east, down and their rates) with ATTITUDE (roll, pitch,
  yaw and their rates), one sample per position message once an attitude is known (the SITL's carried mode).
* A motion-capture bridge over MAVLink: ATT_POS_MOCAP (quaternion, NED position) or VISION_POSITION_ESTIMATE
  (NED position, Euler angles), each message one sample; once the bridge is heard, the vehicle's own estimate
  is ignored (the capture system is the truth the person demonstrates with).
* A capture system without a MAVLink bridge: CSV lines on standard input (``--pose-stdin``), a header first,
  planar ``t,y,z,theta`` or 3-D ``t,x,y,z,yaw[,roll,pitch]`` (seconds, metres, radians; the demonstration
  CSV's columns), one sample per line.

Every sample is a :class:`WorldPose`; :func:`frame_sample` takes a frame's pose columns (and rates, where
measured) from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.ingest.csvtable import split_fields

NAN = math.nan
BRIDGE_MESSAGES = frozenset({"ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE"})
VEHICLE_MESSAGES = frozenset({"LOCAL_POSITION_NED", "ATTITUDE"})


@dataclass(frozen=True)
class WorldPose:
    """One sample: source time, position north, east, up of the origin, attitude, and rates (NaN: not measured)."""

    t_s: float
    north_m: float
    east_m: float
    up_m: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    v_north_m_s: float = NAN
    v_east_m_s: float = NAN
    v_up_m_s: float = NAN
    roll_rate_rad_s: float = NAN
    yaw_rate_rad_s: float = NAN
    source: str = "vehicle"
    """Where it came from: the MAVLink message (``LOCAL_POSITION_NED``, ``ATT_POS_MOCAP``, ...) or ``stdin``."""

    def world(self, name: str) -> float:
        """The quantity a frame's column means (``north``, ``east``, ``up``, ``roll``, ``yaw``)."""
        return {
            "north": self.north_m,
            "east": self.east_m,
            "up": self.up_m,
            "roll": self.roll_rad,
            "yaw": self.yaw_rad,
        }[name]

    def rate(self, name: str) -> float:
        """The measured rate of that quantity (NaN where not measured)."""
        return {
            "north": self.v_north_m_s,
            "east": self.v_east_m_s,
            "up": self.v_up_m_s,
            "roll": self.roll_rate_rad_s,
            "yaw": self.yaw_rate_rad_s,
        }[name]


def frame_sample(frame: Frame, p: WorldPose) -> tuple[tuple[float, ...], tuple[float, ...] | None]:
    """The frame's pose columns of a sample, and their rates (None unless all are measured)."""
    pose = tuple(p.world(name) for name in frame.world)
    rates = tuple(p.rate(name) for name in frame.world)
    return pose, rates if all(math.isfinite(r) for r in rates) else None


def roll_pitch_yaw(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) of a unit quaternion (w, x, y, z), as MAVLink's ATTITUDE has them."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


class LinkPoses:
    """Feed MAVLink messages in arrival order; :meth:`add` returns a :class:`WorldPose` when one is complete
    (module docstring: a capture bridge, once heard, outranks the vehicle's own estimate)."""

    def __init__(self) -> None:
        self._attitude: Any = None
        self.bridge = False
        """A motion-capture bridge has been heard."""

    def add(self, msg: Any) -> WorldPose | None:
        """Take one message; return a sample if it completes one."""
        kind = msg.get_type()
        if kind == "ATT_POS_MOCAP":
            self.bridge = True
            roll, pitch, yaw = roll_pitch_yaw(*(float(q) for q in msg.q))
            return WorldPose(
                msg.time_usec * 1e-6, float(msg.x), float(msg.y), -float(msg.z), roll, pitch, yaw, source=kind
            )
        if kind == "VISION_POSITION_ESTIMATE":
            self.bridge = True
            return WorldPose(
                msg.usec * 1e-6,
                float(msg.x),
                float(msg.y),
                -float(msg.z),
                float(msg.roll),
                float(msg.pitch),
                float(msg.yaw),
                source=kind,
            )
        if self.bridge:
            return None
        if kind == "ATTITUDE":
            self._attitude = msg
        elif kind == "LOCAL_POSITION_NED" and self._attitude is not None:
            a = self._attitude
            return WorldPose(
                msg.time_boot_ms * 1e-3,
                float(msg.x),
                float(msg.y),
                -float(msg.z),
                float(a.roll),
                float(a.pitch),
                float(a.yaw),
                float(msg.vx),
                float(msg.vy),
                -float(msg.vz),
                float(a.rollspeed),
                float(a.yawspeed),
                source=kind,
            )
        return None


class CsvPoses:
    """CSV lines of a capture system in arrival order (module docstring); :meth:`add` returns a sample per data
    line. ValueError (naming the line) for a header without the columns or a line that is not numbers."""

    def __init__(self, source: str = "stdin") -> None:
        self.source = source
        self._names: list[str] | None = None
        self._line = 0

    @property
    def frame(self) -> Frame | None:
        """The frame the header's columns are written in (as ``gcs learn`` reads such a CSV); None before it."""
        if self._names is None:
            return None
        return FRAME_3D if {"x", "yaw"} <= set(self._names) else PLANAR

    def add(self, line: str) -> WorldPose | None:
        """Take one line; return its sample (None for the header, blank lines and comments)."""
        self._line += 1
        text = line.strip()
        if not text or text.startswith("#"):
            return None
        fields = split_fields(text)
        if self._names is None:
            names = [f.lower() for f in fields]
            if not ({"t", "y", "z", "theta"} <= set(names) or {"t", "x", "y", "z", "yaw"} <= set(names)):
                raise ValueError(f"{self.source}:{self._line}: header must name t,y,z,theta or t,x,y,z,yaw")
            self._names = names
            return None
        try:
            values = dict(zip(self._names, (float(f) for f in fields), strict=True))
        except ValueError:
            raise ValueError(f"{self.source}:{self._line}: expected {len(self._names)} numbers") from None
        if not all(np.isfinite(list(values.values()))):
            raise ValueError(f"{self.source}:{self._line}: non-finite value")
        if "x" in values and "yaw" in values:
            return WorldPose(
                values["t"],
                values["x"],
                values["y"],
                values["z"],
                values.get("roll", 0.0),
                values.get("pitch", 0.0),
                values["yaw"],
                source="stdin",
            )
        return WorldPose(values["t"], 0.0, values["y"], values["z"], values["theta"], source="stdin")
