"""GUIDED targets from MAVLink, mapped onto the vehicle's plane and handed to the autopilot whole or not at all.

Sources: SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT, ArduPilot's guided-goto mission item
(MISSION_ITEM(_INT) with current = 2; 3 = change altitude only) and MAV_CMD_DO_REPOSITION. A target is refused,
and nothing about the vehicle changes, when

* it is not a place this vehicle can be: a frame other than the global ones (0, 3, 5, 6) or LOCAL_NED /
  LOCAL_OFFSET_NED / BODY_OFFSET_NED; a used field that is not finite; latitude/longitude out of range; for the
  planar vehicle, a position more than ``NORTH_TOLERANCE_M`` north or south of the flight line through home
  (lat = lon = 0 in SET_POSITION_TARGET_GLOBAL_INT is the point 0 N 0 E, thousands of kilometres away, as in
  ArduCopter) or a north velocity (the planar vehicle cannot move north; the 3-D one flies both);
* or the autopilot will not fly it: not in GUIDED, not flying, below home, or outside the enabled fence
  (ArduCopter's ``check_destination_within_fence``).

The type mask is read as ArduCopter reads it: position used unless any of its X/Y/Z IGNORE bits is set,
velocity used unless any of VX/VY/VZ IGNORE is set; with a position, the velocity is not flown (no feed-forward);
acceleration-only targets are refused. Answers: SET_POSITION_TARGET_* have no reply in MAVLink, so a refusal is
explained by a STATUSTEXT sent to the sender only; the guided item is answered with MISSION_ACK ACCEPTED or
ERROR (ArduPilot); DO_REPOSITION with ACCEPTED, DENIED (not in GUIDED without the change-mode flag, a bad
location, lat = lon = 0 or relative altitude 0, which ArduCopter's ``Location::sanitize`` rejects) or FAILED
(the autopilot refuses the destination).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.mission_store import NORTH_TOLERANCE_M
from vehicle_sim.autopilot.modes import GUIDED
from vehicle_sim.protocol.geodesy import Home, lat_to_north_m, lon_to_east_m
from vehicle_sim.protocol.mission_item import FRAMES_AMSL, FRAMES_GLOBAL, FRAMES_RELATIVE, MissionItem

M = mavlink
POS_IGNORE = (
    M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE | M.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
VEL_IGNORE = (
    M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
LOCAL_FRAMES = frozenset({M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED})
"""Local frames a position target may use (the vehicle never yaws, so body offsets are local offsets)."""
GUIDED_GOTO, GUIDED_ALTITUDE = 2, 3
"""MISSION_ITEM(_INT).current values ArduPilot reads as a guided goto / an altitude change (GCS_Common.cpp)."""
GUIDED_ITEM_CURRENT = frozenset({GUIDED_GOTO, GUIDED_ALTITUDE})
NORTH_SPEED_TOLERANCE_M_S = 0.05
"""A velocity target's north component must be within this of zero."""


class TargetRefused(ValueError):
    """A target that cannot be flown; the message says why (it goes into a STATUSTEXT)."""


@dataclass(frozen=True)
class PlanarFrame:
    """Where MAVLink positions land on this vehicle: y metres east of home, z metres up, n metres north; for the
    planar vehicle north is always 0 and a target further off its axis than ``north_tolerance_m`` is refused (the
    3-D vehicle's frame has an infinite tolerance: north is a coordinate like the others)."""

    home: Home
    north_tolerance_m: float = NORTH_TOLERANCE_M

    @property
    def three_d(self) -> bool:
        """The 3-D vehicle's frame (targets keep their north)."""
        return math.isinf(self.north_tolerance_m)

    def from_global(
        self, lat_deg: float, lon_deg: float, alt_m: float, frame: int, home_up_m: float = 0.0
    ) -> tuple[float, float, float]:
        """(y, z, n) of a global position in ``frame`` (0/5 altitude AMSL, 3/6 above home, which is ``home_up_m``
        above the origin); TargetRefused otherwise."""
        if frame not in FRAMES_GLOBAL:
            raise TargetRefused(f"frame {frame} not supported")
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg) and math.isfinite(alt_m)):
            raise TargetRefused("position not finite")
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            raise TargetRefused("latitude/longitude out of range")
        north = lat_to_north_m(lat_deg, self.home)
        if abs(north) > self.north_tolerance_m:
            raise TargetRefused(f"{north:.0f} m off the flight line")
        z = alt_m - self.home.alt_m if frame in FRAMES_AMSL else alt_m + home_up_m
        return lon_to_east_m(lon_deg, self.home), z, north if self.three_d else 0.0

    def from_local(
        self, frame: int, ned_m: tuple[float, float, float], here: tuple[float, float], here_north_m: float = 0.0
    ) -> tuple[float, float, float]:
        """(y, z, n) of a local NED position (absolute from home, or an offset from ``here`` = (y, z) and
        ``here_north_m``)."""
        if frame not in LOCAL_FRAMES:
            raise TargetRefused(f"frame {frame} not supported")
        north, east, down = ned_m
        if not all(math.isfinite(v) for v in ned_m):
            raise TargetRefused("position not finite")
        if abs(north) > self.north_tolerance_m:
            raise TargetRefused(f"{north:.0f} m north is off the flight line")
        n = north if self.three_d else 0.0
        if frame == M.MAV_FRAME_LOCAL_NED:
            return east, -down, n
        return here[0] + east, here[1] - down, here_north_m + n

    def velocity_of(self, vel_ned_m_s: tuple[float, float, float]) -> tuple[float, float, float]:
        """(vy east, vz up, vn north) of a NED velocity; TargetRefused if not finite, or (planar) it has a north
        component."""
        north, east, down = vel_ned_m_s
        if not all(math.isfinite(v) for v in vel_ned_m_s):
            raise TargetRefused("velocity not finite")
        if not self.three_d and abs(north) > NORTH_SPEED_TOLERANCE_M_S:
            raise TargetRefused("north velocity is off the flight line")
        return east, -down, north if self.three_d else 0.0


