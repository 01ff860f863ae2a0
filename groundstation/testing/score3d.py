"""How well a 3-D learning run recovered a flight's mission, scored the way a pilot reads a flight: for tests and
benchmarks.

For each flight (:func:`score_flight`), against the waypoints the vehicle reported reaching during it and the holds
it made:

* a reached waypoint is **found** when a subgoal lies no more than ``beyond_m`` (2 m) horizontally beyond the flown
  track's own closest approach to it and within ``vertical_m`` (2 m) of its height (the track is the log's own,
  at whatever rate it was logged); ``matched`` is the looser 10 m / 3 m of the earlier evaluation;
* a hold (hover) of at least ``min_hover_s`` (5 s) is **found** when a subgoal lies within ``hover_m`` (3 m)
  horizontally and ``vertical_m`` of where the track held;
* the count is **within bounds** when there are at most ``waypoints + 3`` subgoals (take-off top, return point,
  landing), and the subgoals that are neither a waypoint nor a hover found are **labelled** when their ``kind`` is
  ``takeoff``, ``land`` or ``hover``.

A flight meets the target when every reached waypoint and every hold is found and the count is within bounds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

EXTRA_KINDS = ("takeoff", "land", "hover")


@dataclass(frozen=True)
class FlightTruth:
    """What one flight did: the waypoints it reached, its holds, and the log's own track of it."""

    waypoints: np.ndarray
    """(W, 3) north, east, up of home of the waypoints reached during the flight."""
    holds: np.ndarray
    """(H, 3) where the track held still for at least the hover time (mean position during the hold)."""
    track: np.ndarray
    """(M, 3) the log's positions of the flight (north, east, up of home)."""


@dataclass(frozen=True)
class FlightScore:
    """The score of one flight (module docstring)."""

    waypoints: int
    found: int
    matched: int
    beyond_m: tuple[float, ...]
    """Per waypoint: horizontal distance of the best subgoal within the vertical tolerance, minus the track's own
    closest approach (inf when none is within the vertical tolerance)."""
    vertical_m: tuple[float, ...]
    holds: int
    holds_found: int
    subgoals: int
    unlabelled_extras: int

    @property
    def count_ok(self) -> bool:
        """At most waypoints + 3 subgoals."""
        return self.subgoals <= self.waypoints + 3

    @property
    def all_found(self) -> bool:
        """Every reached waypoint found (the first target)."""
        return self.found == self.waypoints

    @property
    def meets_target(self) -> bool:
        """Every waypoint and hold found, the count within bounds."""
        return self.all_found and self.holds_found == self.holds and self.count_ok

    def as_json(self) -> dict:
        """Plain numbers for JSON."""
        return {
            "waypoints": self.waypoints,
            "found": self.found,
            "matched_10m_3m": self.matched,
            "beyond_m": [round(x, 2) if math.isfinite(x) else None for x in self.beyond_m],
            "vertical_m": [round(x, 2) for x in self.vertical_m],
            "holds": self.holds,
            "holds_found": self.holds_found,
            "subgoals": self.subgoals,
            "unlabelled_extras": self.unlabelled_extras,
            "meets_target": self.meets_target,
        }


def closest_approach_m(track: np.ndarray, point: np.ndarray) -> float:
    """Horizontal closest approach of a track ``(M, 3)`` to a point (north, east, up)."""
    return float(np.min(np.hypot(track[:, 0] - point[0], track[:, 1] - point[1])))


