"""Geofence zones and rally points as both ends exchange them: MISSION_TYPE_FENCE / _RALLY items, and the
geometry that says whether a point is inside.

The items are ArduPilot's (``libraries/AC_Fence/AC_PolyFence_loader.cpp``, the MAVLink ``MAV_CMD_NAV_FENCE_*``
definitions): a polygon is ``count`` consecutive NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001) or _EXCLUSION (5002)
items, each with param1 = the polygon's vertex count (param2 = inclusion group, not used here); a circle is one
NAV_FENCE_CIRCLE_INCLUSION (5003) / _EXCLUSION (5004) item with param1 = radius in metres; NAV_FENCE_RETURN_POINT
(5000) is kept and not flown; a rally point is NAV_RALLY_POINT (5100) at x/y/z. Breach rule of
``AC_PolyFence_loader::breached``: a point is inside the fence when it is inside *every* inclusion zone and
outside *every* exclusion zone.

Pure functions, no state; geometry on the local tangent plane of a reference :class:`Home` (metres north and
east), which is exact enough for fences a few kilometres across.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.protocol.geodesy import Home, deg_to_e7, e7_to_deg, horizontal_offset_m
from vehicle_sim.protocol.mission_item import FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAMES_GLOBAL, MissionItem

CMD_FENCE_RETURN_POINT = mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT  # 5000
CMD_FENCE_VERTEX_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION  # 5001
CMD_FENCE_VERTEX_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION  # 5002
CMD_FENCE_CIRCLE_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION  # 5003
CMD_FENCE_CIRCLE_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION  # 5004
CMD_RALLY_POINT = mavlink.MAV_CMD_NAV_RALLY_POINT  # 5100
FENCE_COMMANDS = frozenset(
    {
        CMD_FENCE_RETURN_POINT,
        CMD_FENCE_VERTEX_INCLUSION,
        CMD_FENCE_VERTEX_EXCLUSION,
        CMD_FENCE_CIRCLE_INCLUSION,
        CMD_FENCE_CIRCLE_EXCLUSION,
    }
)
MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE  # 1
MISSION_TYPE_RALLY = mavlink.MAV_MISSION_TYPE_RALLY  # 2
MIN_POLYGON_VERTICES = 3
MAX_FENCE_ITEMS = 200
"""Fence items one vehicle stores (ArduPilot's polyfence storage holds a few hundred points)."""
MAX_RALLY_POINTS = 20
"""Rally points stored (ArduPilot's RALLY_TOTAL is limited by its storage to a few dozen)."""


class FenceItemsError(ValueError):
    """Items that do not make a fence (or rally list): ``seq`` names the item, ``result`` the MAV_MISSION_RESULT."""

    def __init__(self, seq: int, result: int, reason: str) -> None:
        super().__init__(f"item {seq}: {reason}")
        self.seq = seq
        self.result = result


@dataclass(frozen=True)
class Polygon:
    """A fence polygon: vertices (lat, lon degrees) in order; ``inclusion``: the vehicle must stay inside."""

    vertices: tuple[tuple[float, float], ...]
    inclusion: bool = True


@dataclass(frozen=True)
class Circle:
    """A fence circle around (lat, lon) of ``radius_m``; ``inclusion``: the vehicle must stay inside."""

    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool = True


@dataclass(frozen=True)
class RallyPoint:
    """A place RTL may go instead of home (lat, lon degrees; altitude above home, metres)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class Fence:
    """The polygons and circles of one fence upload (the FENCE_* parameters hold the rest)."""

    polygons: tuple[Polygon, ...] = ()
    circles: tuple[Circle, ...] = ()
    return_point: tuple[float, float, float] | None = None
    """NAV_FENCE_RETURN_POINT (lat, lon, alt), kept for the round trip."""

    @property
    def empty(self) -> bool:
        """No zones at all."""
        return not self.polygons and not self.circles


# ---------------------------------------------------------------------------------------------- to items


def _located(seq: int, command: int, lat: float, lon: float, p1: float, frame: int, z: float, mt: int) -> MissionItem:
    return MissionItem(seq, frame, command, 0, 1, p1, 0.0, 0.0, 0.0, deg_to_e7(lat), deg_to_e7(lon), z, mt)


def fence_items(fence: Fence) -> tuple[MissionItem, ...]:
    """The MISSION_TYPE_FENCE items of ``fence`` (seq from 0; no home item), in ArduPilot's layout."""
    out: list[MissionItem] = []
    mt = MISSION_TYPE_FENCE
    if fence.return_point is not None:
        lat, lon, alt = fence.return_point
        out.append(_located(len(out), CMD_FENCE_RETURN_POINT, lat, lon, 0.0, FRAME_GLOBAL_RELATIVE_ALT, alt, mt))
    for poly in fence.polygons:
        cmd = CMD_FENCE_VERTEX_INCLUSION if poly.inclusion else CMD_FENCE_VERTEX_EXCLUSION
        for lat, lon in poly.vertices:
            out.append(_located(len(out), cmd, lat, lon, float(len(poly.vertices)), FRAME_GLOBAL, 0.0, mt))
    for c in fence.circles:
        cmd = CMD_FENCE_CIRCLE_INCLUSION if c.inclusion else CMD_FENCE_CIRCLE_EXCLUSION
        out.append(_located(len(out), cmd, c.lat_deg, c.lon_deg, c.radius_m, FRAME_GLOBAL, 0.0, mt))
    return tuple(out)


def rally_items(points: tuple[RallyPoint, ...]) -> tuple[MissionItem, ...]:
    """The MISSION_TYPE_RALLY items of ``points`` (seq from 0, frame 3: altitude above home)."""
    return tuple(
        _located(i, CMD_RALLY_POINT, p.lat_deg, p.lon_deg, 0.0, FRAME_GLOBAL_RELATIVE_ALT, p.alt_m, MISSION_TYPE_RALLY)
        for i, p in enumerate(points)
    )


# ---------------------------------------------------------------------------------------------- from items


def _check_location(item: MissionItem) -> None:
    if item.frame not in FRAMES_GLOBAL:
        raise FenceItemsError(item.seq, mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {item.frame} not supported")
    if not -900_000_000 <= item.x <= 900_000_000:
        raise FenceItemsError(item.seq, mavlink.MAV_MISSION_INVALID_PARAM5_X, "latitude out of range")
    if not -1_800_000_000 <= item.y <= 1_800_000_000:
        raise FenceItemsError(item.seq, mavlink.MAV_MISSION_INVALID_PARAM6_Y, "longitude out of range")


def check_fence_item(item: MissionItem) -> None:
    """The checks one fence item must pass on its own (FenceItemsError): a fence command, a global frame, a
    position in range, a whole vertex count of at least 3 / a positive finite radius."""
    if item.command not in FENCE_COMMANDS:
        raise FenceItemsError(item.seq, mavlink.MAV_MISSION_UNSUPPORTED, f"command {item.command} is not a fence item")
    _check_location(item)
    p1 = item.param1
    if item.command in (CMD_FENCE_VERTEX_INCLUSION, CMD_FENCE_VERTEX_EXCLUSION):
        if not (math.isfinite(p1) and p1 == int(p1) and MIN_POLYGON_VERTICES <= p1 <= MAX_FENCE_ITEMS):
            raise FenceItemsError(
                item.seq, mavlink.MAV_MISSION_INVALID_PARAM1, f"vertex count {p1:g} not a whole number in [3, 200]"
            )
    elif item.command in (CMD_FENCE_CIRCLE_INCLUSION, CMD_FENCE_CIRCLE_EXCLUSION):
        if not (math.isfinite(p1) and p1 > 0):
            raise FenceItemsError(item.seq, mavlink.MAV_MISSION_INVALID_PARAM1, f"circle radius {p1:g} m not > 0")


def parse_fence(items: tuple[MissionItem, ...]) -> Fence:
    """The fence of a whole upload; FenceItemsError (MAV_MISSION_ERROR, ArduPilot's answer) when a polygon's
    vertices are fewer than its count says, or another polygon starts inside one."""
    polygons: list[Polygon] = []
    circles: list[Circle] = []
    ret: tuple[float, float, float] | None = None
    i = 0
    while i < len(items):
        item = items[i]
        check_fence_item(item)
        lat, lon = e7_to_deg(item.x), e7_to_deg(item.y)
        if item.command == CMD_FENCE_RETURN_POINT:
            ret = (lat, lon, item.z)
        elif item.command in (CMD_FENCE_CIRCLE_INCLUSION, CMD_FENCE_CIRCLE_EXCLUSION):
            circles.append(Circle(lat, lon, item.param1, item.command == CMD_FENCE_CIRCLE_INCLUSION))
        else:
            count = int(item.param1)
            group = items[i : i + count]
            if len(group) < count or any(g.command != item.command or g.param1 != item.param1 for g in group):
                raise FenceItemsError(item.seq, mavlink.MAV_MISSION_ERROR, f"polygon of {count} vertices incomplete")
            for g in group:
                check_fence_item(g)
            vertices = tuple((e7_to_deg(g.x), e7_to_deg(g.y)) for g in group)
            polygons.append(Polygon(vertices, item.command == CMD_FENCE_VERTEX_INCLUSION))
            i += count
            continue
        i += 1
    return Fence(tuple(polygons), tuple(circles), ret)


def check_rally_item(item: MissionItem) -> None:
    """One rally item's checks (FenceItemsError): NAV_RALLY_POINT, a global frame, a position, a finite altitude."""
    if item.command != CMD_RALLY_POINT:
        raise FenceItemsError(item.seq, mavlink.MAV_MISSION_UNSUPPORTED, f"command {item.command} is not a rally point")
    _check_location(item)
    if not math.isfinite(item.z):
        raise FenceItemsError(item.seq, mavlink.MAV_MISSION_INVALID_PARAM7, "altitude not finite")


def parse_rally(items: tuple[MissionItem, ...], home_alt_m: float = 0.0) -> tuple[RallyPoint, ...]:
    """Rally points of an upload (altitudes above home; AMSL frames converted with ``home_alt_m``)."""
    out = []
    for item in items:
        check_rally_item(item)
        out.append(RallyPoint(e7_to_deg(item.x), e7_to_deg(item.y), item.alt_rel_m(home_alt_m)))
    return tuple(out)


# ---------------------------------------------------------------------------------------------- geometry


def inside_polygon(north_m: float, east_m: float, vertices_ne: tuple[tuple[float, float], ...]) -> bool:
    """Whether (north, east) is inside the polygon (vertices north/east in metres; even-odd rule, a point on an
    edge counts as inside)."""
    inside = False
    n = len(vertices_ne)
    for k in range(n):
        n1, e1 = vertices_ne[k]
        n2, e2 = vertices_ne[(k + 1) % n]
        if _on_segment(north_m, east_m, n1, e1, n2, e2):
            return True
        if (e1 > east_m) != (e2 > east_m):
            cross_n = n1 + (east_m - e1) * (n2 - n1) / (e2 - e1)
            if north_m < cross_n:
                inside = not inside
    return inside


def _on_segment(pn: float, pe: float, n1: float, e1: float, n2: float, e2: float) -> bool:
    cross = (n2 - n1) * (pe - e1) - (e2 - e1) * (pn - n1)
    if abs(cross) > 1e-9 * max(1.0, math.hypot(n2 - n1, e2 - e1)):
        return False
    return min(n1, n2) - 1e-9 <= pn <= max(n1, n2) + 1e-9 and min(e1, e2) - 1e-9 <= pe <= max(e1, e2) + 1e-9


@dataclass(frozen=True)
class LocalFence:
    """A :class:`Fence` on the tangent plane of a reference point: what a breach check needs, precomputed."""

    polygons: tuple[tuple[tuple[tuple[float, float], ...], bool], ...]
    circles: tuple[tuple[float, float, float, bool], ...]

    @classmethod
    def of(cls, fence: Fence, ref: Home) -> LocalFence:
        """``fence`` in metres north/east of ``ref``."""
        polys = tuple(
            (tuple(horizontal_offset_m(lat, lon, ref) for lat, lon in p.vertices), p.inclusion) for p in fence.polygons
        )
        circles = tuple(
            (*horizontal_offset_m(c.lat_deg, c.lon_deg, ref), c.radius_m, c.inclusion) for c in fence.circles
        )
        return cls(polys, circles)

    @property
    def empty(self) -> bool:
        """No zones."""
        return not self.polygons and not self.circles

    def breach(self, north_m: float, east_m: float) -> str:
        """ "" inside the fence, else which zone is broken ("inclusion polygon 1", "exclusion circle 2", ...)."""
        for k, (verts, inclusion) in enumerate(self.polygons, start=1):
            if inside_polygon(north_m, east_m, verts) != inclusion:
                return f"{'inclusion' if inclusion else 'exclusion'} polygon {k}"
        for k, (cn, ce, r, inclusion) in enumerate(self.circles, start=1):
            if (math.hypot(north_m - cn, east_m - ce) <= r) != inclusion:
                return f"{'inclusion' if inclusion else 'exclusion'} circle {k}"
        return ""


NO_FENCE = LocalFence((), ())
