"""The 3-D half of the Rerun adapter: 3-D flights and their learned subgoals in a 3-D view.

Everything 3-D is under ``/world``, drawn east, north, up (``x`` east, ``y`` north, ``z`` up: Rerun's
right-handed z-up view; the learner's north, east, up triad is left-handed, so its first two axes swap), in
metres of the flight's home, which is drawn at the origin. Per flight ``k`` (1-based, the log's numbering):

* ``/world/flight{k}/path``: the track as line strips, one strip per run of observations explained by one
  subgoal, in that subgoal's colour (grey: unexplained); ``.../observations`` the samples as small points;
* ``/world/flight{k}/subgoals``: the learned subgoals, labelled ``g0``, ``g1``, ... (flight ``k`` of a log with
  several: ``k:g0``), their detail (position, heading, share, latitude/longitude) as hover text;
* ``/world/flight{k}/vehicle``: the vehicle's pose as a ``Transform3D`` over time (position and attitude:
  heading, and roll and pitch where the log has them), with a static drawing beneath it in the body frame
  (front-left-up): an X of two arms and an arrow forward, at :data:`DRAWN_ARM_M`, large enough to see at
  outdoor scale;
* ``/world/flight{k}/log_mission``: the mission the log itself holds (when it holds one), beside what was learned:
  its located items in violet labelled ``#seq NAME`` (with ``(not reached)`` where the log reports progress
  and the item was not reached), the route between them, a thin line from each item to its nearest learned
  subgoal and, as ``.../detail``, each item's distance to that subgoal
  (:func:`~groundstation.learning.mission_match.log_mission_json`);
* ``/world/home``: the home, labelled with its latitude, longitude and altitude when known;
* ``/flight{k}/altitude_m``: the height above home as a series.

Times are on ``demo_time`` (seconds from the flight's first sample) and, for a log, ``vehicle_time`` (the
autopilot's boot clock, as in the planar flight review).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
from scipy.spatial.transform import Rotation

from groundstation.learning.mission_match import log_mission_json
from groundstation.review import style
from groundstation.review.rerun_log import Clock, log_series
from vehicle_sim.protocol.geodesy import offsets_from_home_m

if TYPE_CHECKING:
    from vehicle_sim.protocol.geodesy import Home

DRAWN_ARM_M = 3.0
"""Half-length of the drawn vehicle's arms (an Iris is 0.25 m; drawn larger so that it shows at 100 m)."""
NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def enu_points(north_east_up_m: np.ndarray) -> np.ndarray:
    """(N, 3) drawn positions ``(east, north, up)`` of points ``(north, east, up)``."""
    p = np.asarray(north_east_up_m, dtype=np.float64)
    return np.column_stack([p[:, 1], p[:, 0], p[:, 2]])


def body_quaternions_xyzw(yaw_rad: np.ndarray, roll_pitch_rad: np.ndarray | None = None) -> np.ndarray:
    """(N, 4) quaternions ``(x, y, z, w)`` rotating the body's front-left-up axes into the drawn east-north-up
    axes, for ZYX Euler angles (MAVLink ATTITUDE's) ``yaw`` and, if given, ``roll, pitch``."""
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    rp = np.zeros((yaw.shape[0], 2)) if roll_pitch_rad is None else np.asarray(roll_pitch_rad, dtype=np.float64)
    ned_frd = Rotation.from_euler("ZYX", np.column_stack([yaw, rp[:, 1], rp[:, 0]])).as_matrix()
    return Rotation.from_matrix(NED_TO_ENU @ ned_frd @ FLU_TO_FRD).as_quat()


