"""Rerun recordings of demonstrations, learned subgoals and flights (the one Rerun adapter).

All ``rerun`` calls live here so the next SDK migration touches one file.
Entities under ``/plane`` are drawn in a 2D view of the vertical plane. Rerun's
2D views have +y pointing down, so planar ``(y east, z up)`` is logged as
``(y, -z)``; :func:`plane_points` is that mapping and its own inverse.
Timelines: ``demo_time`` (seconds into the demonstration), ``sweep`` (Gibbs
sweep), and for flights ``vehicle_time`` (vehicle boot time) and ``gcs_time``.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from groundstation.learning.subgoals import Subgoal

APPLICATION_ID = "bnirl-gcs"
PALETTE = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [188, 189, 34],
        [23, 190, 207],
        [127, 127, 127],
    ],
    dtype=np.uint8,
)
UNEXPLAINED = np.array([190, 190, 190], dtype=np.uint8)


def plane_points(y_m: np.ndarray, z_m: np.ndarray) -> np.ndarray:
    """Planar ``(y, z)`` to Rerun 2D positions ``(y, -z)`` (up is up on screen)."""
    return np.column_stack([np.asarray(y_m, dtype=np.float64), -np.asarray(z_m, dtype=np.float64)])


def colors_for(labels: np.ndarray) -> np.ndarray:
    """One palette colour per label; -1 (unexplained) is grey."""
    labels = np.asarray(labels)
    out = PALETTE[np.mod(labels, PALETTE.shape[0])]
    out[labels < 0] = UNEXPLAINED
    return out


def thrust_axis(theta_rad: np.ndarray, length_m: float) -> np.ndarray:
    """Body thrust axis ``(sin theta, cos theta)`` scaled, in Rerun 2D coordinates."""
    theta = np.asarray(theta_rad, dtype=np.float64)
    return plane_points(length_m * np.sin(theta), length_m * np.cos(theta))


@contextlib.contextmanager
def atomic_recording(path: str | Path, blueprint: rrb.Blueprint, recording_name: str) -> Iterator[rr.RecordingStream]:
    """A recording written to a temporary file and renamed to ``path`` only when complete."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    rec = rr.RecordingStream(APPLICATION_ID, send_properties=False)
    try:
        rec.save(str(tmp), default_blueprint=blueprint)
        rec.send_recording_name(recording_name)
        yield rec
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            rec.disconnect()
            tmp.unlink()


def log_demonstration(
    rec: rr.RecordingStream,
    t_s: np.ndarray,
    pose: np.ndarray,
    observation_subgoal: np.ndarray,
    partition_labels: np.ndarray,
) -> None:
    """Demonstrated path, observations coloured by subgoal and by partition, and the pose over time."""
    pts = plane_points(pose[:, 0], pose[:, 1])
    rec.log("/plane/demo/path", rr.LineStrips2D([pts], colors=[[120, 120, 120]], radii=0.004), static=True)
    rec.log(
        "/plane/demo/observations",
        rr.Points2D(pts, colors=colors_for(observation_subgoal), radii=0.012, class_ids=observation_subgoal),
        static=True,
    )
    rec.log(
        "/plane/demo/partitions",
        rr.Points2D(pts, colors=colors_for(partition_labels), radii=0.012, class_ids=partition_labels),
        static=True,
    )
    axes = thrust_axis(pose[:, 2], 0.15)
    rec.send_columns(
        "/plane/demo/pose",
        indexes=[rr.TimeColumn("demo_time", duration=np.asarray(t_s, dtype=np.float64))],
        columns=rr.Arrows2D.columns(origins=pts, vectors=axes),
    )
    rec.send_columns(
        "/demo/roll_deg",
        indexes=[rr.TimeColumn("demo_time", duration=np.asarray(t_s, dtype=np.float64))],
        columns=rr.Scalars.columns(scalars=np.degrees(pose[:, 2])),
    )


