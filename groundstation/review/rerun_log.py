"""Rerun recordings of demonstrations, learned subgoals and flights: the Rerun adapter.

The ``rerun`` logging calls live here (the layouts in :mod:`groundstation.review.layout`), so the next
SDK migration touches two files. What is drawn and why is in ``docs/review.md``.

Entities under ``/plane`` are the top view of the vertical plane (planar ``(y, z)`` drawn as
``(y, -z)``, see :mod:`groundstation.review.geometry`); ``/telemetry`` and ``/demo`` hold the plotted
series, ``/learn`` the sampler's trace, ``/events`` the event log. Timelines: ``demo_time`` (seconds into
the demonstration), ``sweep`` (Gibbs sweep), and for flights ``vehicle_time`` (vehicle boot time) and
``gcs_time``; in a flight recording the demonstration is also on ``vehicle_time``, re-timed to the
flight's subgoal arrivals (:mod:`groundstation.review.retime`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import ArrayLike

from groundstation.atomic_file import atomic_write_bytes, check_writable
from groundstation.flight.log import Event
from groundstation.learning.subgoals import Subgoal
from groundstation.review import style
from groundstation.review.geometry import (
    Extent,
    body_strips,
    plane_points,
    thrust_axis,
    tick_values,
)
from groundstation.review.labels import PlanarItemLike, PlaneLabel, item_details, subgoal_details
from groundstation.wire.tlog import plausible_unix_s
from vehicle_sim.protocol.angles import wrap_angle

if TYPE_CHECKING:
    from groundstation.flight.log import FlightLog
    from groundstation.review.topview import TopViewPlan

APPLICATION_ID = "bnirl-gcs"
BODY_RADIUS_M = 0.012
"""Line half-width of the vehicle drawings' arm (vehicle, subgoal poses, demonstration pose)."""
ROTOR_RADIUS_M = 0.022
"""Line half-width of the drawn rotors: the top side stands out, so an inverted pose reads at a glance."""
STRIP_RADII_M = np.array([BODY_RADIUS_M, ROTOR_RADIUS_M, ROTOR_RADIUS_M])
"""Half-widths of the three strips of one vehicle drawing (arm, left rotor, right rotor)."""
FLOWN_PATH_RADIUS_M = 0.014
"""Line half-width of the flown path: thicker than the demonstrated path and the mission route."""
LEVEL_DEG = 30.0
"""The vehicle is drawn at a reached mission item only where its roll was further than this from level."""
# draw orders, higher on top: paths beneath, then the demonstration's dots (visible on the flown path),
# the poses of subgoals, the vehicle, and the labels over everything
ORDER_REFERENCE, ORDER_DEMO, ORDER_MISSION, ORDER_PATH = 1.0, 2.0, 3.0, 4.0
ORDER_DOTS, ORDER_SUBGOAL, ORDER_VEHICLE, ORDER_LABEL = 5.0, 6.0, 7.0, 8.0


SEQUENCE_TIMELINES = frozenset({"sweep"})
TIMESTAMP_TIMELINES = frozenset({"gcs_time"})


@dataclass(frozen=True)
class Clock:
    """Times of rows per timeline: ``name -> values`` (a count on ``sweep``, a Unix time on ``gcs_time``,
    seconds elsewhere)."""

    times: dict[str, np.ndarray]

    def columns(self) -> list[rr.TimeColumn]:
        """The rerun time columns."""
        out = []
        for name, t in self.times.items():
            if name in SEQUENCE_TIMELINES:
                out.append(rr.TimeColumn(name, sequence=np.asarray(t, dtype=np.int64)))
            elif name in TIMESTAMP_TIMELINES:
                out.append(rr.TimeColumn(name, timestamp=t))
            else:
                out.append(rr.TimeColumn(name, duration=t))
        return out


def flight_clock(t_boot_s: np.ndarray, t_unix_s: np.ndarray) -> Clock:
    """Vehicle boot time and GCS wall-clock time of telemetry rows (the latter only where the log's record times
    are wall-clock times: :func:`groundstation.wire.tlog.plausible_unix_s`)."""
    t_unix = np.asarray(t_unix_s, dtype=np.float64)
    times = {"vehicle_time": np.asarray(t_boot_s, dtype=np.float64)}
    if t_unix.size and all(plausible_unix_s(t) for t in (float(t_unix.min()), float(t_unix.max()))):
        times["gcs_time"] = t_unix
    return Clock(times)


FLUSH_TIMEOUT_S = 20.0
"""Longest wait for the SDK to encode what was logged (its own default waits forever)."""