def subgoal_runs(labels: np.ndarray, segment: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop), ...]``: runs of equal labels within a segment; each run's strip also takes the next
    sample of its segment, so that the coloured strips join into one path."""
    cuts = np.flatnonzero((np.diff(labels) != 0) | (np.diff(segment) != 0)) + 1
    edges = np.concatenate([[0], cuts, [labels.shape[0]]])
    runs = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        stop = b + 1 if b < labels.shape[0] and segment[b] == segment[a] else b
        runs.append((int(a), int(stop)))
    return runs


def log_world_frame(rec: rr.RecordingStream, home: Home | None) -> None:
    """The view's axes (east, north, up) and the home at the origin."""
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    text = "home" if home is None else f"home {home.lat_deg:.6f}, {home.lon_deg:.6f}, {home.alt_m:.1f} m"
    rec.log(
        "/world/home",
        rr.Points3D([[0.0, 0.0, 0.0]], radii=1.0, colors=[style.REFERENCE], labels=[text], show_labels=True),
        static=True,
    )


def home_offset_m(home: Home | None, world_home: Home | None) -> np.ndarray | None:
    """``(north, east, up)`` metres of ``home`` from ``world_home`` (None when either is unknown or they are the
    same), to draw a flight from another take-off spot where it flew."""
    if home is None or world_home is None or home == world_home:
        return None
    north, east = offsets_from_home_m(np.array([home.lat_deg]), np.array([home.lon_deg]), world_home)
    return np.array([float(north[0]), float(east[0]), home.alt_m - world_home.alt_m])


def log_flight_origin(rec: rr.RecordingStream, entity: str, offset_m: np.ndarray | None) -> None:
    """Place a flight's drawing (all in metres of its own home) at its home's offset from the view's origin."""
    if offset_m is not None:
        rec.log(f"/world/{entity}", rr.Transform3D(translation=enu_points(offset_m[None, :])[0]), static=True)


def subgoal_texts(subgoals: Sequence, prefix: str = "") -> tuple[list[str], list[str]]:
    """Short labels (``g0``...) and hover details of 3-D subgoals (``Subgoal3D``)."""
    short = [f"{prefix}g{k}" for k in range(len(subgoals))]
    detail = []
    for name, s in zip(short, subgoals, strict=True):
        where = f", {s.lat_deg:.6f}, {s.lon_deg:.6f}" if s.lat_deg is not None else ""
        detail.append(
            f"{name}: north {s.north_m:.1f} m, east {s.east_m:.1f} m, up {s.up_m:.1f} m, "
            f"heading {np.degrees(s.yaw_rad) % 360:.0f} deg, {s.support:.0%} of the flight{where}"
            + (f", {s.kind}" if getattr(s, "kind", None) else "")
        )
    return short, detail


def log_flight_3d(rec: rr.RecordingStream, entity: str, result, clock: Clock, prefix: str = "") -> None:
    """One learned 3-D flight (a 3-D ``LearnResult``): path coloured by subgoal, subgoals, the vehicle's pose
    over time and the height series (module docstring)."""
    demo, labels = result.demo, np.asarray(result.observation_subgoal)
    pts = enu_points(demo.pose[:, :3])
    runs = subgoal_runs(labels, demo.segment)
    rec.log(
        f"/world/{entity}/path",
        rr.LineStrips3D(
            [pts[a:b] for a, b in runs], radii=0.25, colors=style.subgoal_colors(labels[[a for a, _ in runs]])
        ),
        static=True,
    )
    rec.log(
        f"/world/{entity}/observations",
        rr.Points3D(pts, radii=0.35, colors=style.subgoal_colors(labels), class_ids=labels),
        static=True,
    )
    if result.subgoals:
        sg = np.array([[s.north_m, s.east_m, s.up_m] for s in result.subgoals])
        short, detail = subgoal_texts(result.subgoals, prefix)
        rec.log(
            f"/world/{entity}/subgoals",
            rr.Points3D(
                enu_points(sg),
                radii=2.0,
                labels=short,
                show_labels=True,
                colors=style.subgoal_colors(np.arange(len(sg))),
            ),
            static=True,
        )
        rec.log(f"/world/{entity}/subgoals/detail", rr.TextDocument("\n".join(detail)), static=True)
    log_log_mission(rec, entity, result)
    log_vehicle_pose(rec, f"/world/{entity}/vehicle", clock, demo.pose, demo.roll_pitch)
    log_series(rec, f"/{entity}/altitude_m", clock, demo.pose[:, 2], f"{prefix}height above home", style.FLIGHT)


