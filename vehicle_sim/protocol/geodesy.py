"""Planar frame <-> global coordinates on the local tangent plane around home (the wire contract of
docs/architecture.md), and the MAVLink integer encodings of latitude and longitude.

Planar ``y`` is metres east of home on the local tangent plane, ``z`` metres up.
``lat = lat_home``; ``lon = lon_home + degrees(y / (R_E cos lat_home))`` with the
WGS-84 prime-vertical radius ``R_E = a / sqrt(1 - e^2 sin^2 lat_home)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WGS84_A_M = 6378137.0
"""WGS-84 semi-major axis, metres."""
WGS84_E2 = 6.69437999014e-3
"""WGS-84 first eccentricity squared."""

E7 = 10_000_000
"""MAVLink scale of lat/lon integers (degrees x 1e7)."""
INT32_MAX = 2**31 - 1
INT32_MIN = -(2**31)


@dataclass(frozen=True)
class Home:
    """The vehicle's home, the planar origin on the floor: WGS-84 latitude/longitude in degrees, altitude in
    metres above mean sea level."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and math.isfinite(self.lon_deg) and math.isfinite(self.alt_m)):
            raise ValueError(f"home must be finite, got {self.lat_deg}, {self.lon_deg}, {self.alt_m}")
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"home latitude {self.lat_deg} deg outside (-90, 90)")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"home longitude {self.lon_deg} deg outside [-180, 180]")


DEFAULT_HOME = Home(42.3601, -71.0942, 10.0)
"""The SITL's default home, also used by the ground station when no vehicle is connected."""


def parse_home(text: str) -> Home:
    """Parse ``LAT,LON,ALT`` (degrees, degrees, metres AMSL); ValueError with the reason."""
    parts = text.split(",")
    if len(parts) != 3:
        raise ValueError(f"home wants LAT,LON,ALT, got {text!r}")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError as exc:
        raise ValueError(f"home wants three numbers LAT,LON,ALT, got {text!r}") from exc
    return Home(lat, lon, alt)


def prime_vertical_radius_m(lat_deg: float) -> float:
    """WGS-84 prime-vertical radius of curvature N(lat), metres."""
    s = math.sin(math.radians(lat_deg))
    return WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)


def meridian_radius_m(lat_deg: float) -> float:
    """WGS-84 meridional radius of curvature M(lat), metres (metres per radian of latitude)."""
    s = math.sin(math.radians(lat_deg))
    return WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s * s) ** 1.5


def east_radius_m(home: Home) -> float:
    """Radius of the circle of latitude through home, N(lat) cos(lat): metres east per radian of longitude."""
    return prime_vertical_radius_m(home.lat_deg) * math.cos(math.radians(home.lat_deg))


def east_to_lon_deg(y_m: float, home: Home) -> float:
    """Longitude of a point ``y_m`` metres east of home on the tangent plane."""
    return home.lon_deg + math.degrees(y_m / east_radius_m(home))


def lon_to_east_m(lon_deg: float, home: Home) -> float:
    """East offset in metres of a longitude from home (inverse of :func:`east_to_lon_deg`; the difference is
    taken the short way round the antimeridian)."""
    d = (lon_deg - home.lon_deg + 180.0) % 360.0 - 180.0
    return math.radians(d) * east_radius_m(home)


def lat_to_north_m(lat_deg: float, home: Home) -> float:
    """North offset in metres of a latitude from home (meridian radius; the planar frame has north = 0)."""
    return math.radians(lat_deg - home.lat_deg) * meridian_radius_m(home.lat_deg)


def planar_to_global(y_m: float, z_m: float, home: Home) -> tuple[float, float, float]:
    """Planar (y east, z up) -> (lat_deg, lon_deg, alt_rel_m) with the altitude relative to home."""
    return home.lat_deg, east_to_lon_deg(y_m, home), z_m


def global_to_planar(lat_deg: float, lon_deg: float, alt_rel_m: float, home: Home) -> tuple[float, float]:
    """(lat, lon, alt relative to home) -> planar (y_m, z_m); any north offset is not representable and dropped."""
    del lat_deg  # the planar frame lies on the east axis through home
    return lon_to_east_m(lon_deg, home), alt_rel_m


def horizontal_offset_m(lat_deg: float, lon_deg: float, home: Home) -> tuple[float, float]:
    """(north_m, east_m) of a point from home on the local tangent plane."""
    return lat_to_north_m(lat_deg, home), lon_to_east_m(lon_deg, home)


def horizontal_distance_m(lat_deg: float, lon_deg: float, home: Home) -> float:
    """Horizontal distance in metres of a point from home on the local tangent plane."""
    north_m, east_m = horizontal_offset_m(lat_deg, lon_deg, home)
    return math.hypot(north_m, east_m)


def deg_to_e7(deg: float) -> int:
    """Degrees -> MAVLink degrees x 1e7 integer (rounded to nearest, as QGC and MAVSDK do)."""
    if not math.isfinite(deg):
        raise ValueError(f"angle {deg} is not finite")
    return int(round(deg * E7))


def e7_to_deg(value: int) -> float:
    """MAVLink degrees x 1e7 integer -> degrees."""
    return value / E7


def offsets_from_home_m(lat_deg, lon_deg, home: Home) -> tuple[np.ndarray, np.ndarray]:
    """(north_m, east_m) of points (arrays or floats) from home on the local tangent plane; the vectorised form
    of :func:`horizontal_offset_m`."""
    d_lon = np.mod(np.asarray(lon_deg, dtype=np.float64) - home.lon_deg + 180.0, 360.0) - 180.0
    north = np.radians(np.asarray(lat_deg, dtype=np.float64) - home.lat_deg) * meridian_radius_m(home.lat_deg)
    return north, np.radians(d_lon) * east_radius_m(home)


def global_from_offsets(north_m, east_m, home: Home) -> tuple[np.ndarray, np.ndarray]:
    """(lat_deg, lon_deg) of points ``north_m``, ``east_m`` from home on the tangent plane (inverse of
    :func:`offsets_from_home_m`; longitudes wrapped to [-180, 180))."""
    lat = home.lat_deg + np.degrees(np.asarray(north_m, dtype=np.float64) / meridian_radius_m(home.lat_deg))
    lon = home.lon_deg + np.degrees(np.asarray(east_m, dtype=np.float64) / east_radius_m(home))
    return lat, np.mod(lon + 180.0, 360.0) - 180.0
