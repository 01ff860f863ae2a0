"""The 3-D frame's recordings, drawn by :mod:`groundstation.review.rerun3d`: a learned flight (``gcs learn --rrd``),
a log's flights learned (``gcs review LOG --rrd``), and a flight (``gcs fly --rrd`` of a 3-D demonstration or
mission): demonstration, learned subgoals, mission, flown path and telemetry.

In the flight recording,

Drawn in the 3-D view under ``/world`` (east, north, up of the flight's home; :mod:`groundstation.review.rerun3d`):

* ``/world/flight/path``: the flown path (thick, the flight's colour) and ``/world/flight/vehicle`` the vehicle's
  pose over time (position and heading) on ``vehicle_time``;
* ``/world/mission``: the mission's located items (violet), joined by the route, labelled ``#seq``;
* ``/world/demo/...``: the demonstration's path coloured by subgoal and its subgoals (``g0``, ``g1``...), when
  the mission was learned, drawn about the demonstration's own home.

Plots on ``vehicle_time``, opening on the whole flight: the height above home, the ground speed and climb rate,
the mission item being flown; and the event log. (The demonstration's own height is on ``demo_time``.)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from groundstation.flight.log import FlightLog
from groundstation.mission.items import Mission, mission_to_planar
from groundstation.review import style
from groundstation.review.events import one_per_happening
from groundstation.review.layout import (
    EVENT_COLUMNS,
    EVENTS_VIEW,
    FLIGHT_PLOTS,
    VIEW_3D,
    flight3d_blueprint,
    learn3d_blueprint,
    plot,
    view_3d,
)
from groundstation.review.rerun3d import (
    enu_points,
    home_offset_m,
    log_flight_3d,
    log_flight_origin,
    log_vehicle_pose,
    log_world_frame,
)
from groundstation.review.rerun_log import (
    Clock,
    atomic_recording,
    flight_clock,
    log_events,
    log_learning_trace,
    log_mission_progress,
    log_series,
)

if TYPE_CHECKING:
    from groundstation.learning.pipeline import LearnResult

FLOWN_RADIUS_M = 0.5
"""Line half-width of the flown path (outdoor metres)."""
ITEM_RADIUS_M = 1.5


def flown_neu_m(flight: FlightLog) -> np.ndarray:
    """``(n, 3)`` flown positions north, east, up of home (north 0 where the log has none)."""
    pos = flight.position
    north = flight.north_m if flight.north_m.shape[0] == pos.shape[0] else np.zeros(pos.shape[0])
    return np.column_stack([north, pos[:, 2], pos[:, 3]])


def log_flown(rec: rr.RecordingStream, flight: FlightLog) -> None:
    """The flown path and the vehicle's pose (position, heading) over time."""
    pos, att = flight.position, flight.attitude
    if pos.shape[0] == 0:
        return
    neu = flown_neu_m(flight)
    rec.log(
        "/world/flight/path",
        rr.LineStrips3D([enu_points(neu)], radii=FLOWN_RADIUS_M, colors=[style.FLIGHT]),
        static=True,
    )
    if att.shape[0] == 0:
        return
    at = np.column_stack([np.interp(att[:, 0], pos[:, 0], neu[:, k]) for k in range(3)])
    yaw = att[:, 5] if att.shape[1] > 5 else np.zeros(att.shape[0])
    roll_pitch = np.column_stack([att[:, 2], att[:, 4]]) if att.shape[1] > 5 else None
    log_vehicle_pose(
        rec, "/world/flight/vehicle", flight_clock(att[:, 0], att[:, 1]), np.column_stack([at, yaw]), roll_pitch
    )


def log_mission_3d(rec: rr.RecordingStream, mission: Mission | None, flight: FlightLog) -> None:
    """The mission's located items, the route between them and their numbers."""
    if mission is None:
        return
    try:
        items = mission_to_planar(mission, flight.home)
    except ValueError:
        return  # a mission without a usable home: the flight is shown without it
    if not items:
        return
    pts = enu_points(np.array([[i.north_m, i.y_m, i.z_m] for i in items]))
    rec.log(
        "/world/mission",
        rr.Points3D(
            pts, radii=ITEM_RADIUS_M, colors=[style.MISSION], labels=[f"#{i.seq}" for i in items], show_labels=True
        ),
        static=True,
    )
    rec.log("/world/mission/route", rr.LineStrips3D([pts], radii=0.2, colors=[style.MISSION]), static=True)