def flush(rec: rr.RecordingStream) -> None:
    """Hand what was logged so far to the recording's sink, in logging order (RuntimeError if not in time)."""
    rec.flush(timeout_sec=FLUSH_TIMEOUT_S)


@contextlib.contextmanager
def atomic_recording(path: str | Path, blueprint: rrb.Blueprint, recording_name: str) -> Iterator[rr.RecordingStream]:
    """A recording encoded in memory and written to ``path`` whole (:func:`~groundstation.atomic_file.
    atomic_write_bytes`) once everything is logged; an output that cannot be written is an
    :class:`~groundstation.atomic_file.OutputError` naming it, checked before anything is drawn.

    The bytes go through our own file write, not the SDK's file sink: when that sink's writer dies (a disk that
    fills, a size limit) the SDK logs the error and then waits for it forever on disconnect (rerun-sdk 0.41).
    """
    path = Path(path)
    check_writable(path)
    rec = rr.RecordingStream(APPLICATION_ID, send_properties=False)
    stream = rr.binary_stream(recording=rec)
    try:
        rec.send_blueprint(blueprint, make_active=True, make_default=True)
        rec.send_recording_name(recording_name)
        yield rec
        data = stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT_S) or b""
    finally:
        rec.disconnect()
    atomic_write_bytes(path, data)


# ---------------------------------------------------------------- series


def log_series(
    rec: rr.RecordingStream,
    entity: str,
    clock: Clock,
    values: np.ndarray,
    name: str,
    rgb: style.RGB,
    *,
    step: bool = False,
    width_px: float = 2.0,
) -> None:
    """One named, coloured plot series (``step``: held until the next value, as a mission item is)."""
    mode = rr.components.InterpolationMode.StepAfter if step else None
    # a step series is not averaged when zoomed out: an item number between two items means nothing
    aggregation = rr.components.AggregationPolicy.Off if step else None
    rec.log(
        entity,
        rr.SeriesLines(
            names=[name], colors=[rgb], widths=[width_px], interpolation_mode=mode, aggregation_policy=aggregation
        ),
        static=True,
    )
    flush(rec)  # style first in the file, the data after it (readers that keep one chunk per entity get the data)
    rec.send_columns(
        entity, indexes=clock.columns(), columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64))
    )


def log_points_series(
    rec: rr.RecordingStream, entity: str, clock: Clock, values: np.ndarray, name: str, rgb: style.RGB
) -> None:
    """A named series of markers (events with a value, e.g. the mission items reached)."""
    rec.log(entity, rr.SeriesPoints(names=[name], colors=[rgb], markers=["Diamond"], marker_sizes=[5.0]), static=True)
    flush(rec)  # as in log_series
    rec.send_columns(
        entity, indexes=clock.columns(), columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64))
    )


# ---------------------------------------------------------------- top view


def log_body(
    rec: rr.RecordingStream,
    entity: str,
    clock: Clock,
    pose: np.ndarray,
    rgb: style.RGB,
    draw_order: float = ORDER_VEHICLE,
) -> None:
    """The vehicle drawing (arm, rotors on top, thrust arrow) of a pose (n, 3: y, z, theta) per row."""
    strips = body_strips(pose[:, 0], pose[:, 1], pose[:, 2])
    n = strips.shape[0]
    rec.log(entity, rr.LineStrips2D.from_fields(colors=[rgb], draw_order=draw_order), static=True)
    flush(rec)  # as in log_series
    rec.send_columns(
        entity,
        indexes=clock.columns(),
        columns=rr.LineStrips2D.columns(
            strips=list(strips.reshape(n * 3, 4, 2)), radii=np.tile(STRIP_RADII_M, n)
        ).partition([3] * n),
    )
    rec.log(
        f"{entity}/thrust",
        rr.Arrows2D.from_fields(colors=[rgb], radii=[BODY_RADIUS_M * 0.8], draw_order=draw_order),
        static=True,
    )
    flush(rec)  # as in log_series
    rec.send_columns(
        f"{entity}/thrust",
        indexes=clock.columns(),
        columns=rr.Arrows2D.columns(origins=plane_points(pose[:, 0], pose[:, 1]), vectors=thrust_axis(pose[:, 2])),
    )


