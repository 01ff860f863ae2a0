"""The box evaluation flights (:mod:`groundstation.testing.box_flights`) learned and scored as a pilot reads them
(:mod:`groundstation.testing.score3d`): for the benchmark and the tests.

* :func:`score_case` writes a case's two logs (onboard DataFlash, 1-2 Hz telemetry), learns each flight of each
  log with the 3-D defaults, and scores it against the waypoints reached during that flight, its holds of 5 s or
  more and the log's own track (read back from the log at the rate it was logged);
* :func:`score_joint_case` writes a case flown twice in one log, learns the two flights together
  (:func:`~groundstation.learning.joint.learn_joint`) and scores the one set of subgoals against each flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groundstation.frames import FRAME_3D
from groundstation.ingest.flights import load_flights, read_flight_log
from groundstation.learning.joint import learn_joint
from groundstation.learning.pipeline import LearnResult, LearnSettings, learn_demonstration
from groundstation.testing import box_flights as bf
from groundstation.testing.score3d import FlightScore, FlightTruth, flight_truth, score_flight

LOGS = ("onboard", "telemetry")


@dataclass(frozen=True)
class LogScore:
    """The scores of one log's flights."""

    log: str
    """``onboard`` or ``telemetry``."""
    path: Path
    scores: tuple[FlightScore, ...]


def log_truths(rows, path: Path) -> list[FlightTruth]:
    """The truth of each flight of a written log, against the log's own track (its rate, its noise)."""
    log = read_flight_log(path)
    truths = []
    for raw in log.flights:
        track = FRAME_3D.north_east_up(raw.track.pose)
        truths.append(flight_truth(rows, raw.index, raw.track.t_s, track))
    return truths


def result_score(result: LearnResult, truth: FlightTruth) -> FlightScore:
    """A learning run's subgoals scored against one flight's truth."""
    sg = np.array([[s.north_m, s.east_m, s.up_m] for s in result.subgoals]).reshape(-1, 3)
    return score_flight(sg, [s.kind or "" for s in result.subgoals], truth)


def score_case(case: bf.BoxCase, directory: Path, settings: LearnSettings | None = None) -> list[LogScore]:
    """Each log of a case learned flight by flight and scored (module docstring)."""
    settings = settings or LearnSettings.for_frame(FRAME_3D)
    rows = bf.simulate_case(case)
    paths = bf.write_case(case, directory, rows)
    out = []
    for log in LOGS:
        truths = log_truths(rows, paths[log])
        demos = load_flights(paths[log], FRAME_3D, settings.ingest())
        if len(demos) != len(truths):
            raise RuntimeError(f"{paths[log]}: {len(demos)} flights learned, {len(truths)} in the log")
        scores = tuple(result_score(learn_demonstration(d, settings), t) for d, t in zip(demos, truths, strict=True))
        out.append(LogScore(log, paths[log], scores))
    return out


def score_joint_case(case: bf.BoxCase, directory: Path, settings: LearnSettings | None = None) -> list[LogScore]:
    """Each log of a case flown several times learned as one route, the one set of subgoals scored against each
    flight (module docstring)."""
    settings = settings or LearnSettings.for_frame(FRAME_3D)
    rows = bf.simulate_case(case)
    paths = bf.write_case(case, directory, rows)
    out = []
    for log in LOGS:
        truths = log_truths(rows, paths[log])
        joint = learn_joint(load_flights(paths[log], FRAME_3D, settings.ingest()), settings)
        out.append(LogScore(log, paths[log], tuple(result_score(joint.result, t) for t in truths)))
    return out