def _check(refusal: str) -> None:
    if refusal:
        raise TargetRefused(refusal)


def _position_or_velocity(
    ap, frame: PlanarFrame, msg, position: Callable[[], tuple[float, float, float]], frames: frozenset[int]
) -> None:
    """The part of a SET_POSITION_TARGET_* its type mask uses: the position (from ``position()``), else the
    velocity (in one of ``frames``); TargetRefused when neither is usable or the autopilot refuses it."""
    mask = int(msg.type_mask)
    if not mask & POS_IGNORE:
        y, z, n = position()
        _check(ap.guided_position(y, z, n))
    elif not mask & VEL_IGNORE:
        if int(msg.coordinate_frame) not in frames:
            raise TargetRefused(f"frame {int(msg.coordinate_frame)} not supported")
        vy, vz, vn = frame.velocity_of((float(msg.vx), float(msg.vy), float(msg.vz)))
        _check(ap.guided_velocity(vy, vz, vn))
    else:
        raise TargetRefused("only position or velocity targets are supported")


def position_target_local(ap, frame: PlanarFrame, msg, here: tuple[float, float]) -> None:
    """SET_POSITION_TARGET_LOCAL_NED to the autopilot; TargetRefused (nothing applied) when it cannot be flown."""
    _position_or_velocity(
        ap,
        frame,
        msg,
        lambda: frame.from_local(int(msg.coordinate_frame), (float(msg.x), float(msg.y), float(msg.z)), here, ap.n),
        LOCAL_FRAMES,
    )


def position_target_global(ap, frame: PlanarFrame, msg) -> None:
    """SET_POSITION_TARGET_GLOBAL_INT to the autopilot; TargetRefused (nothing applied) when it cannot be flown."""
    _position_or_velocity(
        ap,
        frame,
        msg,
        lambda: frame.from_global(
            msg.lat_int * 1e-7, msg.lon_int * 1e-7, float(msg.alt), int(msg.coordinate_frame), ap.home_up_m
        ),
        FRAMES_GLOBAL,
    )


def guided_item(ap, frame: PlanarFrame, msg) -> None:
    """ArduPilot's guided goto (current = 2) or altitude change (current = 3); TargetRefused when refused."""
    item = MissionItem.from_message(msg)
    if int(msg.current) == GUIDED_ALTITUDE:
        if item.frame not in FRAMES_GLOBAL or not math.isfinite(item.z):
            raise TargetRefused("altitude not usable")
        z = item.z - frame.home.alt_m if item.frame in FRAMES_AMSL else item.z + ap.home_up_m
        _check(ap.guided_position(None, z))
        return
    y, z, n = frame.from_global(item.lat_deg, item.lon_deg, item.z, item.frame, ap.home_up_m)
    _check(ap.guided_position(y, z, n))


def reposition(ap, frame: PlanarFrame, p: tuple[float, ...], coordinate_frame: int | None) -> int:
    """MAV_CMD_DO_REPOSITION (p2 bit 0: switch to GUIDED; p5/p6 lat/lon, x 1e7 in COMMAND_INT; p7 alt): MAV_RESULT."""
    change_mode = math.isfinite(p[1]) and int(p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    if ap.mode != GUIDED and not change_mode:
        return M.MAV_RESULT_DENIED
    if coordinate_frame is None:
        lat, lon, fr = p[4], p[5], M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    else:
        lat, lon, fr = p[4] * 1e-7, p[5] * 1e-7, coordinate_frame
    if (lat == 0 and lon == 0) or (fr in FRAMES_RELATIVE and p[6] == 0):
        return M.MAV_RESULT_DENIED  # ArduCopter's Location::sanitize: "here" is not a destination
    try:
        y, z, n = frame.from_global(lat, lon, p[6], fr, ap.home_up_m)
    except TargetRefused:
        return M.MAV_RESULT_DENIED
    if ap.mode != GUIDED:
        if ap.destination_refusal(y, z, n) or not ap.flying or ap.set_mode(GUIDED) != M.MAV_RESULT_ACCEPTED:
            return M.MAV_RESULT_FAILED
    return M.MAV_RESULT_ACCEPTED if not ap.guided_position(y, z, n) else M.MAV_RESULT_FAILED
