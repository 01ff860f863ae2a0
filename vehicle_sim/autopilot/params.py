"""The SITL's parameter set: small, self-consistent, ArduPilot names where ArduPilot has one.

Served over the MAVLink parameter protocol with C-cast encoding (the value is the
number itself in ``param_value``, integers included), as ArduPilot does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16


@dataclass(frozen=True)
class ParamDef:
    """One parameter: name (<= 16 chars), default, inclusive range, MAVLink type, units, meaning."""

    name: str
    default: float
    lo: float
    hi: float
    ptype: int
    units: str
    doc: str

    @property
    def is_integer(self) -> bool:
        """Integer-typed parameters only take whole values."""
        return self.ptype != REAL32


PARAM_DEFS: tuple[ParamDef, ...] = (
    ParamDef("ARMING_CHECK", 1, 0, 1, INT8, "bool", "pre-arm checks enforced (0 skips them; never in carried mode)"),
    ParamDef(
        "AUTO_OPTIONS",
        3,
        0,
        3,
        INT8,
        "bitmask",
        "bit 0: arming allowed in AUTO; bit 1: AUTO takes off without throttle raise",
    ),
    ParamDef("DISARM_DELAY", 10, 0, 127, INT8, "s", "auto-disarm after this long landed and armed (0 = never)"),
    ParamDef(
        "FENCE_ACTION",
        1,
        0,
        5,
        INT8,
        "enum",
        "on breach: 0 report only, 1 RTL, 2 LAND, 3 RTL (no SmartRTL), 4 LAND (no BRAKE), 5 LAND (no SmartRTL)",
    ),
    ParamDef("FENCE_ALT_MAX", 6.0, 0.5, 1000.0, REAL32, "m", "maximum height above home"),
    ParamDef("FENCE_ALT_MIN", -10.0, -100.0, 100.0, REAL32, "m", "minimum height above home (FENCE_TYPE bit 3)"),
    ParamDef("FENCE_ENABLE", 1, 0, 1, INT8, "bool", "geofence enforced"),
    ParamDef(
        "FENCE_MARGIN", 0.5, 0.0, 10.0, REAL32, "m", "distance kept from the fence: RTL returns this far under it"
    ),
    ParamDef("FENCE_RADIUS", 10.0, 1.0, 10000.0, REAL32, "m", "maximum horizontal distance from home"),
    ParamDef(
        "FENCE_TYPE",
        7,
        0,
        15,
        INT8,
        "bitmask",
        "bit 0 altitude maximum; bit 1 circle around home; bit 2 uploaded polygons/circles; bit 3 altitude minimum",
    ),
    ParamDef(
        "FS_GCS_ENABLE",
        0,
        0,
        7,
        INT8,
        "enum",
        "GCS failsafe: 0 off, 1 RTL, 2 RTL or continue in AUTO, 3 RTL, 4/5/7 LAND, 6 RTL",
    ),
    ParamDef(
        "FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, REAL32, "s", "wall seconds without a GCS heartbeat before the GCS failsafe"
    ),
    ParamDef(
        "FLIP_RATE",
        900,
        90,
        1440,
        INT16,
        "deg/s",
        "roll rate of the reference during a flip between upright and inverted",
    ),
    ParamDef(
        "LAND_ALT_LOW",
        1000,
        100,
        10000,
        INT16,
        "cm",
        "LAND descends at WPNAV_SPEED_DN above this height, LAND_SPEED below",
    ),
    ParamDef("LAND_SPEED", 50, 20, 200, INT16, "cm/s", "descent rate of the final landing"),
    ParamDef("RALLY_INCL_HOME", 1, 0, 1, INT8, "bool", "RTL may choose home when it is nearer than every rally point"),
    ParamDef("RALLY_LIMIT_KM", 0.3, 0.0, 1000.0, REAL32, "km", "a rally point farther than this is not used"),
    ParamDef("RTL_ALT", 150, 30, 30000, INT16, "cm", "minimum height for the return leg of RTL"),
    ParamDef("SIM_NOISE_ATT", 0.1, 0.0, 10.0, REAL32, "deg", "std. dev. of the noise on the reported roll"),
    ParamDef("SIM_NOISE_POS", 0.002, 0.0, 1.0, REAL32, "m", "std. dev. of the noise on the reported position"),
    ParamDef(
        "SIM_SPEEDUP", 1.0, 0.0, 100000.0, REAL32, "x", "simulation speed-up over real time (0 = as fast as possible)"
    ),
    ParamDef(
        "SYSID_MYGCS",
        255,
        1,
        255,
        INT16,
        "",
        "system id of the ground station whose heartbeats the GCS failsafe watches",
    ),
    ParamDef("WPNAV_RADIUS", 10, 1, 1000, INT16, "cm", "waypoint acceptance radius when an item's param2 is 0"),
    ParamDef("WPNAV_SPEED", 150, 10, 500, INT16, "cm/s", "horizontal speed of waypoint navigation"),
    ParamDef("WPNAV_SPEED_DN", 75, 10, 300, INT16, "cm/s", "descent speed of waypoint navigation"),
    ParamDef("WPNAV_SPEED_UP", 100, 10, 300, INT16, "cm/s", "climb speed of waypoint navigation and takeoff"),
)


QUAD3D_DEFAULTS: dict[str, float] = {
    "FENCE_ALT_MAX": 100.0,
    "FENCE_RADIUS": 300.0,
    "FENCE_MARGIN": 2.0,
    "FENCE_ENABLE": 0,
    "RTL_ALT": 1500,
    "WPNAV_RADIUS": 200,
    "WPNAV_SPEED": 500,
    "WPNAV_SPEED_UP": 250,
    "WPNAV_SPEED_DN": 150,
    "SIM_NOISE_POS": 0.05,
}
"""Boot values of the 3-D vehicle (``--model quad3d``): ArduCopter's own defaults for an outdoor multirotor,
the fence off as a stock ArduCopter ships (the planar defaults suit a 6 m x 10 m arena, fenced)."""


class ParamStore:
    """Current parameter values, indexed by name and by protocol index (sorted by name)."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self.defs = tuple(sorted(PARAM_DEFS, key=lambda d: d.name))
        self._by_name = {d.name: d for d in self.defs}
        self._values = {d.name: float(d.default) for d in self.defs}
        for name, value in (overrides or {}).items():
            ok, reason = self.set(name, value)
            if not ok:
                raise ValueError(reason)

    def __len__(self) -> int:
        return len(self.defs)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def index_of(self, name: str) -> int | None:
        """Protocol index of ``name``, or None if unknown."""
        d = self._by_name.get(name)
        return None if d is None else self.defs.index(d)

    def name_at(self, index: int) -> str | None:
        """Name at protocol ``index``, or None when out of range."""
        return self.defs[index].name if 0 <= index < len(self.defs) else None

    def definition(self, name: str) -> ParamDef | None:
        """Definition of ``name``, or None if unknown."""
        return self._by_name.get(name)

    def check(self, name: str, value: float) -> tuple[bool, str]:
        """Whether ``value`` is acceptable for ``name``; the reason when not."""
        d = self._by_name.get(name)
        if d is None:
            return False, f"unknown parameter {name}"
        if not math.isfinite(value):
            return False, f"{name}: value not finite"
        if d.is_integer and value != round(value):
            return False, f"{name}: must be a whole number"
        if not (d.lo <= value <= d.hi):
            return False, f"{name}: {value:g} outside [{d.lo:g}, {d.hi:g}]"
        return True, ""

    def set(self, name: str, value: float) -> tuple[bool, str]:
        """Set ``name`` if the value is acceptable; returns (ok, reason)."""
        ok, reason = self.check(name, value)
        if ok:
            self._values[name] = float(value)
        return ok, reason
