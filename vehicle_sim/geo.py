"""Planar frame <-> MAVLink local NED and global coordinates (the wire contract of docs/architecture.md).

Planar ``y`` is metres east of home on the local tangent plane, ``z`` metres up.
``lat = lat_home``; ``lon = lon_home + degrees(y / (R_E cos lat_home))`` with the
WGS-84 prime-vertical radius ``R_E = a / sqrt(1 - e^2 sin^2 lat_home)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


@dataclass(frozen=True)
class Home:
    """Home position: the planar origin, on the floor."""

    lat_deg: float = 42.3601
    lon_deg: float = -71.0942
    alt_amsl_m: float = 10.0

    def __post_init__(self) -> None:
        if not (-90.0 < self.lat_deg < 90.0) or not (-180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"home latitude/longitude out of range: {self.lat_deg}, {self.lon_deg}")
        if not math.isfinite(self.alt_amsl_m):
            raise ValueError(f"home altitude not finite: {self.alt_amsl_m}")

    @property
    def east_radius_m(self) -> float:
        """Radius of the east-west circle of latitude through home: R_E cos(lat)."""
        s = math.sin(math.radians(self.lat_deg))
        return WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s) * math.cos(math.radians(self.lat_deg))

    @property
    def north_radius_m(self) -> float:
        """Meridian radius of curvature at home (metres per radian of latitude)."""
        s = math.sin(math.radians(self.lat_deg))
        return WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s * s) ** 1.5

    def lon_of_y(self, y_m: float) -> float:
        """Longitude (deg) of the point ``y`` metres east of home."""
        return self.lon_deg + math.degrees(y_m / self.east_radius_m)

    def y_of_lon(self, lon_deg: float) -> float:
        """Metres east of home of a longitude (exact inverse of :meth:`lon_of_y`)."""
        d = lon_deg - self.lon_deg
        d = (d + 180.0) % 360.0 - 180.0
        return math.radians(d) * self.east_radius_m

    def north_of_lat(self, lat_deg: float) -> float:
        """Metres north of home of a latitude (the planar vehicle flies at north = 0)."""
        return math.radians(lat_deg - self.lat_deg) * self.north_radius_m


def parse_home(text: str) -> Home:
    """Parse ``LAT,LON,ALT`` (degrees, degrees, metres AMSL)."""
    parts = text.split(",")
    if len(parts) != 3:
        raise ValueError(f"--home wants LAT,LON,ALT, got {text!r}")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError as exc:
        raise ValueError(f"--home wants three numbers LAT,LON,ALT, got {text!r}") from exc
    return Home(lat, lon, alt)
