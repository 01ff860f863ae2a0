"""What each learned subgoal is to the flight, the way a pilot reads a log: the take-off top, a waypoint flown
through, a hover (a dwell), or the landing; with the longest dwell at it.

From the demonstration and its learned subgoals in visit order (:func:`subgoal_kinds`):

* ``takeoff``: the first subgoal visited, when it lies within ``takeoff_radius_m`` horizontally of where the flight
  began and more than ``climb_m`` above it (the top of the climb from the take-off spot);
* ``land``: the last subgoal visited, when it lies no more than ``land_height_m`` above the flight's last sample
  (the ground it came down to);
* ``hover``: any other subgoal the vehicle held at for ``hover_s`` or more in one stretch: within ``hold_radius_m``
  horizontally and ``hold_height_m`` vertically of it, slower than ``hold_speed_m_s`` (a dwell is the strongest
  evidence of a subgoal there is: a waypoint with a hold time, a pilot's pause, RTL's loiter above home);
* ``waypoint``: the others.

``hold_s`` is the longest such stretch at each subgoal (0 when it never held), whatever its kind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from groundstation.ingest.track import Demonstration

KINDS = ("takeoff", "waypoint", "hover", "land")


@dataclass(frozen=True)
class KindSettings:
    """Thresholds of :func:`subgoal_kinds` (module docstring)."""

    takeoff_radius_m: float = 5.0
    climb_m: float = 1.0
    land_height_m: float = 2.0
    hover_s: float = 5.0
    hold_radius_m: float = 3.0
    hold_height_m: float = 1.5
    hold_speed_m_s: float = 1.0


def hold_seconds(demo: Demonstration, pose: np.ndarray, settings: KindSettings) -> float:
    """The longest stretch of consecutive samples (within a segment) held at ``pose`` (module docstring)."""
    neu = demo.frame.north_east_up(demo.pose)
    goal = demo.frame.north_east_up(pose[None, :])[0]
    vel = demo.frame.north_east_up(demo.vel)
    held = (
        (np.hypot(neu[:, 0] - goal[0], neu[:, 1] - goal[1]) <= settings.hold_radius_m)
        & (np.abs(neu[:, 2] - goal[2]) <= settings.hold_height_m)
        & (np.linalg.norm(vel, axis=1) < settings.hold_speed_m_s)
    )
    if not held.any():
        return 0.0
    seg = demo.segment
    # a stretch starts at every sample that does not continue a held one of its segment
    starts = np.concatenate([[True], (seg[1:] != seg[:-1]) | ~held[1:] | ~held[:-1]])
    lengths = np.bincount(np.cumsum(starts), weights=held.astype(np.float64))
    return float(lengths.max()) / demo.rate_hz


def subgoal_kinds(
    demo: Demonstration, poses: np.ndarray, sequence: tuple[int, ...], settings: KindSettings
) -> tuple[list[str], list[float]]:
    """The kind and the longest hold (seconds) of each subgoal ``poses (K, D)`` visited in ``sequence``."""
    neu = demo.frame.north_east_up(poses)
    start = demo.frame.north_east_up(demo.pose[:1])[0]
    end_up = float(demo.frame.north_east_up(demo.pose[-1:])[0, 2])
    holds = [hold_seconds(demo, p, settings) for p in poses]
    kinds = ["hover" if h >= settings.hover_s else "waypoint" for h in holds]
    if sequence:
        first, last = sequence[0], sequence[-1]
        if neu[last, 2] <= end_up + settings.land_height_m:
            kinds[last] = "land"
        top = neu[first]
        if math.hypot(top[0] - start[0], top[1] - start[1]) <= settings.takeoff_radius_m and (
            top[2] > start[2] + settings.climb_m
        ):
            kinds[first] = "takeoff"
    return kinds, holds
