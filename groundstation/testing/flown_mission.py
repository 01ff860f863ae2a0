"""The mission a generated flight (:mod:`groundstation.testing.synthetic3d`) flew, as the autopilot holds it, and
what it reports while flying it: for the log writers, so generated logs carry their mission as real ones do.

Items as ArduCopter numbers them: 0 home (frame GLOBAL, altitude above mean sea level), 1 NAV_TAKEOFF to the
plan's take-off height, 2.. one NAV_WAYPOINT per waypoint (frame GLOBAL_RELATIVE_ALT; param1 the hold time, the
plan's end hover on the last one; param2 the acceptance radius), a DO_JUMP back to the first waypoint when the
plan flies more than one lap, then NAV_RETURN_TO_LAUNCH or NAV_LAND (latitude = longitude = 0: "here").

While flying, the autopilot reports ``MISSION_ITEM_REACHED`` (and the text ``Reached command #N``) when a waypoint
is reached, and ``MISSION_CURRENT`` (the item it flies toward) once a second.
"""

from __future__ import annotations

import numpy as np

from groundstation.testing.synthetic3d import LogRows
from vehicle_sim.protocol.geodesy import deg_to_e7, global_from_offsets
from vehicle_sim.protocol.mission_item import (
    CMD_DO_JUMP,
    CMD_NAV_LAND,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    MissionItem,
    home_item,
)

FIRST_WAYPOINT_SEQ = 2
"""Sequence number of the first waypoint (0 home, 1 take-off)."""


def _item(seq: int, frame: int, command: int, params: tuple[float, float, float, float], x: int, y: int, z: float):
    return MissionItem(seq, frame, command, 0, 1, *params, x, y, z)


def mission_items(rows: LogRows) -> list[MissionItem]:
    """The mission of the rows' plan (module docstring); ValueError when the rows carry no plan."""
    plan = rows.plan
    if plan is None:
        raise ValueError("these rows carry no plan (simulate_log sets one)")
    home = rows.home
    items = [
        home_item(home),
        _item(1, FRAME_GLOBAL_RELATIVE_ALT, CMD_NAV_TAKEOFF, (0, 0, 0, 0), 0, 0, plan.takeoff_alt_m),
    ]
    wps = np.asarray(plan.waypoints, dtype=float)
    lat, lon = global_from_offsets(wps[:, 0], wps[:, 1], home)
    for w, (la, lo, up) in enumerate(zip(np.atleast_1d(lat), np.atleast_1d(lon), wps[:, 2], strict=True)):
        hold = plan.end_hover_s if w == wps.shape[0] - 1 else 0.0
        params = (hold, plan.acceptance_m, 0.0, 0.0)
        items.append(
            _item(len(items), FRAME_GLOBAL_RELATIVE_ALT, CMD_NAV_WAYPOINT, params, deg_to_e7(la), deg_to_e7(lo), up)
        )
    if plan.laps > 1:
        items.append(_item(len(items), FRAME_MISSION, CMD_DO_JUMP, (FIRST_WAYPOINT_SEQ, plan.laps - 1, 0, 0), 0, 0, 0))
    end = CMD_NAV_RETURN_TO_LAUNCH if plan.end == "rtl" else CMD_NAV_LAND
    items.append(_item(len(items), FRAME_GLOBAL_RELATIVE_ALT, end, (0, 0, 0, 0), 0, 0, 0.0))
    return items


def reached_reports(rows: LogRows) -> list[tuple[float, int]]:
    """``(time since power-up, seq)`` of every "waypoint reached" the autopilot reports."""
    return [(t, FIRST_WAYPOINT_SEQ + w) for t, w in rows.reached_s]


def current_items(rows: LogRows) -> np.ndarray:
    """(M,) the item each row's flight flies toward (MISSION_CURRENT): the take-off, then the next waypoint, then
    the end item; 0 outside flights."""
    n_wps = len(np.asarray(rows.waypoints))
    end_seq = len(mission_items(rows)) - 1
    current = np.zeros(rows.t_s.shape[0], dtype=np.int64)
    reach_t = np.array([t for t, _ in rows.reached_s])
    for f in np.unique(rows.flight[rows.flight > 0]):
        sel = np.flatnonzero(rows.flight == f)
        t0, t1 = rows.t_s[sel[0]], rows.t_s[sel[-1]]
        mine = np.sort(reach_t[(reach_t >= t0) & (reach_t <= t1)])
        done = np.searchsorted(mine, rows.t_s[sel], side="right")
        seq = np.where(done == 0, 1, FIRST_WAYPOINT_SEQ + done % max(n_wps, 1))
        current[sel] = np.where(done >= mine.shape[0], end_seq, seq) if mine.size else seq
    return current
