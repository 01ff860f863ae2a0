"""`gcs fly` in three dimensions against the real 3-D SITL (``vehicle-sim --model quad3d``, started by gcs):
a 3-D demonstration (a ``t,x,y,z,yaw`` CSV, an ArduPilot DataFlash ``.bin``) learned, flown and landed; and the loop closed on logs that look like ArduPilot's: a
generated two-lap waypoint mission with a vertical leg flown in wind and GPS noise, its tlog learned with
``learn_file`` (every waypoint matched within 10 m horizontally and 3 m vertically, few extra subgoals),
and the mission learned from that tlog flown again with every waypoint reached."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.flight.log import flightlog_from_tlog
from groundstation.frames import FRAME_3D
from groundstation.learning.pipeline import LearnSettings, learn_file
from groundstation.mission.files import write_mission
from groundstation.mission.items import Mission
from groundstation.review.layout import VIEW_3D
from groundstation.testing.synthetic3d import FlightPlan, simulate_log
from groundstation.testing.synthetic3d_files import write_csv3d, write_dataflash
from tests.groundstation.cli.test_fly_cli import gcs
from tests.groundstation.review.conftest import blueprint_columns, read_recording
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, deg_to_e7, global_from_offsets
from vehicle_sim.protocol.mission_item import MissionItem, home_item

pytestmark = pytest.mark.slow
M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
REPORT_KEYS = {
    "completed",
    "mission_items",
    "upload_s",
    "verified",
    "flight_s",
    "vehicle_flight_s",
    "waypoints",
    "all_reached",
    "timing_s",
    "files",
    "failure",
    "events",
    "resumed",
    "interrupted",
    "link",
    "learn",
    "subgoals",
    "path_deviation",
}
LOOP_WAYPOINTS = ((60.0, 0.0, 20.0), (60.0, 60.0, 20.0), (60.0, 60.0, 40.0), (0.0, 80.0, 30.0))
"""North, east, up of home: a slanted climb, a level leg, a vertical leg, a slanted descent."""
MAX_EXTRA_SUBGOALS = 4
"""Beyond the waypoints: the RTL point above home (the take-off's climb leads to it too), the landing, and one or
two visits of a waypoint approached at another height (3 or 4 in flights with seeds 3, 5 and 8)."""


def _located(north_m: float, east_m: float, up_m: float) -> MissionItem:
    lat, lon = global_from_offsets(north_m, east_m, DEFAULT_HOME)
    return MissionItem(
        0,
        REL,
        M.MAV_CMD_NAV_WAYPOINT,
        0,
        1,
        0.0,
        0.0,
        0.0,
        math.nan,
        deg_to_e7(float(lat)),
        deg_to_e7(float(lon)),
        up_m,
    )


def write_loop_mission(path: Path) -> Path:
    """Take-off to 10 m, the four waypoints, DO_JUMP back to the first once (two laps), RTL."""
    items = [home_item(DEFAULT_HOME), MissionItem(0, REL, M.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, 10.0)]
    items += [_located(*w) for w in LOOP_WAYPOINTS]
    items += [
        MissionItem(0, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, 0, 1, 2, 1, 0, 0, 0, 0, 0),
        MissionItem(0, M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 1, 0, 0, 0, 0, 0, 0, 0),
    ]
    write_mission(path, Mission.from_items(items))
    return path


def waypoint_matches(subgoals_neu: np.ndarray, waypoints) -> list[tuple[int, float, float] | None]:
    """For each waypoint the nearest subgoal within 10 m horizontally and 3 m vertically: (index, dh, dv)."""
    out = []
    for w in waypoints:
        dh = np.hypot(subgoals_neu[:, 0] - w[0], subgoals_neu[:, 1] - w[1])
        dv = np.abs(subgoals_neu[:, 2] - w[2])
        ok = (dh <= 10.0) & (dv <= 3.0)
        k = int(np.argmin(np.where(ok, dh, np.inf))) if ok.any() else None
        out.append(None if k is None else (k, float(dh[k]), float(dv[k])))
    return out


@pytest.mark.parametrize("kind", ["csv", "bin"])
def test_fly_a_3d_demonstration(tmp_path, kind):
    waypoints = np.array([[40.0, 0.0, 15.0], [40.0, 50.0, 15.0], [0.0, 50.0, 25.0]])
    rows = simulate_log(FlightPlan(waypoints=waypoints, laps=1), np.random.default_rng(1))
    demo = (
        write_csv3d(rows, tmp_path / "demo3d.csv") if kind == "csv" else write_dataflash(rows, tmp_path / "demo3d.bin")
    )  # an ArduPilot DataFlash log
    tlog, rrd = tmp_path / "flight.tlog", tmp_path / "flight.rrd"
    extra = ("--rrd", str(rrd)) if kind == "csv" else ()
    proc = gcs("fly", str(demo), "--speedup", "20", "--json", "--tlog", str(tlog), *extra, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "3d subgoals" in proc.stderr
    if kind == "csv":
        assert_3d_flight_recording(rrd, json.loads(proc.stdout), flightlog_from_tlog(str(tlog)))
    out = json.loads(proc.stdout)
    assert set(out) == REPORT_KEYS
    assert out["completed"] and out["verified"] and out["all_reached"]
    assert out["learn"]["frame"] == "3d"
    assert all(set(s) >= {"x", "y", "z", "yaw", "closest_m", "reached"} for s in out["subgoals"])
    # every waypoint of the demonstration became a mission waypoint the vehicle flew through (2 m radius)
    flown = [w for w in out["waypoints"] if w["command"] == "MAV_CMD_NAV_WAYPOINT"]
    for wp in waypoints:
        near = [
            w for w in flown if math.hypot(w["north_m"] - wp[0], w["y_m"] - wp[1]) <= 10 and abs(w["z_m"] - wp[2]) <= 3
        ]
        assert near and min(w["closest_m"] for w in near) <= 2.0, (wp, flown)
    log = flightlog_from_tlog(str(tlog))
    assert np.ptp(log.north_m) > 35.0 and np.ptp(log.position[:, 2]) > 45.0  # it really flew in 3-D
    assert abs(log.position[-1, 3]) < 0.5  # and landed


def assert_3d_flight_recording(rrd: Path, report: dict, flight) -> None:
    """A 3-D flight's review is drawn by the 3-D recorder: the flown path, the mission and the demonstration with
    its subgoals in the 3-D view, and plots that open on the whole flight."""
    rec = read_recording(rrd)
    strips = rec["/world/flight/path"]["LineStrips3D:strips"][0]
    expected = np.column_stack([flight.position[:, 2], flight.north_m, flight.position[:, 3]])  # east, north, up
    np.testing.assert_allclose(np.array(strips[0]), expected, atol=1e-3)
    located = [w for w in report["waypoints"] if w.get("closest_m") is not None]
    assert len(rec["/world/mission"]["Points3D:positions"][0]) == len(located)
    assert rec["/world/demo/subgoals"]["Points3D:labels"][0] == [f"g{k}" for k in range(len(report["subgoals"]))]
    assert "/plane/flight/path" not in rec  # not the planar recorder's side view
    names = [n for row in blueprint_columns(rrd, "ViewBlueprint:display_name") for n in row]
    assert VIEW_3D["flight"] in names and "3D" in [
        c for r in blueprint_columns(rrd, "ViewBlueprint:class_identifier") for c in r
    ]
    t = flight.position[:, 0]
    for (view_range,) in blueprint_columns(rrd, "TimeAxis:view_range"):
        assert view_range["start"] <= t.min() * 1e9 + 1 and view_range["end"] >= t.max() * 1e9 - 1


def test_loop_closed_on_a_3d_sitl_log(tmp_path):
    mission = write_loop_mission(tmp_path / "loop.waypoints")
    tlog = tmp_path / "loop.tlog"
    proc = gcs(
        "fly",
        str(mission),
        "--speedup",
        "20",
        "--json",
        "--tlog",
        str(tlog),
        "--wind-mps",
        "4",
        "--gust-mps",
        "1",
        "--gps-noise-m",
        "1",
        "--seed",
        "3",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["completed"] and out["all_reached"]
    # the reader takes the SITL's tlog as it takes ArduPilot's: one flight, home from HOME_POSITION
    results = learn_file(tlog, LearnSettings.for_frame(FRAME_3D))
    assert len(results) == 1 and results[0].demo.home_source == "log"
    learned = results[0]
    neu = np.array([[s.north_m, s.east_m, s.up_m] for s in learned.subgoals])
    matches = waypoint_matches(neu, LOOP_WAYPOINTS)
    assert all(m is not None for m in matches), (neu.round(1).tolist(), matches)
    extra = len(learned.subgoals) - len({m[0] for m in matches})
    assert extra <= MAX_EXTRA_SUBGOALS, neu.round(1).tolist()
    # and the mission learned from that log flies, every waypoint reached
    again = gcs("fly", str(tlog), "--speedup", "20", "--json", "--tlog", str(tmp_path / "again.tlog"), cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    flown = json.loads(again.stdout)
    assert flown["completed"] and flown["all_reached"] and flown["learn"]["frame"] == "3d"
    assert len([w for w in flown["waypoints"] if w["command"] == "MAV_CMD_NAV_WAYPOINT"]) >= len(LOOP_WAYPOINTS)