def log_static_bodies(rec: rr.RecordingStream, entity: str, pose: np.ndarray, rgba: ArrayLike) -> None:
    """Vehicle drawings of several poses at once (subgoal poses, snapshots), one colour per pose."""
    if pose.shape[0] == 0:
        return
    strips = body_strips(pose[:, 0], pose[:, 1], pose[:, 2])
    colors = np.repeat(np.asarray(rgba, dtype=np.uint8).reshape(pose.shape[0], -1), 3, axis=0)
    rec.log(
        entity,
        rr.LineStrips2D(
            list(strips.reshape(-1, 4, 2)),
            colors=colors,
            radii=np.tile(STRIP_RADII_M, pose.shape[0]),
            draw_order=ORDER_SUBGOAL,
        ),
        static=True,
    )
    rec.log(
        f"{entity}/thrust",
        rr.Arrows2D(
            origins=plane_points(pose[:, 0], pose[:, 1]),
            vectors=thrust_axis(pose[:, 2]),
            colors=colors[::3],
            radii=BODY_RADIUS_M * 0.8,
            draw_order=ORDER_SUBGOAL,
        ),
        static=True,
    )


def log_reference(rec: rr.RecordingStream, extent: Extent, step_m: float = 1.0) -> None:
    """Ground line at z = 0 with metre ticks, and a height axis with metre ticks, labelled."""
    y0, y1 = extent.y_min_m - 0.5, extent.y_max_m + 0.5
    z1 = extent.z_max_m + 0.4
    rec.log(
        "/plane/reference/ground",
        rr.LineStrips2D(
            [plane_points([y0, y1], [0.0, 0.0])], colors=[style.REFERENCE], radii=0.01, draw_order=ORDER_REFERENCE
        ),
        static=True,
    )
    ys = tick_values(y0, y1, step_m)
    zs = tick_values(step_m, z1, step_m)
    ticks = [plane_points([y, y], [0.0, -0.06]) for y in ys] + [plane_points([y0, y0 + 0.06], [z, z]) for z in zs]
    rec.log(
        "/plane/reference/axes",
        rr.LineStrips2D(
            [plane_points([y0, y0], [0.0, z1])] + ticks,
            colors=[style.REFERENCE],
            radii=0.006,
            draw_order=ORDER_REFERENCE,
        ),
        static=True,
    )
    positions = np.vstack([plane_points(ys, np.full(ys.shape, -0.1)), plane_points(np.full(zs.shape, y0 - 0.15), zs)])
    texts = [f"y {y + 0.0:g} m" for y in np.round(ys, 6)] + [f"z {z:g} m" for z in zs]  # + 0.0: no "-0"
    rec.log(
        "/plane/reference/ticks",
        rr.Points2D(
            positions, radii=0.001, colors=[style.REFERENCE], labels=texts, show_labels=True, draw_order=ORDER_REFERENCE
        ),
        static=True,
    )


def log_labels(rec: rr.RecordingStream, labels: Sequence[PlaneLabel], anchors_yz: np.ndarray) -> None:
    """The short labels, each in the colour of what it names, at anchors clear of the drawings."""
    if not labels:
        return
    colors = [
        style.SUBGOAL_PALETTE[lb.subgoal % len(style.SUBGOAL_PALETTE)] if lb.subgoal is not None else style.MISSION
        for lb in labels
    ]
    rec.log(
        "/plane/labels",
        rr.Points2D(
            plane_points(anchors_yz[:, 0], anchors_yz[:, 1]),
            radii=0.001,
            colors=colors,
            labels=[lb.text for lb in labels],
            show_labels=True,
            draw_order=ORDER_LABEL,
        ),
        static=True,
    )


def log_legend(
    rec: rr.RecordingStream,
    entries: Sequence[tuple[str, style.RGB]],
    top_left_yz: tuple[float, float],
    row_m: float = 0.32,
) -> None:
    """A legend drawn in the view: a stroke of each colour with what it means beneath it."""
    y0, z0 = top_left_yz
    strips = [plane_points([y0, y0 + 0.4], [z0 - k * row_m] * 2) for k in range(len(entries))]
    rec.log(
        "/plane/legend",
        rr.LineStrips2D(strips, colors=[rgb for _, rgb in entries], radii=0.02, draw_order=ORDER_LABEL),
        static=True,
    )
    anchors = plane_points(np.full(len(entries), y0 + 0.2), z0 - np.arange(len(entries)) * row_m - 0.04)
    rec.log(
        "/plane/legend/text",
        rr.Points2D(
            anchors,
            radii=0.001,
            colors=[rgb for _, rgb in entries],
            labels=[text for text, _ in entries],
            show_labels=True,
            draw_order=ORDER_LABEL,
        ),
        static=True,
    )


# ---------------------------------------------------------------- demonstration and learning


