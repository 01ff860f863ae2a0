"""How a flight compares with its mission and its demonstration (the paper's Fig. 4d, as numbers).

Per mission item: ``reached`` is the vehicle's own MISSION_ITEM_REACHED; the
closest approach is the smallest distance from the flown positions to the
item's position while that item was current (MISSION_CURRENT), or over the
whole flight if the log has no MISSION_CURRENT (a 3-D take-off: the height error
only, as ArduCopter climbs where it is). For NAV_ATTITUDE_TIME items, the
smallest roll error while current.

Per subgoal: the closest approach of the whole flight (metres); reached when
it is within the acceptance radius. For a subgoal that is not level the pose
must be matched at one instant: reached when, at some attitude sample, the
vehicle is within the acceptance radius (position interpolated) and within
``roll_tolerance_rad`` of the subgoal's roll; the report also gives the
smallest roll error while within the radius and the closest approach while
at the roll.

Path deviation (documented distance measure): for every flown position
between the first subgoal waypoint becoming current and the landing, the
distance to the nearest point of the demonstrated path (a polyline); reported
as mean, 95th percentile and maximum, and the same from the demonstration to
the flown path, so both "the flight strays" and "the flight skips part of the
demonstration" show.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from groundstation.flight.fly import FlightResult
from groundstation.flight.log import FlightLog
from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.learning.pipeline import LearnResult
from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import Mission, mission_to_planar
from vehicle_sim.protocol.angles import wrap_angle
from vehicle_sim.protocol.mission_item import (
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    command_name,
)


def point_to_polyline_m(points: np.ndarray, line: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Distance from each point ``(n, d)`` to the polyline through ``line`` ``(m, d)`` (d = 2 planar, 3 in 3-D)."""
    dim = np.asarray(line).shape[-1] if np.asarray(line).ndim == 2 else 2
    points = np.asarray(points, dtype=np.float64).reshape(-1, dim)
    line = np.asarray(line, dtype=np.float64).reshape(-1, dim)
    if line.shape[0] == 0:
        return np.full(points.shape[0], np.inf)
    if line.shape[0] == 1:
        return np.linalg.norm(points - line[0], axis=1)
    a, b = line[:-1], line[1:]
    ab = b - a
    ab2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    out = np.empty(points.shape[0])
    for start in range(0, points.shape[0], chunk):
        p = points[start : start + chunk, None, :]
        t = np.clip(np.sum((p - a) * ab, axis=2) / ab2, 0.0, 1.0)
        nearest = a + t[:, :, None] * ab
        out[start : start + chunk] = np.min(np.linalg.norm(p - nearest, axis=2), axis=1)
    return out


def _stats(d: np.ndarray) -> dict[str, float] | None:
    if d.size == 0:
        return None
    return {"mean_m": float(np.mean(d)), "p95_m": float(np.quantile(d, 0.95)), "max_m": float(np.max(d))}


def current_windows(flight: FlightLog) -> dict[int, list[tuple[float, float]]]:
    """For each mission seq, the vehicle-time intervals during which it was the current item."""
    mc = flight.mission_current
    out: dict[int, list[tuple[float, float]]] = {}
    if mc.shape[0] == 0:
        return out
    end_t = max(float(mc[-1, 0]), float(flight.position[-1, 0]) if flight.position.shape[0] else 0.0)
    seq = int(mc[0, 2])
    start = float(mc[0, 0])
    for t, s in zip(mc[1:, 0], mc[1:, 2], strict=True):
        if int(s) != seq:
            out.setdefault(seq, []).append((start, float(t)))
            seq, start = int(s), float(t)
    out.setdefault(seq, []).append((start, end_t))
    return out


def _mask(t: np.ndarray, windows: Sequence[tuple[float, float]]) -> np.ndarray:
    m = np.zeros(t.shape[0], dtype=bool)
    for a, b in windows:
        m |= (t >= a) & (t <= b)
    return m


@dataclass(frozen=True)
class ItemReport:
    """One mission item of the flight report."""

    seq: int
    command: str
    reached: bool
    closest_m: float | None
    y_m: float | None = None
    z_m: float | None = None
    roll_deg: float | None = None
    roll_error_deg: float | None = None
    north_m: float | None = None
    """3-D missions: the item's offset north of home (the planar ones lie on the east axis)."""

    def as_json(self) -> dict:
        """JSON form (None fields omitted)."""
        return {k: v for k, v in self.__dict__.items() if v is not None or k in ("reached", "closest_m")}


