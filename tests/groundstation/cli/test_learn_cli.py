"""`gcs learn` end to end, as a user runs it: the paper's subgoals are recovered from hand-held demos."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from groundstation.testing.synthetic import MAKERS
from tests.groundstation.gcs_process import run_gcs

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
EXPECTED_SUBGOALS = {"square": 4, "cluttered": 4, "flip": 2}


def gcs(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return run_gcs(*args, timeout=timeout)


def first_visit_numbering(order: list[int]) -> list[int]:
    seen: list[int] = []
    for v in order:
        if v not in seen:
            seen.append(v)
    mapped = [seen.index(v) for v in order]
    return [m for k, m in enumerate(mapped) if k == 0 or m != mapped[k - 1]]


def check_recovered(out: dict, truth: dict, name: str) -> None:
    stations = truth["stations"]
    assert len(out["subgoals"]) == EXPECTED_SUBGOALS[name]
    assert out["sequence"] == first_visit_numbering(truth["visit_order"])
    # subgoal k is the k-th station visited first: within a few centimetres of it
    seen: list[int] = []
    for v in truth["visit_order"]:
        if v not in seen:
            seen.append(v)
    for k, st in enumerate(seen):
        sg, true = out["subgoals"][k], stations[st]
        assert math.hypot(sg["y"] - true["y"], sg["z"] - true["z"]) < 0.05
        assert abs(math.remainder(sg["theta"] - true["theta"], 2 * math.pi)) < math.radians(10)
        assert 0 < sg["support"] <= 1
    assert sum(s["support"] for s in out["subgoals"]) <= 1 + 1e-9


@pytest.mark.parametrize("name", ["square", "cluttered", "flip"])
def test_sample_demonstrations_recover_the_papers_subgoals(name):
    proc = gcs("learn", str(MISSIONS / f"{name}.csv"), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(out) == {"observations", "candidates", "subgoals", "sequence", "raw_partitions", "timing_s"}
    assert set(out["timing_s"]) == {"ingest", "likelihood", "sampling", "total"}
    assert out["candidates"] <= out["observations"]
    truth = json.loads((MISSIONS / f"{name}.truth.json").read_text())
    check_recovered(out, truth, name)
    if name == "flip":
        assert abs(out["subgoals"][1]["theta"]) > math.radians(170)  # the top one is inverted
    # the posterior mode itself holds the paper's subgoals: nothing left for post-processing to merge or drop
    assert out["raw_partitions"] == EXPECTED_SUBGOALS[name]


@pytest.mark.parametrize("name", ["square", "cluttered", "flip"])
def test_raw_shows_the_posterior_mode_as_sampled(name):
    proc = gcs("learn", str(MISSIONS / f"{name}.csv"), "--json", "--raw")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert len(out["subgoals"]) == out["raw_partitions"] == EXPECTED_SUBGOALS[name]
    assert sum(s["support"] for s in out["subgoals"]) == pytest.approx(1.0)  # nothing dropped
    check_recovered(out, json.loads((MISSIONS / f"{name}.truth.json").read_text()), name)


def test_one_chain_still_recovers_the_square_and_zero_chains_is_a_usage_error():
    proc = gcs("learn", str(MISSIONS / "square.csv"), "--json", "--chains", "1")
    assert proc.returncode == 0, proc.stderr
    check_recovered(json.loads(proc.stdout), json.loads((MISSIONS / "square.truth.json").read_text()), "square")
    bad = gcs("learn", str(MISSIONS / "square.csv"), "--json", "--chains", "0")
    assert bad.returncode == 2 and json.loads(bad.stdout)["exit_status"] == 2
    assert "--chains" in bad.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize(("name", "seed"), [("square", 101), ("cluttered", 102), ("flip", 103)])
def test_fresh_demonstrations_of_the_same_tasks(tmp_path, name, seed):
    data, stations, order = MAKERS[name](np.random.default_rng(seed))
    path = tmp_path / f"{name}.csv"
    path.write_text("t,y,z,theta\n" + "\n".join(f"{r[0]},{r[1]},{r[2]},{r[3]}" for r in data) + "\n")
    proc = gcs("learn", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    truth = {"stations": [{"y": y, "z": z, "theta": th} for y, z, th in stations], "visit_order": order}
    check_recovered(json.loads(proc.stdout), truth, name)


def test_rrd_recording_holds_demonstration_partitions_and_subgoals(tmp_path):
    rrd = tmp_path / "flip.rrd"
    proc = gcs("learn", str(MISSIONS / "flip.csv"), "--json", "--rrd", str(rrd), "--sweeps", "20")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["rrd"] == str(rrd)
    reader = RrdReader(rrd)
    chunks = {c.entity_path: c.to_record_batch() for c in reader.stream()}
    obs = chunks["/plane/demo/observations"].column("Points2D:positions").to_pylist()[0]
    assert len(obs) == out["observations"]
    sub = chunks["/plane/subgoals"]
    pos = sub.column("Points2D:positions").to_pylist()[0]
    np.testing.assert_allclose([(p[0], -p[1]) for p in pos], [(s["y"], s["z"]) for s in out["subgoals"]], rtol=1e-6)
    assert len(sub.column("Points2D:labels").to_pylist()[0]) == len(out["subgoals"])
    trace = chunks["/learn/log_posterior"]
    assert trace.num_rows == 20
    assert len(chunks["/plane/demo/pose"].column("demo_time")) == out["observations"]
    assert reader.blueprints(), "a default blueprint is stored with the recording"
    assert not list(tmp_path.glob(".*.part")), "no temporary file left behind"


def test_human_readable_table():
    proc = gcs("learn", str(MISSIONS / "square.csv"))
    assert proc.returncode == 0, proc.stderr
    assert "4 subgoals learned" in proc.stdout
    assert "visit sequence: 0 -> 1 -> 2 -> 3 -> 0" in proc.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--alpha", "0"], "--alpha: must be a positive number"),
        (["--sweeps", "0"], "--sweeps: must be a positive integer"),
        (["--controller", "pid"], "invalid choice: 'pid'"),
        (["--jsonl", "--out", "m.plan"], "--out and --rrd write one file's result"),
        (["--jsonl", "--rrd", "r.rrd"], "--out and --rrd write one file's result"),
    ],
)
def test_bad_options_exit_2_with_one_line(args, message):
    proc = gcs("learn", str(MISSIONS / "square.csv"), *args)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert proc.stderr.count("\n") == 1
