"""The log's own mission beside what was learned: each item of the mission a flight log holds, whether the vehicle
reported reaching it, and the learned subgoal nearest it (``log_mission`` of ``gcs learn --json``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from vehicle_sim.protocol.geodesy import offsets_from_home_m
from vehicle_sim.protocol.mission_item import command_name

if TYPE_CHECKING:
    from groundstation.ingest.log_mission import FlightMission
    from groundstation.learning.subgoals import Subgoal
    from vehicle_sim.protocol.geodesy import Home


def item_positions_m(mission: FlightMission, home: Home | None) -> np.ndarray:
    """``(I, 3)`` north, east, up of home of each item (NaN rows for items without a position, or without a
    home to place them)."""
    out = np.full((len(mission.items), 3), np.nan)
    if home is None:
        return out
    for k, item in enumerate(mission.items):
        up = item.alt_above_home_m(home.alt_m)
        if item.lat_deg is None or item.lon_deg is None or up is None:
            continue
        north, east = offsets_from_home_m(item.lat_deg, item.lon_deg, home)
        out[k] = (float(north), float(east), up)
    return out


def log_mission_json(mission: FlightMission, home: Home | None, subgoals: Sequence[Subgoal]) -> list[dict[str, Any]]:
    """One object per item: ``seq``, ``command`` (MAV_CMD id) and ``name``, ``lat``, ``lon``, ``alt_m`` (above
    home), ``reached`` (None when the log holds no progress reports), ``nearest_subgoal`` (index into the learned
    subgoals) with ``distance_m`` (3-D), ``horizontal_m`` and ``vertical_m``; None where an item has no position."""
    positions = item_positions_m(mission, home)
    sg = np.array([[s.north_m, s.east_m, s.up_m] for s in subgoals]).reshape(-1, 3)
    out = []
    for item, where in zip(mission.items, positions, strict=True):
        entry: dict[str, Any] = {
            "seq": item.seq,
            "command": item.command,
            "name": command_name(item.command).removeprefix("MAV_CMD_"),
            "lat": item.lat_deg,
            "lon": item.lon_deg,
            "alt_m": item.alt_above_home_m(home.alt_m if home is not None else None),
            "reached": (item.seq in mission.reached) if mission.reports else None,
            "nearest_subgoal": None,
            "distance_m": None,
            "horizontal_m": None,
            "vertical_m": None,
        }
        if np.all(np.isfinite(where)) and sg.shape[0]:
            gap = sg - where
            k = int(np.argmin(np.linalg.norm(gap, axis=1)))
            entry.update(
                nearest_subgoal=k,
                distance_m=float(np.linalg.norm(gap[k])),
                horizontal_m=float(np.hypot(gap[k, 0], gap[k, 1])),
                vertical_m=float(abs(gap[k, 2])),
            )
        out.append(entry)
    return out