LOG_MISSION_RADIUS_M = 1.5
"""Radius of a drawn item of the log's own mission."""


def log_mission_texts(entries: Sequence[dict]) -> tuple[list[str], list[str]]:
    """Labels (``#2 WAYPOINT``) and detail lines of the located items of a ``log_mission``."""
    labels, detail = [], []
    for e in entries:
        reached = "" if e["reached"] is None else ("" if e["reached"] else " (not reached)")
        labels.append(f"#{e['seq']} {e['name']}{reached}")
        near = (
            f"nearest subgoal g{e['nearest_subgoal']}: {e['horizontal_m']:.1f} m horizontally, "
            f"{e['vertical_m']:.1f} m vertically"
            if e["nearest_subgoal"] is not None
            else "no subgoal learned"
        )
        detail.append(f"#{e['seq']} {e['name']} at {e['alt_m']:.1f} m{reached}: {near}")
    return labels, detail


def log_log_mission(rec: rr.RecordingStream, entity: str, result) -> None:
    """The mission the flight's log holds beside the learned subgoals (module docstring); nothing when it holds
    none or none of its items has a position."""
    mission = result.demo.mission
    if mission is None:
        return
    entries = log_mission_json(mission, result.demo.home, result.subgoals)
    located = [e for e in entries if e["lat"] is not None and e["alt_m"] is not None and e["seq"] > 0]
    if not located or result.demo.home is None:
        return
    home = result.demo.home
    neu = np.array(
        [[*offsets_from_home_m(e["lat"], e["lon"], home), e["alt_m"]] for e in located], dtype=np.float64
    ).reshape(-1, 3)
    pts = enu_points(neu)
    labels, detail = log_mission_texts(located)
    base = f"/world/{entity}/log_mission"
    rec.log(
        base,
        rr.Points3D(pts, radii=LOG_MISSION_RADIUS_M, colors=[style.MISSION], labels=labels, show_labels=True),
        static=True,
    )
    rec.log(f"{base}/route", rr.LineStrips3D([pts], radii=0.15, colors=[style.MISSION]), static=True)
    sg = np.array([[s.north_m, s.east_m, s.up_m] for s in result.subgoals]).reshape(-1, 3)
    pairs = [
        [pts[k], enu_points(sg[e["nearest_subgoal"]][None, :])[0]]
        for k, e in enumerate(located)
        if e["nearest_subgoal"] is not None
    ]
    if pairs:
        rec.log(f"{base}/nearest", rr.LineStrips3D(pairs, radii=0.08, colors=[style.MISSION]), static=True)
    rec.log(f"{base}/detail", rr.TextDocument("\n".join(detail)), static=True)


def log_vehicle_pose(
    rec: rr.RecordingStream, entity: str, clock: Clock, pose: np.ndarray, roll_pitch: np.ndarray | None
) -> None:
    """The vehicle as a transform over time (position, attitude) and its drawing in the body frame."""
    rec.send_columns(
        entity,
        indexes=clock.columns(),
        columns=rr.Transform3D.columns(
            translation=enu_points(pose[:, :3]), quaternion=body_quaternions_xyzw(pose[:, 3], roll_pitch)
        ),
    )
    a = DRAWN_ARM_M / np.sqrt(2.0)
    rec.log(
        f"{entity}/body",
        rr.LineStrips3D([[[a, a, 0.0], [-a, -a, 0.0]], [[a, -a, 0.0], [-a, a, 0.0]]], radii=0.2, colors=[style.FLIGHT]),
        static=True,
    )
    rec.log(
        f"{entity}/body/front",
        rr.Arrows3D(vectors=[[2.0 * DRAWN_ARM_M, 0.0, 0.0]], radii=0.25, colors=[style.FLIGHT]),
        static=True,
    )