def item_reports(flight: FlightLog, mission: Mission, frame: Frame = PLANAR) -> list[ItemReport]:
    """Per-item reached flag and closest approach (see module docstring); in 3-D the items' north offsets too."""
    windows = current_windows(flight)
    pos = flight.position
    att = flight.attitude
    reached = flight.reached_seqs
    out: list[ItemReport] = []
    planar = {p.seq: p for p in mission_to_planar(mission)}
    three_d = frame is FRAME_3D
    north = flight_north_m(flight)
    for item in mission.items[1:]:
        win = windows.get(item.seq)
        if item.command == CMD_NAV_ATTITUDE_TIME:
            target = math.radians(item.param2)
            err = None
            if att.shape[0]:
                sel = _mask(att[:, 0], win) if win else np.ones(att.shape[0], dtype=bool)
                if sel.any():
                    err = float(np.degrees(np.min(np.abs(wrap_angle(att[sel, 2] - target)))))
            out.append(
                ItemReport(
                    item.seq,
                    command_name(item.command),
                    item.seq in reached,
                    None,
                    roll_deg=item.param2,
                    roll_error_deg=err,
                )
            )
            continue
        p = planar.get(item.seq)
        closest = None
        if p is not None and pos.shape[0]:
            sel = _mask(pos[:, 0], win) if win else np.ones(pos.shape[0], dtype=bool)
            if not sel.any():
                sel = np.ones(pos.shape[0], dtype=bool)
            z_target = 0.0 if item.command == CMD_NAV_LAND else p.z_m
            if three_d and item.command == CMD_NAV_TAKEOFF:  # ArduCopter climbs where it is: lat/lon are ignored
                d = np.abs(pos[sel, 3] - z_target)
            else:
                north_err = north[sel] - p.north_m
                d = np.sqrt(north_err**2 + (pos[sel, 2] - p.y_m) ** 2 + (pos[sel, 3] - z_target) ** 2)
            closest = float(np.min(d))
        out.append(
            ItemReport(
                item.seq,
                command_name(item.command),
                item.seq in reached,
                closest,
                y_m=p.y_m if p else None,
                z_m=p.z_m if p else None,
                north_m=p.north_m if p and three_d else None,
            )
        )
    return out


def subgoal_reports(
    flight: FlightLog,
    subgoals: Sequence[Subgoal],
    radius_m: float,
    roll_threshold_rad: float,
    sequence: Sequence[int] = (),
    roll_tolerance_rad: float = math.radians(15),
) -> list[dict]:
    """Per subgoal: its pose (the frame's names), ``in_mission`` (whether a visit made it a mission item: a
    subgoal never visited long enough is learned but not flown), the closest approach of the flight, roll error
    (if not level), reached."""
    flown = flown_neu_m(flight)
    att = flight.attitude
    visited = set(sequence)
    out = []
    for k, s in enumerate(subgoals):
        entry: dict = {"subgoal": k, **dict(zip(s.frame.pose_names, s.pose(), strict=True)), "in_mission": k in visited}
        if flown.shape[0] == 0:
            entry.update(closest_m=None, reached=False)
            out.append(entry)
            continue
        target = np.array([s.north_m, s.east_m, s.up_m])
        entry["closest_m"] = float(np.min(np.linalg.norm(flown - target, axis=1)))
        ok = entry["closest_m"] <= radius_m
        if abs(float(wrap_angle(s.roll_rad))) > roll_threshold_rad:
            # the pose must be matched at one instant: position (interpolated) and roll together
            entry["roll_error_deg"] = None
            entry["closest_at_roll_m"] = None
            ok = False
            if att.shape[0]:
                t_pos = flight.position[:, 0]
                at_att = np.column_stack([np.interp(att[:, 0], t_pos, flown[:, c]) for c in range(3)])
                d_att = np.linalg.norm(at_att - target, axis=1)
                err = np.abs(wrap_angle(att[:, 2] - s.roll_rad))
                near, level_ok = d_att <= radius_m, err <= roll_tolerance_rad
                if near.any():
                    entry["roll_error_deg"] = math.degrees(float(np.min(err[near])))
                if level_ok.any():
                    entry["closest_at_roll_m"] = float(np.min(d_att[level_ok]))
                ok = bool(np.any(near & level_ok))
        entry["reached"] = bool(ok)
        out.append(entry)
    return out


def flight_north_m(flight: FlightLog) -> np.ndarray:
    """North of each position row (zeros when the log has none, e.g. a log built before north was kept)."""
    if flight.north_m.shape[0] == flight.position.shape[0]:
        return flight.north_m
    return np.zeros(flight.position.shape[0])