def log_telemetry_3d(rec: rr.RecordingStream, flight: FlightLog) -> None:
    """Height above home, horizontal speed and climb rate, and the mission item (steps) as series."""
    pos = flight.position
    if pos.shape[0]:
        clock = flight_clock(pos[:, 0], pos[:, 1])
        log_series(rec, "/telemetry/altitude_m", clock, pos[:, 3], "flight", style.FLIGHT)
        if flight.hud.shape[0]:
            hud = flight.hud
            log_series(
                rec,
                "/telemetry/speed_m_s/ground",
                flight_clock(hud[:, 0], hud[:, 1]),
                hud[:, 2],
                "ground speed",
                style.EAST_SPEED,
            )
        log_series(rec, "/telemetry/speed_m_s/climb", clock, pos[:, 5], "climb rate", style.CLIMB_RATE)
    log_mission_progress(rec, flight)


def flight_span_s(flight: FlightLog) -> tuple[float, float] | None:
    """First and last vehicle time of the flight's telemetry."""
    times = [a[:, 0] for a in (flight.position, flight.attitude, flight.mission_current) if a.shape[0]]
    if not times:
        return None
    t = np.concatenate(times)
    return float(t.min()), float(t.max())


def whole_flight_axis(span_s: tuple[float, float] | None) -> rrb.TimeAxis | None:
    """A plot's time axis opening on the whole flight (the viewer otherwise opens on a trailing window)."""
    if span_s is None:
        return None
    start, end = span_s
    return rrb.TimeAxis(
        view_range=rr.encodings.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=start), end=rrb.TimeRangeBoundary.absolute(seconds=end)
        )
    )


def flight3d_review_blueprint(span_s: tuple[float, float] | None) -> rrb.Blueprint:
    """3-D view and events on the left; height, speed and mission item on the right, opening on the whole
    flight."""
    axis = whole_flight_axis(span_s)

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                view_3d(VIEW_3D["flight"]),
                rrb.TextLogView(origin="/events", name=EVENTS_VIEW, columns=EVENT_COLUMNS),
                row_shares=[2.3, 1],
            ),
            rrb.Vertical(
                plot(FLIGHT_PLOTS["altitude"], ["/telemetry/altitude_m"], axis_x=axis),
                plot("How fast did it move? (m/s)", ["/telemetry/speed_m_s/**"], axis_x=axis),
                plot(FLIGHT_PLOTS["mission_item"], ["/telemetry/mission_item", "/telemetry/reached_item"], axis_x=axis),
            ),
            column_shares=[1.6, 1],
        ),
        rrb.TimePanel(state="collapsed", timeline="vehicle_time"),
        collapse_panels=True,
    )


def write_flight3d_recording(rrd: str | Path, flight: FlightLog, mission: Mission | None, learned=None) -> None:
    """Demonstration and subgoals (``learned``: the 3-D LearnResult the mission came from, if any), mission, flown
    path, telemetry and events of a 3-D flight in one recording (module docstring)."""
    name = f"flight {Path(learned.demo.source).name}" if learned is not None else "flight review"
    home = flight.home or (mission.home if mission is not None and mission.items else None)
    with atomic_recording(rrd, flight3d_review_blueprint(flight_span_s(flight)), name) as rec:
        log_world_frame(rec, home)
        if learned is not None:
            log_flight_origin(rec, "demo", home_offset_m(learned.demo.home, home))
            t = np.asarray(learned.demo.t_s, dtype=np.float64)
            log_flight_3d(rec, "demo", learned, Clock({"demo_time": t}))
        log_mission_3d(rec, mission, flight)
        log_flown(rec, flight)
        log_telemetry_3d(rec, flight)
        log_events(rec, one_per_happening(flight.events))


def flight_entity(result) -> str:
    """``flight{k}``: the entity of a learned flight (a 3-D ``LearnResult``), numbered as in its log."""
    return f"flight{result.demo.flight or 1}"


def write_learn3d_recording(path: str | Path, result: LearnResult) -> None:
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