def score_flight(
    subgoals: np.ndarray,
    kinds: Sequence[str],
    truth: FlightTruth,
    beyond_m: float = 2.0,
    vertical_m: float = 2.0,
    hover_m: float = 3.0,
) -> FlightScore:
    """Score learned subgoals ``(K, 3)`` (north, east, up) with their kinds against one flight's truth."""
    sg = np.asarray(subgoals, dtype=float).reshape(-1, 3)
    wps, holds = truth.waypoints.reshape(-1, 3), truth.holds.reshape(-1, 3)
    dh = np.hypot(sg[:, None, 0] - wps[None, :, 0], sg[:, None, 1] - wps[None, :, 1])
    dv = np.abs(sg[:, None, 2] - wps[None, :, 2])
    reach = np.array([closest_approach_m(truth.track, w) for w in wps])
    beyond = np.where(dv <= vertical_m, dh - reach[None, :], np.inf)
    best = beyond.min(axis=0) if sg.shape[0] else np.full(wps.shape[0], np.inf)
    best_v = (
        dv[np.argmin(np.where(np.isfinite(beyond), beyond, 1e9), axis=0), np.arange(wps.shape[0])]
        if sg.shape[0]
        else np.full(wps.shape[0], np.inf)
    )
    found_wp = beyond <= beyond_m
    hh = np.hypot(sg[:, None, 0] - holds[None, :, 0], sg[:, None, 1] - holds[None, :, 1])
    hv = np.abs(sg[:, None, 2] - holds[None, :, 2])
    found_hold = (hh <= hover_m) & (hv <= vertical_m)
    explained = found_wp.any(axis=1) | found_hold.any(axis=1)
    unlabelled = sum(1 for k in range(sg.shape[0]) if not explained[k] and kinds[k] not in EXTRA_KINDS)
    return FlightScore(
        waypoints=int(wps.shape[0]),
        found=int(found_wp.any(axis=0).sum()),
        matched=int(((dh <= 10.0) & (dv <= 3.0)).any(axis=0).sum()),
        beyond_m=tuple(float(x) for x in best),
        vertical_m=tuple(float(x) for x in best_v),
        holds=int(holds.shape[0]),
        holds_found=int(found_hold.any(axis=0).sum()),
        subgoals=int(sg.shape[0]),
        unlabelled_extras=unlabelled,
    )


def flight_truth(rows, flight: int, track_t_s: np.ndarray, track: np.ndarray, min_hover_s: float = 5.0) -> FlightTruth:
    """The truth of flight ``flight`` of generated rows (:mod:`groundstation.testing.synthetic3d`): the waypoints
    reported reached during it, its holds of at least ``min_hover_s`` (where the log's track ``(M, 3)`` at times
    ``track_t_s``, the boot clock of a log without reboots, held), and that track."""
    sel = np.flatnonzero(rows.flight == flight)
    t0, t1 = rows.t_s[sel[0]], rows.t_s[sel[-1]]
    reached = sorted({w for t, w in rows.reached_s if t0 <= t <= t1})
    holds = []
    for start, end, _ in rows.holds:
        if t0 <= start <= t1 and end - start >= min_hover_s - 0.1:
            during = (track_t_s >= start) & (track_t_s <= end)
            if during.any():
                holds.append(track[during].mean(axis=0))
    return FlightTruth(
        waypoints=np.asarray(rows.waypoints, dtype=float)[reached].reshape(-1, 3),
        holds=np.array(holds).reshape(-1, 3),
        track=track,
    )


def summarise(scores: Sequence[FlightScore]) -> dict:
    """Pooled figures over flights."""
    n = max(len(scores), 1)
    beyond = np.array([b for s in scores for b in s.beyond_m])
    finite = beyond[np.isfinite(beyond)]

    def q(p: float) -> float | None:
        return round(float(np.quantile(finite, p)), 2) if finite.size else None

    return {
        "flights": len(scores),
        "waypoints": sum(s.waypoints for s in scores),
        "waypoints_found": sum(s.found for s in scores),
        "waypoints_matched_10m_3m": sum(s.matched for s in scores),
        "flights_all_waypoints_found": round(sum(s.all_found for s in scores) / n, 4),
        "holds": sum(s.holds for s in scores),
        "holds_found": sum(s.holds_found for s in scores),
        "flights_count_within_bounds": round(sum(s.count_ok for s in scores) / n, 4),
        "unlabelled_extras": sum(s.unlabelled_extras for s in scores),
        "flights_meeting_target": round(sum(s.meets_target for s in scores) / n, 4),
        "beyond_track_m": {
            "median": q(0.5),
            "p95": q(0.95),
            "max": q(1.0),
            "none_within_2m_vertically": int((~np.isfinite(beyond)).sum()),
        },
    }