def log_demonstration(
    rec: rr.RecordingStream,
    t_s: np.ndarray,
    pose: np.ndarray,
    observation_subgoal: np.ndarray,
    partition_labels: np.ndarray,
    on_flight_time: Clock | None = None,
    roll_deg: np.ndarray | None = None,
) -> None:
    """Demonstrated path, observations coloured by subgoal and by partition, the demonstrator's pose over
    time, and its altitude and roll as series (``roll_deg``, default the roll unwrapped); also on the
    flight's clock when given."""
    pts = plane_points(pose[:, 0], pose[:, 1])
    rec.log(
        "/plane/demo/path",
        rr.LineStrips2D([pts], colors=[style.DEMONSTRATION], radii=0.006, draw_order=ORDER_DEMO),
        static=True,
    )
    for entity, labels in (("observations", observation_subgoal), ("partitions", partition_labels)):
        rec.log(
            f"/plane/demo/{entity}",
            rr.Points2D(pts, colors=style.subgoal_colors(labels), radii=0.014, class_ids=labels, draw_order=ORDER_DOTS),
            static=True,
        )
    clock = Clock({"demo_time": np.asarray(t_s, dtype=np.float64)})
    if on_flight_time is not None:
        clock = Clock(clock.times | on_flight_time.times)
    log_body(rec, "/plane/demo/pose", clock, pose, style.DEMONSTRATION, draw_order=ORDER_DEMO)
    log_series(rec, "/demo/altitude_m", clock, pose[:, 1], "demonstration", style.DEMONSTRATION)
    roll = np.degrees(np.unwrap(pose[:, 2])) if roll_deg is None else roll_deg
    log_series(rec, "/demo/roll_deg", clock, roll, "demonstration", style.DEMONSTRATION)


def log_subgoals(rec: rr.RecordingStream, subgoals: Sequence[Subgoal], entity: str = "/plane/subgoals") -> None:
    """Learned subgoals: a dot each (its detail as hover text) and the vehicle drawn in the subgoal's pose."""
    if not subgoals:
        return
    pose = np.array([[s.east_m, s.up_m, s.roll_rad] for s in subgoals])
    colors = style.subgoal_colors(np.arange(len(subgoals)))
    rec.log(
        entity,
        rr.Points2D(
            plane_points(pose[:, 0], pose[:, 1]),
            colors=colors,
            radii=0.04,
            labels=subgoal_details(subgoals),
            show_labels=False,
            draw_order=ORDER_SUBGOAL,
        ),
        static=True,
    )
    log_static_bodies(rec, f"{entity}/pose", pose, colors)


def log_learning_trace(rec: rr.RecordingStream, trace_log_posterior: np.ndarray, trace_partitions: np.ndarray) -> None:
    """Sampler convergence on the ``sweep`` timeline: log posterior and the number of partitions (steps),
    each its own series (their scales differ by orders of magnitude)."""
    clock = Clock({"sweep": np.arange(np.asarray(trace_log_posterior).shape[0])})
    log_series(rec, "/learn/log_posterior", clock, trace_log_posterior, "log posterior", style.EAST_SPEED)
    log_series(rec, "/learn/partitions", clock, trace_partitions, "partitions", style.CLIMB_RATE, step=True)


# ---------------------------------------------------------------- flights


def log_mission(
    rec: rr.RecordingStream,
    items: Sequence[PlanarItemLike],
    subgoals: Sequence[Subgoal] = (),
    entity: str = "/plane/mission",
) -> None:
    """Mission items as violet squares (their detail as hover text) joined by the route in flying order."""
    if not items:
        return
    pts = plane_points(np.array([i.y_m for i in items]), np.array([i.z_m for i in items]))
    rec.log(
        entity,
        rr.Boxes2D(
            centers=pts,
            half_sizes=[[0.07, 0.07]] * len(items),
            colors=[style.MISSION],
            radii=0.008,
            labels=item_details(items, subgoals),
            show_labels=False,
            draw_order=ORDER_MISSION,
        ),
        static=True,
    )
    rec.log(
        f"{entity}/route",
        rr.LineStrips2D([pts], radii=0.008, colors=[style.MISSION], draw_order=ORDER_MISSION),
        static=True,
    )


def pose_at(flight: FlightLog, t_boot_s: np.ndarray) -> np.ndarray:
    """(n, 3) planar pose at vehicle times: position interpolated, roll of the nearest attitude sample."""
    pos, att = flight.position, flight.attitude
    t = np.asarray(t_boot_s, dtype=np.float64)
    nearest = np.clip(np.searchsorted(att[:, 0], t), 0, att.shape[0] - 1)
    return np.column_stack([np.interp(t, pos[:, 0], pos[:, 2]), np.interp(t, pos[:, 0], pos[:, 3]), att[nearest, 2]])