def log_subgoals(rec: rr.RecordingStream, subgoals: Sequence[Subgoal], entity: str = "/plane/subgoals") -> None:
    """Learned subgoals as labelled points with their thrust axis (roll)."""
    if not subgoals:
        return
    y = np.array([s.y_m for s in subgoals])
    z = np.array([s.z_m for s in subgoals])
    theta = np.array([s.theta_rad for s in subgoals])
    pts = plane_points(y, z)
    labels = [
        f"g{k}: roll {math.degrees(s.theta_rad):.0f} deg, support {s.support:.0%}" for k, s in enumerate(subgoals)
    ]
    idx = np.arange(len(subgoals))
    rec.log(entity, rr.Points2D(pts, colors=colors_for(idx), radii=0.035, labels=labels), static=True)
    rec.log(f"{entity}/roll", rr.Arrows2D(origins=pts, vectors=thrust_axis(theta, 0.2), colors=colors_for(idx)),
            static=True)


def log_learning_trace(rec: rr.RecordingStream, trace_log_posterior: np.ndarray, trace_partitions: np.ndarray) -> None:
    """Sampler convergence: log posterior and number of partitions per sweep."""
    sweeps = np.arange(trace_log_posterior.shape[0])
    rec.send_columns(
        "/learn/log_posterior",
        indexes=[rr.TimeColumn("sweep", sequence=sweeps)],
        columns=rr.Scalars.columns(scalars=np.asarray(trace_log_posterior, dtype=np.float64)),
    )
    rec.send_columns(
        "/learn/partitions",
        indexes=[rr.TimeColumn("sweep", sequence=sweeps)],
        columns=rr.Scalars.columns(scalars=np.asarray(trace_partitions, dtype=np.float64)),
    )


def learn_blueprint() -> rrb.Blueprint:
    """Plane on top, roll and sampler convergence beneath."""
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Spatial2DView(origin="/plane", name="Demonstration and subgoals (y east, z up)"),
            rrb.Horizontal(
                rrb.TimeSeriesView(origin="/demo", name="Demonstrated roll"),
                rrb.TimeSeriesView(origin="/learn", name="Sampler convergence"),
            ),
            row_shares=[3, 1],
        ),
        collapse_panels=True,
    )


def write_learn_recording(path: str | Path, result) -> None:  # result: groundstation.learning.pipeline.LearnResult
    """Write a recording of one learning run (demonstration, partitions, subgoals, trace)."""
    with atomic_recording(path, learn_blueprint(), f"learn {Path(result.demo.source).name}") as rec:
        log_demonstration(
            rec,
            result.demo.t_s,
            result.demo.pose,
            result.result.observation_subgoal,
            result.posterior.labels,
        )
        log_subgoals(rec, result.result.subgoals)
        log_learning_trace(rec, result.posterior.trace_log_posterior, result.posterior.trace_partitions)


# ---------------------------------------------------------------- flights


def _time_columns(t_boot_s: np.ndarray, t_unix_s: np.ndarray) -> list[rr.TimeColumn]:
    return [rr.TimeColumn("vehicle_time", duration=t_boot_s), rr.TimeColumn("gcs_time", timestamp=t_unix_s)]


def log_mission(rec: rr.RecordingStream, waypoints: Sequence, entity: str = "/plane/mission") -> None:
    """Mission waypoints (``PlanarItem``-like: seq, y_m, z_m, roll_rad) as a numbered route."""
    if not waypoints:
        return
    pts = plane_points(np.array([w.y_m for w in waypoints]), np.array([w.z_m for w in waypoints]))
    labels = [f"#{w.seq}" + (f" roll {math.degrees(w.roll_rad):.0f} deg" if w.roll_rad is not None else "")
              for w in waypoints]
    rec.log(entity, rr.Points2D(pts, radii=0.03, colors=[[255, 255, 255]], labels=labels), static=True)
    rec.log(f"{entity}/route", rr.LineStrips2D([pts], radii=0.006, colors=[[200, 200, 200]]), static=True)


