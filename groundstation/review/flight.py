"""Flight review: a telemetry log (and optionally the demonstration) as one Rerun recording."""

from __future__ import annotations

from pathlib import Path

from groundstation.flight.log import FlightLog, flightlog_from_tlog
from groundstation.mission.items import Mission, mission_to_planar
from groundstation.review.rerun_log import (
    atomic_recording,
    flight_blueprint,
    log_demonstration,
    log_flight,
    log_mission,
    log_subgoals,
)


def write_flight_recording(rrd: str | Path, flight: FlightLog, mission: Mission | None, learned=None) -> None:
    """Demonstration, observations by subgoal, subgoals, mission, flown path and telemetry in one recording."""
    name = f"flight {Path(learned.demo.source).name}" if learned is not None else "flight review"
    with atomic_recording(rrd, flight_blueprint(), name) as rec:
        if learned is not None:
            log_demonstration(rec, learned.demo.t_s, learned.demo.pose, learned.result.observation_subgoal,
                              learned.posterior.labels)
            log_subgoals(rec, learned.result.subgoals)
        if mission is not None:
            try:
                log_mission(rec, mission_to_planar(mission, flight.home))
            except ValueError:
                pass  # a mission without a usable home: shown as telemetry only
        log_flight(rec, flight)


def review_tlog(tlog: str | Path, rrd: str | Path, demo_path: str | Path | None = None) -> dict:
    """Write the review recording of a tlog; returns a summary of what was found."""
    flight = flightlog_from_tlog(str(tlog))
    learned = None
    if demo_path is not None:
        from groundstation.learning.pipeline import LearnSettings, learn_file
        from groundstation.mission.provenance import ProvenanceError, settings_from_record

        try:  # re-learn as the flown mission was learned (its settings are noted in the tlog by gcs fly)
            settings = settings_from_record(flight.provenance) if flight.provenance else LearnSettings()
        except ProvenanceError:
            settings = LearnSettings()
        learned = learn_file(demo_path, settings)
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