def log_flight_path(rec: rr.RecordingStream, flight: FlightLog) -> None:
    """Flown path (thick), the vehicle drawn over time, and drawn faintly at each reached mission item
    where it was not level (a flip's inverted hold stays visible after the flight)."""
    pos, att = flight.position, flight.attitude
    if pos.shape[0] == 0:
        return
    pts = plane_points(pos[:, 2], pos[:, 3])
    rec.log(
        "/plane/flight/path",
        rr.LineStrips2D([pts], radii=FLOWN_PATH_RADIUS_M, colors=[style.FLIGHT], draw_order=ORDER_PATH),
        static=True,
    )
    rec.send_columns(
        "/plane/flight/position",
        indexes=flight_clock(pos[:, 0], pos[:, 1]).columns(),
        columns=rr.Points2D.columns(positions=pts),
    )
    if att.shape[0] == 0:
        return
    log_body(rec, "/plane/flight/body", flight_clock(att[:, 0], att[:, 1]), pose_at(flight, att[:, 0]), style.FLIGHT)
    if flight.reached:
        snapshots = pose_at(flight, np.array([t for t, _, _ in flight.reached]))
        tilted = snapshots[np.abs(np.degrees(wrap_angle(snapshots[:, 2]))) > LEVEL_DEG]
        log_static_bodies(
            rec,
            "/plane/flight/at_items",
            tilted,
            [style.with_alpha(style.FLIGHT, style.SNAPSHOT_ALPHA)] * tilted.shape[0],
        )


def log_telemetry(rec: rr.RecordingStream, flight: FlightLog) -> None:
    """Altitude, signed east speed, climb rate, unwrapped roll and the mission item (steps) as series."""
    pos, att = flight.position, flight.attitude
    if pos.shape[0]:
        clock = flight_clock(pos[:, 0], pos[:, 1])
        log_series(rec, "/telemetry/altitude_m", clock, pos[:, 3], "flight", style.FLIGHT)
        log_series(rec, "/telemetry/speed_m_s/east", clock, pos[:, 4], "east speed", style.EAST_SPEED)
        log_series(rec, "/telemetry/speed_m_s/climb", clock, pos[:, 5], "climb rate", style.CLIMB_RATE)
    if att.shape[0]:
        log_series(
            rec,
            "/telemetry/roll_deg",
            flight_clock(att[:, 0], att[:, 1]),
            np.degrees(np.unwrap(att[:, 2])),
            "flight",
            style.FLIGHT,
        )
    log_mission_progress(rec, flight)


def log_mission_progress(rec: rr.RecordingStream, flight: FlightLog) -> None:
    """The mission item being flown (steps) and the items the vehicle reported reached (markers)."""
    mc = flight.mission_current
    if mc.shape[0]:
        log_series(
            rec,
            "/telemetry/mission_item",
            flight_clock(mc[:, 0], mc[:, 1]),
            mc[:, 2],
            "current item",
            style.MISSION,
            step=True,
        )
    if flight.reached:
        reached = np.array(flight.reached, dtype=np.float64)
        log_points_series(
            rec,
            "/telemetry/reached_item",
            flight_clock(reached[:, 0], reached[:, 1]),
            reached[:, 2],
            "reached",
            style.FLIGHT,
        )


def log_events(rec: rr.RecordingStream, events: Sequence[Event]) -> None:
    """The event log, one row per event, on the vehicle and GCS timelines."""
    for ev in events:
        rec.set_time("vehicle_time", duration=ev.t_boot_s)
        if plausible_unix_s(ev.t_unix_s):
            rec.set_time("gcs_time", timestamp=ev.t_unix_s)
        level = rr.TextLogLevel.WARN if ev.level == "WARN" else rr.TextLogLevel.INFO
        rec.log("/events", rr.TextLog(ev.text, level=level))


def open_viewer(rrd: str | Path, web: bool = False) -> None:
    """Show a recording: the native viewer in its own process, or (``web``) serve the web viewer until Ctrl-C."""
    import subprocess
    import sys

    if web:
        subprocess.run([sys.executable, "-m", "rerun", "--serve-web", str(rrd)], check=False)
    else:
        subprocess.Popen([sys.executable, "-m", "rerun", str(rrd)], start_new_session=True)


def log_top_view_frame(rec: rr.RecordingStream, plan: TopViewPlan) -> None:
    """What every top view has around its drawings: ground line and scale, short labels, legend."""
    log_reference(rec, plan.extent)
    log_labels(rec, plan.labels, plan.anchors_yz)
    log_legend(rec, plan.legend, plan.legend_top_left_yz)
