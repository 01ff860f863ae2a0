"""The encoding of learned 3-D subgoals as a MAVLink mission (``LearnResult.subgoals`` / ``LearnResult.sequence``).

Home, NAV_TAKEOFF, [DO_CHANGE_SPEED], one NAV_WAYPOINT per visit, then the end action, as the planar
encoder (:func:`groundstation.mission.items.subgoals_to_mission`) with the same :class:`MissionOptions`:

* waypoints in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: latitude and longitude of the subgoal's north/east offset
  from home on the tangent plane (:func:`vehicle_sim.protocol.geodesy.global_from_offsets`), altitude its height
  above home; param1 the hold time, param2 the acceptance radius, param4 the subgoal's heading in degrees
  (``yaw_from_subgoals=False``: NaN, the autopilot's own heading rule, ArduCopter's "face next waypoint");
* the take-off top: a first visit within :data:`TAKEOFF_RADIUS_M` horizontally of home is the climb of the
  take-off, so it sets NAV_TAKEOFF's altitude (unless ``takeoff_alt_m`` is given) instead of becoming a
  waypoint; otherwise the take-off climbs to the first waypoint's height (at least :data:`MIN_TAKEOFF_ALT_3D_M`);
* the landing: a last visit below :data:`LANDING_ALT_M` is the landing of the demonstration: with the LAND
  end action the vehicle lands at its horizontal position; with HOLD or RTL it is dropped;
* any other visit below :data:`LANDING_ALT_M` is time on the ground (before the take-off, a touch-down between
  flights that did not disarm): the mission's own take-off and landing stand for it, so it is no waypoint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import (
    SPEED_TYPE_GROUND,
    THROTTLE_NO_CHANGE,
    EndAction,
    Mission,
    MissionOptions,
    checked_visits,
    mission_frame_item,
    mission_to_planar,
    position_item,
)
from vehicle_sim.protocol.geodesy import Home, deg_to_e7, global_from_offsets
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    home_item,
)

TAKEOFF_RADIUS_M = 5.0
"""A first visit this close to home horizontally is the take-off top."""
LANDING_ALT_M = 2.0
"""A last visit lower than this above home is the landing."""
MIN_TAKEOFF_ALT_3D_M = 2.0
"""Lowest take-off altitude of a 3-D mission."""


def _lat_lon_e7(north_m: float, east_m: float, home: Home) -> tuple[int, int]:
    lat, lon = global_from_offsets(north_m, east_m, home)
    return deg_to_e7(float(lat)), deg_to_e7(float(lon))


def _split_ends(
    subgoals: Sequence[Subgoal], sequence: Sequence[int]
) -> tuple[Subgoal | None, list[int], Subgoal | None]:
    """(take-off top or None, the visits that become waypoints, the landing or None)."""
    visits = list(sequence)
    landing = None
    if len(visits) > 1 and subgoals[visits[-1]].up_m < LANDING_ALT_M:
        landing = subgoals[visits.pop()]
    visits = [k for k in visits if subgoals[k].up_m >= LANDING_ALT_M]  # on the ground: not a waypoint
    top = None
    if len(visits) > 1 and math.hypot(subgoals[visits[0]].north_m, subgoals[visits[0]].east_m) <= TAKEOFF_RADIUS_M:
        top = subgoals[visits.pop(0)]
    return top, visits, landing


def subgoals3d_to_mission(
    subgoals: Sequence[Subgoal],
    sequence: Sequence[int],
    home: Home,
    options: MissionOptions | None = None,
    yaw_from_subgoals: bool = True,
) -> Mission:
    """Home, takeoff, [speed], one waypoint per visit (lat/lon/alt and heading), end action (module docstring)."""
    options = options or MissionOptions()
    home = checked_visits(sequence, len(subgoals), home)
    top, visits, landing = _split_ends(subgoals, sequence)
    takeoff_alt_m = options.takeoff_alt_m
    if takeoff_alt_m is None:
        first_up = top.up_m if top is not None else subgoals[visits[0]].up_m if visits else MIN_TAKEOFF_ALT_3D_M
        takeoff_alt_m = max(float(first_up), MIN_TAKEOFF_ALT_3D_M)
    home_lat, home_lon = deg_to_e7(home.lat_deg), deg_to_e7(home.lon_deg)
    items = [
        home_item(home),
        position_item(CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan), home_lat, home_lon, takeoff_alt_m),
    ]
    if options.cruise_speed_m_s is not None:
        items.append(
            mission_frame_item(
                CMD_DO_CHANGE_SPEED, (SPEED_TYPE_GROUND, options.cruise_speed_m_s, THROTTLE_NO_CHANGE, 0.0)
            )
        )
    last = (home_lat, home_lon, takeoff_alt_m)
    for index in visits:
        goal = subgoals[index]
        lat, lon = _lat_lon_e7(goal.north_m, goal.east_m, home)
        yaw_deg = math.degrees(goal.yaw_rad) if yaw_from_subgoals else math.nan
        last = (lat, lon, float(goal.up_m))
        items.append(
            position_item(CMD_NAV_WAYPOINT, (options.hold_s, options.acceptance_radius_m, 0.0, yaw_deg), *last)
        )
    if options.end_action is EndAction.LAND:
        lat, lon = last[:2] if landing is None else _lat_lon_e7(landing.north_m, landing.east_m, home)
        items.append(position_item(CMD_NAV_LAND, (0.0, 0.0, 0.0, math.nan), lat, lon, 0.0))
    elif options.end_action is EndAction.HOLD:
        items.append(position_item(CMD_NAV_LOITER_UNLIM, (0.0, 0.0, 0.0, math.nan), *last))
    else:
        items.append(mission_frame_item(CMD_NAV_RETURN_TO_LAUNCH, (0.0, 0.0, 0.0, 0.0)))
    return Mission.from_items(items)


NORTH_TOLERANCE_M = 1.0
"""The planar vehicle refuses locations further than this off its east axis through home."""


def mission_frame(mission: Mission) -> Frame:
    """3-D when a located item lies more than :data:`NORTH_TOLERANCE_M` off the planar vehicle's axis, else
    planar (which bundled vehicle ``gcs fly`` of a mission file starts)."""
    off = any(abs(p.north_m) > NORTH_TOLERANCE_M for p in mission_to_planar(mission))
    return FRAME_3D if off else PLANAR
