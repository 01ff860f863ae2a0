"""The 3-D learner end to end on real files: every waypoint of generated ArduCopter mission flights learned within
10 m horizontally and 3 m vertically, a few subgoals beyond them, and the output contract."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from groundstation.frames import FRAME_3D
from groundstation.ingest.errors import DemoFormatError
from groundstation.learning.pipeline import LearnSettings, learn_file
from groundstation.testing import synthetic3d as s3
from groundstation.testing import synthetic3d_files as f3
from vehicle_sim.protocol.geodesy import offsets_from_home_m

S3 = LearnSettings.for_frame(FRAME_3D)


def matched(result, waypoints: np.ndarray) -> np.ndarray:
    """For each waypoint, whether a learned subgoal lies within 10 m horizontally and 3 m vertically."""
    sg = np.array([[s.north_m, s.east_m, s.up_m] for s in result.subgoals])
    dh = np.hypot(sg[:, None, 0] - waypoints[None, :, 0], sg[:, None, 1] - waypoints[None, :, 1])
    dv = np.abs(sg[:, None, 2] - waypoints[None, :, 2])
    return ((dh <= 10.0) & (dv <= 3.0)).any(axis=0)


@pytest.mark.parametrize("seed", [21, 22])
def test_the_waypoints_are_learned_from_a_repeated_mission_tlog(seed, tmp_path):
    rng = np.random.default_rng(seed)
    wps = s3.random_mission(rng, n_waypoints=5)
    rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=2, flights=1), rng)
    path = f3.write_tlog(rows, tmp_path / "mission.tlog", f3.LogFaults(no_fix_s=15.0, duplicate_link=True))
    (result,) = learn_file(path, S3)
    # every waypoint on almost every flight (benchmarks/bench_learn3d.py measures the rate, 99-100 %): here at
    # most two of the six may be missed. Seed 22 is the hard one: its shallow corner is learned 12-18 m past its
    # waypoint, and whether a second waypoint is matched (5 or 4 of 6) flips with changes of 1e-13 in the
    # smoothing (scipy's Savitzky-Golay against groundstation.ingest.savgol); over 12 missions the two match
    # 143 and 144 of 144 waypoints
    assert matched(result, wps).sum() >= len(wps) - 2
    # beyond the waypoints: take-off, RTL and landing, and not many more
    assert len(result.subgoals) - len(wps) <= 5
    assert result.posterior.n_partitions >= len(result.subgoals)


def test_the_json_is_the_output_contract(tmp_path):
    rng = np.random.default_rng(23)
    wps = s3.random_mission(rng, n_waypoints=4)
    rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=1, flights=2), rng)
    path = f3.write_dataflash(rows, tmp_path / "two.bin")
    results = learn_file(path, S3)
    assert [r.demo.flight for r in results] == [1, 2]
    out = json.loads(json.dumps(results[1].as_json()))
    assert out["frame"] == "3d" and out["file"] == str(path) and out["flight"] == 2
    assert out["observations"] == results[1].demo.n and 0 < out["candidates"] <= 300
    assert out["raw_partitions"] >= len(out["subgoals"])
    assert set(out["timing_s"]) == {"ingest", "likelihood", "sampling", "total"}
    assert out["home"]["lat"] == rows.home.lat_deg and out["home"]["source"] == "log"
    for sg in out["subgoals"]:
        assert {"x", "y", "z", "yaw", "support", "lat", "lon", "alt_m"} <= set(sg)
        north, east = offsets_from_home_m(sg["lat"], sg["lon"], rows.home)
        assert float(north) == pytest.approx(sg["x"], abs=1e-6) and float(east) == pytest.approx(sg["y"], abs=1e-6)
        assert sg["alt_m"] == sg["z"] and -np.pi < sg["yaw"] <= np.pi
    assert all(0 <= i < len(out["subgoals"]) for i in out["sequence"])
    assert all(a != b for a, b in zip(out["sequence"], out["sequence"][1:], strict=False))
    # reproducible for a seed
    again = learn_file(path, S3, flight=2)[0].as_json()
    assert again["subgoals"] == out["subgoals"] and again["sequence"] == out["sequence"]


def test_a_csv_flight_learns_without_a_home(tmp_path):
    rng = np.random.default_rng(24)
    wps = s3.random_mission(rng, n_waypoints=4)
    rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=2, flights=1), rng)
    (result,) = learn_file(f3.write_csv3d(rows, tmp_path / "f.csv"), S3)
    out = result.as_json()
    assert out["home"] is None and out["flight"] == 1 and "lat" not in out["subgoals"][0]
    assert matched(result, wps).all()


def test_the_model_based_controller_learns_too(tmp_path):
    rng = np.random.default_rng(25)
    wps = s3.random_mission(rng, n_waypoints=4)
    rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=1, flights=1), rng)
    settings = LearnSettings.for_frame(FRAME_3D, "lqr")
    (result,) = learn_file(f3.write_tlog(rows, tmp_path / "m.tlog"), settings)
    assert matched(result, wps).mean() >= 0.75


def test_the_real_px4_logs_give_a_clear_refusal():
    for name in ("sample_log_small.ulg", "sample_px4_events.ulg"):
        path = Path("/work/shared/data/px4") / name
        with pytest.raises(
            DemoFormatError, match=f"^{path}: (no vehicle_global_position or vehicle_local_position|nothing to learn)"
        ):
            learn_file(path, S3)


def test_the_raw_posterior_mode_is_the_mission_by_itself():
    """The bundled 3-D sample (missions/survey3d.tlog: 5 waypoints flown twice, take-off and landing at home): the
    sampler's mode, before any merging or dropping, already holds one subgoal per waypoint, the take-off top and
    the landing (the planar learner's chains, merge-split moves and polish, with the outlier floor and arrival
    fading of docs/learning3d.md)."""
    truth = json.loads(Path("missions/survey3d.truth.json").read_text())
    wps = np.array([[w["x"], w["y"], w["z"]] for w in truth["waypoints"]])
    raw = learn_file(Path("missions/survey3d.tlog"), LearnSettings.for_frame(FRAME_3D, subgoals=S3.subgoals.raw()))[0]
    post = learn_file(Path("missions/survey3d.tlog"), S3)[0]
    assert raw.posterior.n_partitions == len(raw.subgoals) == len(post.subgoals) == len(wps) + 2
    assert matched(raw, wps).all() and matched(post, wps).all()
