"""3-D review recordings, read back from the .rrd files `gcs learn --rrd` and `gcs review` write: the track in
east-north-up coloured by subgoal, the subgoals labelled, the vehicle's pose as a transform over time, the home,
and a default 3-D layout; and the drawing math against its definitions."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from groundstation.frames import FRAME_3D
from groundstation.learning.pipeline import LearnSettings, learn_file
from groundstation.review import style
from groundstation.review.layout import VIEW_3D
from groundstation.review.rerun3d import body_quaternions_xyzw, enu_points, subgoal_runs
from tests.groundstation.gcs_process import run_gcs
from tests.groundstation.review.conftest import blueprint_columns, read_recording

SAMPLE = Path(__file__).resolve().parents[3] / "missions" / "survey3d.tlog"


def gcs(*args: str) -> subprocess.CompletedProcess[str]:
    return run_gcs(*args, timeout=180)


def rotate(q_xyzw: np.ndarray, v: list[float]) -> np.ndarray:
    return Rotation.from_quat(q_xyzw).apply(v)


def test_body_axes_in_east_north_up():
    # level, heading north: forward is north (0, 1, 0); heading east: forward is east (1, 0, 0)
    q = body_quaternions_xyzw(np.array([0.0, math.pi / 2]))
    np.testing.assert_allclose(rotate(q[0], [1, 0, 0]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(rotate(q[1], [1, 0, 0]), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rotate(q[0], [0, 0, 1]), [0, 0, 1], atol=1e-12)  # up stays up when level
    # heading north, nose up 30 deg: forward climbs; right wing down 30 deg (roll +): the left side rises
    phi = math.radians(30)
    q = body_quaternions_xyzw(np.array([0.0, 0.0]), np.array([[0.0, phi], [phi, 0.0]]))
    np.testing.assert_allclose(rotate(q[0], [1, 0, 0]), [0, math.cos(phi), math.sin(phi)], atol=1e-12)
    np.testing.assert_allclose(rotate(q[1], [0, 1, 0]), [-math.cos(phi), 0, math.sin(phi)], atol=1e-12)


def test_runs_split_at_label_changes_and_gaps_and_join_up():
    labels = np.array([0, 0, 1, 1, 1, -1, 2, 2])
    segment = np.array([0, 0, 0, 0, 0, 0, 1, 1])
    # each run takes the next sample of its segment; the run before the gap does not reach across it
    assert subgoal_runs(labels, segment) == [(0, 3), (2, 6), (5, 6), (6, 8)]


def test_points_are_drawn_east_north_up():
    np.testing.assert_array_equal(enu_points(np.array([[1.0, 2.0, 3.0]])), [[2.0, 1.0, 3.0]])


@pytest.fixture(scope="module")
def sample_result():
    (result,) = learn_file(SAMPLE, LearnSettings.for_frame(FRAME_3D))
    return result


def test_learn_rrd_of_a_3d_result(tmp_path, sample_result):
    rrd = tmp_path / "learn3d.rrd"
    proc = gcs("learn", str(SAMPLE), "--json", "--rrd", str(rrd))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["rrd"] == str(rrd) and out["frame"] == "3d"
    rec = read_recording(rrd)
    demo = sample_result.demo
    # the vehicle's pose over time: one transform per observation, at the observed position and heading
    vehicle = rec["/world/flight1/vehicle"]
    translation = np.array(vehicle["Transform3D:translation"]).reshape(-1, 3)  # one per row
    np.testing.assert_allclose(translation, demo.pose[:, [1, 0, 2]], atol=1e-4)
    forward = Rotation.from_quat(np.array(vehicle["Transform3D:quaternion"]).reshape(-1, 4)).apply([1.0, 0.0, 0.0])
    moving = np.hypot(demo.vel[:, 0], demo.vel[:, 1]) > 0  # heading is yaw: (sin yaw, cos yaw) in east-north
    np.testing.assert_allclose(
        forward[moving, :2] / np.cos(demo.roll_pitch[moving, 1])[:, None],
        np.column_stack([np.sin(demo.pose[moving, 3]), np.cos(demo.pose[moving, 3])]),
        atol=1e-5,
    )
    np.testing.assert_allclose(vehicle["demo_time"], demo.t_s, atol=1e-6)
    # the subgoals as the JSON gives them, labelled g0, g1, ...
    sub = rec["/world/flight1/subgoals"]
    np.testing.assert_allclose(
        sub["Points3D:positions"][0], [[s["y"], s["x"], s["z"]] for s in out["subgoals"]], rtol=1e-6
    )
    assert sub["Points3D:labels"][0] == [f"g{k}" for k in range(len(out["subgoals"]))]
    # the path: strips whose colours are the subgoals' of the observations they start with
    labels = sample_result.observation_subgoal
    strips = rec["/world/flight1/path"]["LineStrips3D:strips"][0]
    starts = np.cumsum([0] + [len(s) - 1 for s in strips[:-1]])
    np.testing.assert_allclose([s[0] for s in strips], demo.pose[starts][:, [1, 0, 2]], atol=1e-4)
    colors = rec["/world/flight1/path"]["LineStrips3D:colors"][0]
    expected = style.subgoal_colors(labels[starts])
    assert [c >> 8 for c in colors] == [(int(r) << 16) | (int(g) << 8) | int(b) for r, g, b in expected]
    assert rec["/world/home"]["Points3D:positions"][0] == [[0.0, 0.0, 0.0]]
    assert "42.360100" in rec["/world/home"]["Points3D:labels"][0][0]
    assert len(rec["/learn/log_posterior"]["sweep"]) == len(sample_result.posterior.trace_log_posterior) > 1
    names = [n for row in blueprint_columns(rrd, "ViewBlueprint:display_name") for n in row]
    assert VIEW_3D["learn"] in names
    classes = [c for row in blueprint_columns(rrd, "ViewBlueprint:class_identifier") for c in row]
    assert "3D" in classes
    assert not list(tmp_path.glob(".*.part"))


def test_review_of_a_3d_log_draws_its_flights_on_the_vehicle_clock(tmp_path, sample_result):
    rrd = tmp_path / "review3d.rrd"
    proc = gcs("review", str(SAMPLE), "--rrd", str(rrd), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["frame"] == "3d" and len(out["flights"]) == 1
    rec = read_recording(rrd)
    demo = sample_result.demo
    t = np.array(rec["/world/flight1/vehicle"]["vehicle_time"])
    np.testing.assert_allclose(t, demo.t0_s + demo.t_s, atol=1e-6)
    assert t[0] > 30.0  # the boot clock: the log starts 30 s of ground time and 10 s without a fix before
    assert len(rec["/world/flight1/subgoals"]["Points3D:positions"][0]) == len(out["flights"][0]["subgoals"])
    names = [n for row in blueprint_columns(rrd, "ViewBlueprint:display_name") for n in row]
    assert VIEW_3D["flight"] in names


def test_review_refuses_a_log_with_nothing_to_draw(tmp_path):
    proc = gcs("review", "/work/shared/data/px4/sample_px4_events.ulg", "--rrd", str(tmp_path / "x.rrd"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "in place" in proc.stderr
    assert not (tmp_path / "x.rrd").exists()


def test_flights_from_another_take_off_spot_are_drawn_where_they_flew(tmp_path, sample_result):
    """Each flight's drawing is in metres of its own home; a second home 100 m east, 2 m higher, sits there."""
    import dataclasses

    from groundstation.review.world import write_review3d_recording
    from vehicle_sim.protocol.geodesy import Home, east_to_lon_deg

    home = sample_result.demo.home
    other = Home(home.lat_deg, east_to_lon_deg(100.0, home), home.alt_m + 2.0)
    second = dataclasses.replace(sample_result, demo=dataclasses.replace(sample_result.demo, home=other, flight=2))
    first = dataclasses.replace(sample_result, demo=dataclasses.replace(sample_result.demo, flight=1))
    rrd = tmp_path / "two.rrd"
    write_review3d_recording(rrd, [first, second], "two.tlog")
    rec = read_recording(rrd)
    assert "Transform3D:translation" not in rec.get("/world/flight1", {})
    (((east, north, up),),) = rec["/world/flight2"]["Transform3D:translation"]
    assert (east, north, up) == pytest.approx((100.0, 0.0, 2.0), abs=0.05)