def flown_neu_m(flight: FlightLog) -> np.ndarray:
    """``(n, 3)`` flown positions north, east, up of home."""
    return np.column_stack([flight_north_m(flight), flight.position[:, 2], flight.position[:, 3]])


def path_deviation(flight: FlightLog, demo_neu_m: np.ndarray, mission: Mission) -> dict:
    """Flown path vs demonstrated path ``(N, 3)`` metres north, east, up, both directions (module docstring)."""
    pos = flight.position
    if pos.shape[0] == 0:
        return {"flight_to_demo": None, "demo_to_flight": None}
    windows = current_windows(flight)
    planar = mission_to_planar(mission)
    waypoint_seqs = [p.seq for p in planar if p.command == CMD_NAV_WAYPOINT]
    land_seqs = [p.seq for p in planar if p.command == CMD_NAV_LAND]
    t = pos[:, 0]
    sel = np.ones(t.shape[0], dtype=bool)
    if waypoint_seqs and windows.get(waypoint_seqs[0]):
        sel &= t >= windows[waypoint_seqs[0]][0][0]
    if land_seqs and windows.get(land_seqs[-1]):
        sel &= t <= windows[land_seqs[-1]][0][0]
    flown = flown_neu_m(flight)[sel]
    return {
        "flight_to_demo": _stats(point_to_polyline_m(flown, demo_neu_m)),
        "demo_to_flight": _stats(point_to_polyline_m(demo_neu_m, flown)),
    }


@dataclass(frozen=True)
class FlightReport:
    """The ``gcs fly`` report: per-item results from the recorded log, timings, files, and for a learned mission
    the learning result, per-subgoal results and path deviation. :meth:`as_json` is the ``--json`` object."""

    result: FlightResult
    items: tuple[ItemReport, ...]
    timing_s: dict[str, float]
    files: dict[str, str]
    learn: dict | None = None
    subgoals: tuple[dict, ...] | None = None
    path_deviation: dict | None = None
    link: dict | None = None
    """Link facts: gaps, re-opened connections, the link timeout, signing counters."""

    @property
    def all_reached(self) -> bool:
        """Every item after home was reported reached; a last LOITER_UNLIM, which never completes (ArduPilot sends
        no MISSION_ITEM_REACHED for it), counts as reached when the flight completed there."""
        items = list(self.items)
        if items and self.result.completed and items[-1].command == command_name(CMD_NAV_LOITER_UNLIM):
            items = items[:-1]
        return all(r.reached for r in items)

    def as_json(self) -> dict:
        """The JSON object of ``gcs fly --json``."""
        r = self.result
        out: dict = {
            "completed": r.completed,
            "mission_items": len(r.mission),
            "upload_s": None if r.upload is None else r.upload.upload_s,
            "verified": None if r.upload is None else r.upload.verified,
            "flight_s": r.flight_s,
            "vehicle_flight_s": r.vehicle_flight_s,
            "waypoints": [item.as_json() for item in self.items],
            "all_reached": self.all_reached,
            "timing_s": dict(self.timing_s),
            "files": dict(self.files),
            "failure": r.failure,
            "events": list(r.events),
            "resumed": r.resumed,
            "interrupted": r.interrupted,
            "link": self.link or {},
        }
        if self.learn is not None:
            out["learn"] = self.learn
        if self.subgoals is not None:
            out["subgoals"] = list(self.subgoals)
        if self.path_deviation is not None:
            out["path_deviation"] = self.path_deviation
        return out


def flight_report(
    result: FlightResult,
    *,
    timing_s: dict[str, float],
    files: dict[str, str],
    frame: Frame = PLANAR,
    learned: LearnResult | None = None,
    radius_m: float = 0.15,
    roll_threshold_rad: float = math.radians(20.0),
    link: dict | None = None,
) -> FlightReport:
    """The report of a flight in ``frame`` whose recorded log is in ``result.log`` (``learned``: the learning
    result the mission came from, if any)."""
    flight = result.log if result.log is not None else FlightLog()
    learn = subgoals = deviation = None
    if learned is not None:
        learn = learned.as_json()
        subgoals = tuple(subgoal_reports(flight, learned.subgoals, radius_m, roll_threshold_rad, learned.sequence))
        deviation = path_deviation(flight, learned.frame.north_east_up(learned.demo.pose), result.mission)
    return FlightReport(
        result,
        tuple(item_reports(flight, result.mission, frame)),
        timing_s,
        files,
        learn,
        subgoals,
        deviation,
        link,
    )
