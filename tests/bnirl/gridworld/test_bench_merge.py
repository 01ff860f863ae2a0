"""`benchmarks/bench_gridworld.py --merge` (parts put back together, re-runs replace) and `--probe`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "bench_gridworld.py"


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=600)


def test_parts_merge_in_order_a_rerun_replaces_and_the_tables_are_written(tmp_path: Path):
    parts = []
    for name, sizes, methods in (
        ("a", "100,400", "bnirl-vi,bnirl-rtdp"),
        ("b", "900", "bnirl-vi,bnirl-rtdp"),
        ("c", "100", "bnirl-rtdp"),
    ):
        out = tmp_path / f"{name}.json"
        proc = _bench("--sizes", sizes, "--methods", methods, "--repeats", "2", "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        parts.append(out)
    md = tmp_path / "t.md"
    proc = _bench("--merge", *map(str, parts), "--markdown", str(md), "--plot", str(tmp_path / "f.png"))
    assert proc.returncode == 0, proc.stderr
    merged = json.loads(proc.stdout)
    keys = [(r["method"], r["states"]) for r in merged["results"]]
    assert keys == [
        ("bnirl-vi", 100),
        ("bnirl-rtdp", 100),
        ("bnirl-vi", 400),
        ("bnirl-rtdp", 400),
        ("bnirl-vi", 900),
        ("bnirl-rtdp", 900),
    ]
    assert merged["replaced"] == [{"method": "bnirl-rtdp", "states": 100, "by_part": 2}]
    rerun = json.loads(parts[2].read_text())["results"][0]
    # the later part's cell, not the first one's (with its agreement with the first part's BNIRL-VI)
    assert {k: v for k, v in merged["results"][1].items() if not k.startswith(("vi_", "loss_minus_vi"))} == rerun
    assert merged["results"][1]["vi_agreement_compared"] == 2
    assert merged["config"]["sizes"] == [100, 400, 900] and merged["config"]["complete"] is True
    text = md.read_text()
    assert text.count("| 10^2 | `bnirl-rtdp` | 2 |") == 1 and "| BNIRL, RTDP (paper) |" in text
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_a_missing_part_is_one_line_and_status_2(tmp_path: Path):
    proc = _bench("--merge", str(tmp_path / "nope.json"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "nope.json" in proc.stderr


def test_probe_plans_a_sample_of_one_demonstrations_candidates_under_each_configuration():
    proc = _bench(
        "--probe",
        "--sizes",
        "400",
        "--repeat",
        "1",
        "--candidates",
        "3",
        "--configs",
        "trial:stay-put,full:zero-outside",
    )
    assert proc.returncode == 0, proc.stderr
    p = json.loads(proc.stdout)["probe"]
    assert [(c["updates"], c["boundary"]) for c in p["configs"]] == [("trial", "stay-put"), ("full", "zero-outside")]
    for c in p["configs"]:
        assert p["sampled"] == len(c["runs"]) == min(3, p["candidates"])
        assert all(r["rounds"] >= 1 and 0 < r["sample_states"] <= 400 for r in c["runs"])
        mean_s = sum(r["seconds"] for r in c["runs"]) / len(c["runs"])
        assert c["extrapolated_planning_s"] == pytest.approx(mean_s * p["candidates"])
        assert c["time_ratio_to_first"] == pytest.approx(
            c["mean_s_per_candidate"] / p["configs"][0]["mean_s_per_candidate"]
        )
    bad = _bench("--probe", "--sizes", "400", "--configs", "trial:walls")
    assert bad.returncode == 2 and "walls" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


POOL_METHODS = "bnirl-rtdp,abbeel-rtdp"


def _run_part(tmp_path: Path, name: str, *args: str) -> Path:
    out = tmp_path / f"{name}.json"
    proc = _bench("--sizes", "100,400", "--out", str(out), *args)
    assert proc.returncode == 0, proc.stderr
    return out


def test_a_cell_run_in_parts_pools_to_the_statistics_of_one_run(tmp_path: Path):
    whole = _run_part(tmp_path, "whole", "--methods", POOL_METHODS, "--repeats", "4")
    first = _run_part(tmp_path, "first", "--methods", POOL_METHODS, "--repeats", "2")
    rest = _run_part(tmp_path, "rest", "--methods", POOL_METHODS, "--repeats", "2", "--first-repeat", "2")
    proc = _bench("--merge", str(rest), str(first))  # order of the files does not matter
    assert proc.returncode == 0, proc.stderr
    merged = json.loads(proc.stdout)
    assert merged["replaced"] == [] and len(merged["pooled"]) == 4
    one = {(r["method"], r["states"]): r for r in json.loads(whole.read_text())["results"]}
    for r in merged["results"]:
        ref = one[(r["method"], r["states"])]
        assert r["repeats"] == 4 and r["first_repeat"] == 0
        # the same demonstrations in the same order: every figure but the wall times agrees
        for key in (
            "policy_loss",
            "policy_loss_ci95",
            "policy_loss_median",
            "policy_loss_count",
            "policy_loss_count_ci95",
            "planner_loss",
            "planner_loss_ci95",
            "target_agreement",
            "target_distance_mean",
            "candidates_mean",
            "rounds_mean",
            "sample_states_mean",
            "grew_fraction",
        ):
            assert r[key] == pytest.approx(ref[key]), key
        if r["method"].startswith("abbeel"):
            assert r["planner_loss_mixture"] == pytest.approx(ref["planner_loss_mixture"])
        else:
            assert r["per_run"]["subgoals_sha1"] == ref["per_run"]["subgoals_sha1"]
        runs = r["per_run"]["run_seconds"]
        assert r["seconds"] == pytest.approx(sum(runs) / 4 + r["setup_seconds"])


def test_parallel_runs_in_another_file_are_checked_against_the_serial_ones(tmp_path: Path):
    serial = _run_part(tmp_path, "serial", "--methods", "bnirl-rtdp", "--repeats", "3")
    par = _run_part(
        tmp_path, "par", "--methods", "bnirl-rtdp-parallel", "--repeats", "2", "--first-repeat", "1", "--workers", "1"
    )
    proc = _bench("--merge", str(serial), str(par))
    assert proc.returncode == 0, proc.stderr
    cells = [r for r in json.loads(proc.stdout)["results"] if r["method"] == "bnirl-rtdp-parallel"]
    assert [(c["identical_to_serial"], c["identical_compared"]) for c in cells] == [(True, 2)] * 2
    # a tampered digest is a difference
    data = json.loads(par.read_text())
    data["results"][0]["per_run"]["subgoals_sha1"][1] = "0" * 40
    par.write_text(json.dumps(data))
    cells = [
        r
        for r in json.loads(_bench("--merge", str(serial), str(par)).stdout)["results"]
        if r["method"] == "bnirl-rtdp-parallel"
    ]
    assert [c["identical_to_serial"] for c in cells] == [False, True]


def test_parts_that_leave_a_gap_or_lack_per_run_figures_are_one_line_errors(tmp_path: Path):
    first = _run_part(tmp_path, "first", "--methods", "abbeel-rtdp", "--repeats", "1")
    third = _run_part(tmp_path, "third", "--methods", "abbeel-rtdp", "--repeats", "1", "--first-repeat", "2")
    proc = _bench("--merge", str(first), str(third))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "gap" in proc.stderr and "abbeel-rtdp at 100 states" in proc.stderr
    second = _run_part(tmp_path, "second", "--methods", "abbeel-rtdp", "--repeats", "1", "--first-repeat", "1")
    data = json.loads(second.read_text())
    for r in data["results"]:
        del r["per_run"]["planner_loss_mixture"]
    second.write_text(json.dumps(data))
    proc = _bench("--merge", str(first), str(second))
    assert proc.returncode == 2 and "mixture" in proc.stderr
    for r in data["results"]:  # a part of an earlier version: no per-run paper loss
        del r["per_run"]["planner_loss"]
    second.write_text(json.dumps(data))
    proc = _bench("--merge", str(first), str(second))
    assert proc.returncode == 2 and "planner_loss" in proc.stderr and "re-run" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
