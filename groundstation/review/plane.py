"""The planar frame's recordings: a learning run (``gcs learn --rrd``: demonstration, subgoals, the sampler's
trace) and a flight (``gcs fly --rrd``, ``gcs review TLOG``: a telemetry log, and optionally the learning run
behind it), in the top view of the vertical plane (:mod:`groundstation.review.rerun_log`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from groundstation.flight.log import FlightLog, flightlog_from_tlog
from groundstation.frames import PLANAR
from groundstation.ingest.errors import DemoFormatError
from groundstation.mission.items import Mission, PlanarItem, mission_to_planar
from groundstation.review.events import one_per_happening
from groundstation.review.layout import Range, flight_blueprint, learn_blueprint
from groundstation.review.rerun_log import (
    Clock,
    atomic_recording,
    log_demonstration,
    log_events,
    log_flight_path,
    log_learning_trace,
    log_mission,
    log_subgoals,
    log_telemetry,
    log_top_view_frame,
)
from groundstation.review.retime import anchors, flight_visit_times, on_branch_of, retime, visit_times
from groundstation.review.topview import (
    LEGEND_DEMONSTRATION,
    LEGEND_FLIGHT,
    LEGEND_MISSION,
    LEGEND_SUBGOALS,
    plan_top_view,
)

if TYPE_CHECKING:
    from groundstation.learning.pipeline import LearnResult


def planar_items(mission: Mission | None, flight: FlightLog) -> list[PlanarItem]:
    """The mission's positional items in the plane, or none (no mission, or no usable home for it)."""
    if mission is None:
        return []
    try:
        return mission_to_planar(mission, flight.home)
    except ValueError:
        return []  # a mission without a usable home: shown as telemetry only


def demo_on_flight_time(learned, items: list[PlanarItem], flight: FlightLog) -> Clock | None:
    """The demonstration's samples on ``vehicle_time``, re-timed to the flight's subgoal arrivals (None
    when no subgoal visit is known on both clocks)."""
    subgoals, sequence = learned.subgoals, learned.sequence
    targets = np.array([[subgoals[k].east_m, subgoals[k].up_m] for k in sequence]).reshape(-1, 2)
    demo_visits = visit_times(learned.demo.t_s, learned.demo.pose[:, :2], targets)
    flight_visits = flight_visit_times(sequence, items, subgoals, flight.reached)
    d, f = anchors(demo_visits, flight_visits)
    if d.size == 0:
        return None
    return Clock({"vehicle_time": retime(learned.demo.t_s, d, f)})


def demo_roll_on_flight_branch(learned, on_flight: Clock, flight: FlightLog) -> np.ndarray | None:
    """The demonstration's roll (degrees) on the turn of the flight's unwrapped roll at the same re-timed
    instant, so the two compare (None without attitude telemetry)."""
    att = flight.attitude
    if att.shape[0] == 0:
        return None
    flight_deg = np.interp(on_flight.times["vehicle_time"], att[:, 0], np.degrees(np.unwrap(att[:, 2])))
    return on_branch_of(np.degrees(np.unwrap(learned.demo.pose[:, 2])), flight_deg)


def padded(values: list[np.ndarray], pad: float, floor: float | None = None) -> Range | None:
    """Range of all ``values`` widened by ``pad`` each side (and down to ``floor`` at least), or None."""
    v = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1) for a in values])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    lo = v.min() - pad if floor is None else min(floor, v.min()) - pad
    return float(lo), float(v.max() + pad)


def plot_ranges(flight: FlightLog, demo_alt_m: np.ndarray, demo_roll_deg: np.ndarray) -> dict[str, Range]:
    """Y ranges that hold every series of each plot with a margin (speed symmetric about zero)."""
    pos, att, mc = flight.position, flight.attitude, flight.mission_current
    out: dict[str, Range | None] = {
        "altitude": padded([pos[:, 3], demo_alt_m], 0.2, floor=0.0),
        "roll": padded([np.degrees(np.unwrap(att[:, 2])), demo_roll_deg], 15.0),
        "mission_item": padded([mc[:, 2]], 0.5, floor=0.0),
    }
    if pos.shape[0]:
        top = 1.15 * float(max(np.abs(pos[:, 4:6]).max(), 0.1))
        out["speed"] = (-top, top)
    return {k: v for k, v in out.items() if v is not None}


