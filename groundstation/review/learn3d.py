"""3-D review recordings: a learned 3-D flight (``gcs learn ... --rrd``) and a 3-D flight log with its flights
learned (``gcs review LOG --rrd``), drawn by :mod:`groundstation.review.rerun3d`, laid out by
:mod:`groundstation.review.layout`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from groundstation.review.layout import flight3d_blueprint, learn3d_blueprint
from groundstation.review.rerun3d import home_offset_m, log_flight_3d, log_flight_origin, log_world_frame
from groundstation.review.rerun_log import Clock, atomic_recording, log_learning_trace


def flight_entity(result) -> str:
    """``flight{k}``: the entity of a learned flight (a 3-D ``LearnResult``), numbered as in its log."""
    return f"flight{result.demo.flight or 1}"


def write_learn3d_recording(path: str | Path, result) -> None:  # result: a 3-D LearnResult
    """One learned 3-D flight: the 3-D view, the sampler's trace per sweep, the height on ``demo_time``."""
    entity = flight_entity(result)
    name = f"learn {Path(result.demo.source).name} flight {result.demo.flight or 1}"
    with atomic_recording(path, learn3d_blueprint([f"/{entity}/altitude_m"]), name) as rec:
        log_world_frame(rec, result.demo.home)
        log_flight_3d(rec, entity, result, Clock({"demo_time": np.asarray(result.demo.t_s, dtype=np.float64)}))
        log_learning_trace(rec, result.posterior.trace_log_posterior, result.posterior.trace_partitions)


def write_review3d_recording(path: str | Path, results: Sequence, source: str) -> dict:
    """Every learned flight of a 3-D log on the autopilot's clock (``vehicle_time``) and its own
    (``demo_time``); returns the summary ``gcs review --json`` prints."""
    entities = [flight_entity(r) for r in results]
    several = len(results) > 1
    with atomic_recording(
        path, flight3d_blueprint([f"/{e}/altitude_m" for e in entities]), f"review {Path(source).name}"
    ) as rec:
        world_home = results[0].demo.home if results else None
        log_world_frame(rec, world_home)
        for entity, r in zip(entities, results, strict=True):
            log_flight_origin(rec, entity, home_offset_m(r.demo.home, world_home))  # each flight about its home
            t = np.asarray(r.demo.t_s, dtype=np.float64)
            clock = Clock({"vehicle_time": r.demo.t0_s + t, "demo_time": t})
            log_flight_3d(rec, entity, r, clock, prefix=f"{r.demo.flight}:" if several else "")
    return {"frame": "3d", "file": source, "flights": [r.as_json() for r in results], "rrd": str(path)}