@pytest.mark.parametrize("log", ["onboard", "telemetry"])
def test_review_draws_the_logs_own_mission_beside_what_was_learned(tmp_path, log):
    from groundstation.testing import box_flights as bf

    case = bf.draw_case(1004)
    path = bf.write_case(case, tmp_path)[log]
    rrd = tmp_path / "review.rrd"
    proc = gcs("review", str(path), "--rrd", str(rrd), "--json")
    assert proc.returncode == 0, proc.stderr
    (flight,) = json.loads(proc.stdout)["flights"]
    located = [m for m in flight["log_mission"] if m["seq"] > 0 and m["lat"] is not None]
    # the box's corners (take-off, RTL and LAND are "here": no position of their own)
    assert [m["name"] for m in located] == ["NAV_WAYPOINT"] * len(case.plan.waypoints)
    rec = read_recording(rrd)
    drawn = rec["/world/flight1/log_mission"]
    points = np.array(drawn["Points3D:positions"][0])
    wps = case.plan.waypoints
    # the corners where the mission puts them (east, north, up), not where the vehicle flew
    np.testing.assert_allclose(points, wps[:, [1, 0, 2]], atol=0.05)
    assert drawn["Points3D:labels"][0] == [f"#{m['seq']} NAV_WAYPOINT" for m in located]  # all reached
    route = rec["/world/flight1/log_mission/route"]["LineStrips3D:strips"][0]
    assert len(route) == 1 and len(route[0]) == len(located)
    # one line from each item to its nearest subgoal, ending on that subgoal
    nearest = rec["/world/flight1/log_mission/nearest"]["LineStrips3D:strips"][0]
    subgoals = np.array(rec["/world/flight1/subgoals"]["Points3D:positions"][0])
    assert len(nearest) == len(located)
    for line, m in zip(nearest, located, strict=True):
        np.testing.assert_allclose(line[1], subgoals[m["nearest_subgoal"]], atol=1e-4)
    (detail,) = rec["/world/flight1/log_mission/detail"]["TextDocument:text"][0]
    assert f"#{located[1]['seq']} NAV_WAYPOINT at " in detail and detail.count("nearest subgoal g") == len(located)


def test_a_log_without_a_mission_draws_none(tmp_path):
    rrd = tmp_path / "sample.rrd"
    assert gcs("review", str(SAMPLE), "--rrd", str(rrd)).returncode == 0
    assert not any("log_mission" in entity for entity in read_recording(rrd))
