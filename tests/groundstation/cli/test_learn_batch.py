"""`gcs learn` on many real files at once, as a user runs it: several files and directories, --flight, --jsonl,
the frame chosen per file, refusals (one line each, exit 2, the batch goes on), local processes and a real
loopback Dask cluster giving the same results as a serial run; and the bundled 3-D sample."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation.learning.batch import LearnJob, expand_inputs, run_jobs
from groundstation.testing import synthetic3d as s3
from groundstation.testing import synthetic3d_files as f3

ROOT = Path(__file__).resolve().parents[3]
MISSIONS = ROOT / "missions"
PX4 = Path("/work/shared/data/px4")


def gcs(*args: str, timeout: float = 240, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "groundstation.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )


def matched(subgoals: list[dict], waypoints: np.ndarray) -> np.ndarray:
    """For each waypoint, whether a subgoal (JSON x north, y east, z up) lies within 10 m horizontally, 3 m up."""
    sg = np.array([[s["x"], s["y"], s["z"]] for s in subgoals])
    dh = np.hypot(sg[:, None, 0] - waypoints[None, :, 0], sg[:, None, 1] - waypoints[None, :, 1])
    dv = np.abs(sg[:, None, 2] - waypoints[None, :, 2])
    return ((dh <= 10.0) & (dv <= 3.0)).any(axis=0)


def without_timing(line: dict) -> dict:
    return {k: v for k, v in line.items() if k != "timing_s"}


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict:
    """A directory of two generated mission logs (one of two flights, as .tlog; one as DataFlash .bin) and a
    planar CSV, with the missions flown."""
    d = tmp_path_factory.mktemp("batch")
    out: dict = {"dir": d, "waypoints": {}}
    for name, seed, flights in (("a_two_flights.tlog", 31, 2), ("b_one_flight.bin", 32, 1)):
        rng = np.random.default_rng(seed)
        wps = s3.random_mission(rng, n_waypoints=4)
        rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=1, flights=flights), rng)
        writer = f3.write_tlog if name.endswith(".tlog") else f3.write_dataflash
        writer(rows, d / name)
        out["waypoints"][name] = wps
    shutil.copy(MISSIONS / "square.csv", d / "c_square.csv")
    (d / "notes.txt").write_text("not a demonstration: a directory gives only .csv/.tlog/.bin/.ulg\n")
    return out


def test_a_directory_gives_every_flight_of_every_log_in_order(logs):
    proc = gcs("learn", str(logs["dir"]), "--jsonl", "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(t) for t in proc.stdout.splitlines()]
    assert [(Path(x["file"]).name, x["flight"], x["frame"]) for x in lines] == [
        ("a_two_flights.tlog", 1, "3d"),
        ("a_two_flights.tlog", 2, "3d"),
        ("b_one_flight.bin", 1, "3d"),
        ("c_square.csv", 1, "planar"),
    ]
    for x in lines[:3]:
        wps = logs["waypoints"][Path(x["file"]).name]
        assert matched(x["subgoals"], wps).sum() >= len(wps) - 1  # as test_pipeline3d: at most one corner missed
        assert x["home"]["source"] == "log"
        assert all({"x", "y", "z", "yaw", "support", "lat", "lon", "alt_m"} <= set(s) for s in x["subgoals"])
    planar = lines[3]
    assert len(planar["subgoals"]) == 4 and {"y", "z", "theta"} <= set(planar["subgoals"][0])
    # progress for the batch on stderr: one line per file
    assert proc.stderr.count("learn: [") == 3 and "[3/3]" in proc.stderr


def test_several_files_local_processes_and_serial_agree(logs):
    files = [str(logs["dir"] / "b_one_flight.bin"), str(MISSIONS / "flip.csv")]
    serial = gcs("learn", *files, "--jsonl", "--workers", "1")
    pooled = gcs("learn", *files, "--jsonl", "--workers", "2")
    assert serial.returncode == pooled.returncode == 0, serial.stderr + pooled.stderr
    a = [without_timing(json.loads(t)) for t in serial.stdout.splitlines()]
    b = [without_timing(json.loads(t)) for t in pooled.stdout.splitlines()]
    assert a == b and len(a) == 2


def test_flight_chooses_one_flight_and_a_missing_one_is_refused(logs):
    log = str(logs["dir"] / "a_two_flights.tlog")
    proc = gcs("learn", log, "--flight", "2", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["flight"] == 2 and out["frame"] == "3d" and out["file"] == log
    missing = gcs("learn", log, "--flight", "3", "--json")
    assert missing.returncode == 2 and json.loads(missing.stdout)["exit_status"] == 2  # the one --json object
    assert missing.stderr.strip().splitlines() == [f"gcs: error: {log}: there is no flight 3 (the log has 2)"]
    several = gcs("learn", log, "--json")
    assert several.returncode == 2 and "2 flights" in several.stderr and "--jsonl" in several.stderr


def test_the_real_px4_logs_are_refused_with_one_line_each_and_exit_2():
    proc = gcs("learn", str(PX4 / "sample_log_small.ulg"), str(PX4 / "sample_px4_events.ulg"), "--jsonl")
    assert proc.returncode == 2
    assert proc.stdout == ""
    errors = [t for t in proc.stderr.splitlines() if t.startswith("gcs: error:")]
    assert len(errors) == 2 and "Traceback" not in proc.stderr
    assert errors[0].startswith(f"gcs: error: {PX4 / 'sample_log_small.ulg'}: ") and "fix" in errors[0]
    assert errors[1].startswith(f"gcs: error: {PX4 / 'sample_px4_events.ulg'}: ") and "in place" in errors[1]
    single = gcs("learn", str(PX4 / "sample_px4_events.ulg"))
    assert single.returncode == 2 and single.stderr.count("\n") == 1


def test_a_refused_file_does_not_stop_the_batch(logs, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z,yaw\n0,0,0,0,0\nnot,a,number,here,0\n")
    proc = gcs("learn", str(bad), str(tmp_path / "absent.tlog"), str(MISSIONS / "square.csv"), "--jsonl")
    assert proc.returncode == 2
    (line,) = [json.loads(t) for t in proc.stdout.splitlines()]
    assert line["file"] == str(MISSIONS / "square.csv") and line["frame"] == "planar"
    errors = [t for t in proc.stderr.splitlines() if t.startswith("gcs: error:")]
    assert errors[0] == f"gcs: error: {tmp_path / 'absent.tlog'}: no such file or directory"
    assert errors[1].startswith(f"gcs: error: {bad}:3: ")
    assert "2 of 3 file(s) refused" in proc.stderr


def test_json_takes_one_file(tmp_path):
    proc = gcs("learn", str(MISSIONS / "square.csv"), str(MISSIONS / "flip.csv"), "--json")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert json.loads(proc.stdout) == {"error": proc.stderr.strip().removeprefix("gcs: error: "), "exit_status": 2}
    one = tmp_path / "one"
    one.mkdir()
    shutil.copy(MISSIONS / "square.csv", one / "square.csv")
    proc = gcs("learn", str(one), "--json")  # a directory holding one file is that file
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["subgoals"]) == 4


def test_frame_can_be_forced_and_is_checked_against_the_format(logs):
    planar_on_bin = gcs("learn", str(logs["dir"] / "b_one_flight.bin"), "--frame", "planar")
    assert planar_on_bin.returncode == 2 and "3-D only" in planar_on_bin.stderr
    three_d_on_planar_csv = gcs("learn", str(MISSIONS / "square.csv"), "--frame", "3d")
    assert three_d_on_planar_csv.returncode == 2 and "t,x,y,z,yaw" in three_d_on_planar_csv.stderr


def test_expand_inputs(logs, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    files, refused = expand_inputs([logs["dir"], empty, tmp_path / "nothing.tlog"])
    assert [f.name for f in files] == ["a_two_flights.tlog", "b_one_flight.bin", "c_square.csv"]
    assert refused == [
        f"{empty}: no .csv, .tlog, .bin, .log, .ulg files in this directory",
        f"{tmp_path / 'nothing.tlog'}: no such file or directory",
    ]
    # a file named twice, or named and inside a directory named, is learned once (first mention kept)
    twice, _ = expand_inputs([logs["dir"] / "c_square.csv", logs["dir"], logs["dir"] / "." / "c_square.csv"])
    assert [f.name for f in twice] == ["c_square.csv", "a_two_flights.tlog", "b_one_flight.bin"]


def test_a_loopback_dask_cluster_gives_the_serial_results(logs):
    distributed = pytest.importorskip("distributed")
    jobs = [LearnJob(str(logs["dir"] / name)) for name in ("a_two_flights.tlog", "c_square.csv")]
    jobs.append(LearnJob(str(PX4 / "sample_px4_events.ulg")))
    serial = run_jobs(jobs)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        seen: list[int] = []
        on_cluster = run_jobs(jobs, scheduler=cluster.scheduler_address, on_done=lambda k, _: seen.append(k))
        cli = gcs("learn", *(j.path for j in jobs), "--jsonl", "--scheduler", cluster.scheduler_address)
    assert sorted(seen) == [0, 1, 2]
    assert [o.path for o in on_cluster] == [j.path for j in jobs]
    for a, b in zip(serial, on_cluster, strict=True):
        assert a.refusal == b.refusal
        assert [without_timing(x) for x in a.lines] == [without_timing(x) for x in b.lines]
    assert serial[2].refusal is not None and len(serial[0].lines) == 2
    assert cli.returncode == 2  # the PX4 log is refused; the others are printed
    assert [without_timing(json.loads(t)) for t in cli.stdout.splitlines()] == [
        without_timing(x) for o in serial for x in o.lines
    ]


def test_an_unreachable_scheduler_is_a_runtime_failure():
    proc = gcs("learn", str(MISSIONS / "square.csv"), "--jsonl", "--scheduler", "tcp://127.0.0.1:9")
    assert proc.returncode == 1 and "Dask scheduler" in proc.stderr and "Traceback" not in proc.stderr


def test_the_bundled_3d_sample_learns_its_mission_from_a_clean_checkout(tmp_path):
    proc = gcs("learn", "missions/survey3d.tlog", "--jsonl", cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    (line,) = [json.loads(t) for t in proc.stdout.splitlines()]
    truth = json.loads((MISSIONS / "survey3d.truth.json").read_text())
    wps = np.array([[w["x"], w["y"], w["z"]] for w in truth["waypoints"]])
    assert matched(line["subgoals"], wps).all()
    assert len(line["subgoals"]) - len(wps) <= 4  # take-off top, RTL point, landing
    assert line["home"]["lat"] == pytest.approx(truth["home"]["lat"])
    assert MISSIONS.joinpath("survey3d.tlog").stat().st_size < 1_000_000


def test_the_bundled_sample_is_what_its_generator_makes(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(MISSIONS / "make_sample3d.py"), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "survey3d.tlog").read_bytes() == (MISSIONS / "survey3d.tlog").read_bytes()
    assert json.loads((tmp_path / "survey3d.truth.json").read_text()) == json.loads(
        (MISSIONS / "survey3d.truth.json").read_text()
    )


def test_a_tlog_neither_reader_can_read_gives_both_reasons_on_one_line(tmp_path):
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    proc = gcs("learn", str(empty))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert proc.stderr.startswith(f"gcs: error: {empty}: no LOCAL_POSITION_NED")  # the planar reader's, as before
    assert "(read as a 3-D log: file is empty)" in proc.stderr