def log_flight(rec: rr.RecordingStream, flight) -> None:  # flight: groundstation.flight.log.FlightLog
    """Flown path, vehicle pose (body and thrust axis) and time series, on vehicle and GCS timelines."""
    pos = flight.position
    if pos.shape[0]:
        pts = plane_points(pos[:, 2], pos[:, 3])
        rec.log("/plane/flight/path", rr.LineStrips2D([pts], radii=0.006, colors=[[230, 60, 60]]), static=True)
        rec.send_columns("/plane/flight/position", indexes=_time_columns(pos[:, 0], pos[:, 1]),
                         columns=rr.Points2D.columns(positions=pts))
        rec.send_columns("/telemetry/altitude_m", indexes=_time_columns(pos[:, 0], pos[:, 1]),
                         columns=rr.Scalars.columns(scalars=pos[:, 3]))
        rec.send_columns("/telemetry/speed_m_s/horizontal", indexes=_time_columns(pos[:, 0], pos[:, 1]),
                         columns=rr.Scalars.columns(scalars=np.abs(pos[:, 4])))
        rec.send_columns("/telemetry/speed_m_s/vertical", indexes=_time_columns(pos[:, 0], pos[:, 1]),
                         columns=rr.Scalars.columns(scalars=pos[:, 5]))
    att = flight.attitude
    if att.shape[0]:
        rec.send_columns("/telemetry/roll_deg", indexes=_time_columns(att[:, 0], att[:, 1]),
                         columns=rr.Scalars.columns(scalars=np.degrees(att[:, 2])))
        if pos.shape[0]:
            # body pose at attitude rate: position interpolated to the attitude samples
            y = np.interp(att[:, 0], pos[:, 0], pos[:, 2])
            z = np.interp(att[:, 0], pos[:, 0], pos[:, 3])
            centre = plane_points(y, z)
            theta = att[:, 2]
            half = 0.25
            arm = plane_points(half * np.cos(theta), -half * np.sin(theta))
            strips = np.stack([centre - arm, centre + arm], axis=1)
            rec.send_columns("/plane/flight/body", indexes=_time_columns(att[:, 0], att[:, 1]),
                             columns=rr.LineStrips2D.columns(strips=list(strips)))
            rec.send_columns("/plane/flight/thrust_axis", indexes=_time_columns(att[:, 0], att[:, 1]),
                             columns=rr.Arrows2D.columns(origins=centre, vectors=thrust_axis(theta, 0.2)))
    mc = flight.mission_current
    if mc.shape[0]:
        rec.send_columns("/telemetry/mission_item", indexes=_time_columns(mc[:, 0], mc[:, 1]),
                         columns=rr.Scalars.columns(scalars=mc[:, 2]))
    for ev in flight.events:
        rec.set_time("vehicle_time", duration=ev.t_boot_s)
        rec.set_time("gcs_time", timestamp=ev.t_unix_s)
        level = rr.TextLogLevel.WARN if ev.level == "WARN" else rr.TextLogLevel.INFO
        rec.log("/events", rr.TextLog(ev.text, level=level))


def flight_blueprint() -> rrb.Blueprint:
    """The plane (demonstration, subgoals, mission, flight) on top; telemetry plots and events beneath."""
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Spatial2DView(origin="/plane", name="Demonstration vs flight (y east, z up)"),
            rrb.Horizontal(
                rrb.TimeSeriesView(origin="/telemetry/altitude_m", name="Altitude [m]"),
                rrb.TimeSeriesView(origin="/telemetry/speed_m_s", name="Speed [m/s]"),
                rrb.TimeSeriesView(origin="/telemetry/roll_deg", name="Roll [deg]"),
                rrb.TimeSeriesView(origin="/telemetry/mission_item", name="Mission item"),
            ),
            rrb.TextLogView(origin="/events", name="Events"),
            row_shares=[4, 2, 1],
        ),
        rrb.TimePanel(expanded=True),
        collapse_panels=True,
    )


def open_viewer(rrd: str | Path, web: bool = False) -> None:
    """Show a recording: the native viewer in its own process, or (``web``) serve the web viewer until Ctrl-C."""
    import subprocess
    import sys

    if web:
        subprocess.run([sys.executable, "-m", "rerun", "--serve-web", str(rrd)], check=False)
    else:
        subprocess.Popen([sys.executable, "-m", "rerun", str(rrd)], start_new_session=True)