def write_flight_recording(rrd: str | Path, flight: FlightLog, mission: Mission | None, learned=None) -> None:
    """Demonstration, subgoals, mission, flown path, telemetry and events in one recording."""
    name = f"flight {Path(learned.demo.source).name}" if learned is not None else "flight review"
    items = planar_items(mission, flight)
    subgoals = learned.subgoals if learned is not None else ()
    legend = ([LEGEND_DEMONSTRATION, LEGEND_SUBGOALS] if learned is not None else []) + [LEGEND_MISSION, LEGEND_FLIGHT]
    drawn = [flight.position[:, 2:4], np.array([[i.y_m, i.z_m] for i in items]).reshape(-1, 2)]
    if learned is not None:
        drawn.append(learned.demo.pose[:, :2])
    plan = plan_top_view(drawn, subgoals, items, legend)
    on_flight = demo_on_flight_time(learned, items, flight) if learned is not None else None
    roll = demo_roll_on_flight_branch(learned, on_flight, flight) if on_flight is not None else None
    demo_pose = learned.demo.pose if learned is not None else np.zeros((0, 3))
    ranges = plot_ranges(flight, demo_pose[:, 1], np.degrees(np.unwrap(demo_pose[:, 2])) if roll is None else roll)
    with atomic_recording(rrd, flight_blueprint(plan.bounds, ranges), name) as rec:
        log_top_view_frame(rec, plan)
        if learned is not None:
            log_demonstration(
                rec,
                learned.demo.t_s,
                learned.demo.pose,
                learned.observation_subgoal,
                learned.posterior.labels,
                on_flight_time=on_flight,
                roll_deg=roll,
            )
            log_subgoals(rec, subgoals)
        log_mission(rec, items, subgoals)
        log_flight_path(rec, flight)
        log_telemetry(rec, flight)
        log_events(rec, one_per_happening(flight.events))


def review_tlog(tlog: str | Path, rrd: str | Path, demo_path: str | Path | None = None) -> dict:
    """Write the review recording of a tlog; returns a summary of what was found. DemoFormatError when the file
    holds no MAVLink at all (an empty file, another format)."""
    flight = flightlog_from_tlog(str(tlog))
    if flight.messages == 0:
        raise DemoFormatError(tlog, None, "no MAVLink messages in this file: not a telemetry log")
    learned = None
    if demo_path is not None:
        from groundstation.learning.pipeline import LearnSettings, learn_file
        from groundstation.mission.provenance import ProvenanceError, settings_from_record

        try:  # re-learn as the flown mission was learned (its settings are noted in the tlog by gcs fly)
            settings = settings_from_record(flight.provenance) if flight.provenance else LearnSettings()
        except ProvenanceError:
            settings = LearnSettings()
        if settings.frame is not PLANAR:  # a planar flight's review shows a planar demonstration
            settings = LearnSettings()
        learned = learn_file(demo_path, settings)[0]
    write_flight_recording(rrd, flight, flight.mission, learned)
    return {
        "tlog": str(tlog),
        "rrd": str(rrd),
        "vehicle": None if flight.sysid is None else {"sysid": flight.sysid, "compid": flight.compid},
        "positions": int(flight.position.shape[0]),
        "attitudes": int(flight.attitude.shape[0]),
        "events": len(flight.events),
        "mission_items": 0 if flight.mission is None else len(flight.mission),
        "reached": sorted(flight.reached_seqs),
    }


def write_learn_recording(path: str | Path, result: LearnResult) -> None:
    """Write the recording of one learning run: the top view of demonstration and subgoals, the sampler's
    log posterior and partition count per sweep, and the demonstration's altitude and roll over time."""
    demo, subgoals = result.demo, result.subgoals
    plan = plan_top_view([demo.pose[:, :2]], subgoals, (), [LEGEND_DEMONSTRATION, LEGEND_SUBGOALS])
    with atomic_recording(path, learn_blueprint(plan.bounds), f"learn {Path(demo.source).name}") as rec:
        log_top_view_frame(rec, plan)
        log_demonstration(rec, demo.t_s, demo.pose, result.observation_subgoal, result.posterior.labels)
        log_subgoals(rec, subgoals)
        log_learning_trace(rec, result.posterior.trace_log_posterior, result.posterior.trace_partitions)
