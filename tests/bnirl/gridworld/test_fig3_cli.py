"""The Fig. 3 / Fig. 1 driver as a user runs it: a subprocess, JSON on stdout, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bnirl.gridworld.benchmark import BenchConfig, run_benchmark
from bnirl.gridworld.fig3 import grid_shape, main
from bnirl.gridworld.methods import METHODS

ALL = ",".join(METHODS)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "bnirl.gridworld.fig3", *args], capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> tuple[dict, str, Path]:
    """One fresh-process sweep of every method, with a plot."""
    plot = tmp_path_factory.mktemp("fig3") / "fig3.png"
    proc = _run(
        "--sizes",
        "100,400",
        "--methods",
        ALL,
        "--repeats",
        "2",
        "--seed",
        "3",
        "--workers",
        "2",
        "--plot",
        str(plot),
        "--out",
        str(plot.with_suffix(".json")),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), proc.stderr, plot  # exactly one JSON object


def test_out_file_holds_the_stdout_object_and_per_run_records(sweep):
    out, _, plot = sweep
    saved = json.loads(plot.with_suffix(".json").read_text())
    assert saved == out and saved["config"]["complete"] is True
    for r in out["results"]:
        runs = r["per_run"]
        assert len(runs["policy_loss"]) == len(runs["run_seconds"]) == r["repeats"]
        assert sum(runs["policy_loss"]) / r["repeats"] == pytest.approx(r["policy_loss"])
        assert max(runs["run_seconds"]) + r["setup_seconds"] == pytest.approx(r["seconds_max"])


def test_progress_is_reported_after_every_repeat_with_the_repeats_so_far():
    cfg = BenchConfig(shapes=[(10, 10), (20, 10)], methods=["bnirl-vi", "bnirl-rtdp"], repeats=2)
    seen = []
    final = run_benchmark(
        cfg, lambda msg: None, progress=lambda o: seen.append([(c.states, len(c.runs)) for c in o.cells])
    )
    assert len(seen) == 8  # 2 sizes x 2 methods x 2 repeats
    assert seen[0] == [(100, 1)] and seen[1] == [(100, 2)] and seen[2] == [(100, 2), (100, 1)]
    assert seen[-1] == [(c.states, 2) for c in final.cells] == [(100, 2), (100, 2), (200, 2), (200, 2)]


def test_every_method_and_size_reports_the_protocol_fields(sweep):
    out, err, _ = sweep
    res = out["results"]
    assert {(r["method"], r["states"]) for r in res} == {(m, n) for m in METHODS for n in (100, 400)}
    for r in res:
        assert r["repeats"] == 2
        assert 0.0 <= r["policy_loss"] <= 1.0 and r["peak_mb"] > 0
        lo, hi = r["policy_loss_ci95"]
        assert 0.0 <= lo <= r["policy_loss"] <= hi <= 1.0
        assert r["seconds_min"] <= r["seconds_median"] <= r["seconds_max"]
        assert (r["policy_loss_count"] == 0) == (r["policy_loss"] == 0)
        assert ("rounds_mean" in r) == METHODS[r["method"]].uses_rtdp
        if "rounds_mean" in r:
            assert r["rounds_mean"] >= 1 and r["sample_states_mean"] <= r["states"]
    assert out["config"]["repeats"] == 2 and out["config"]["tie_tol"] == 0.01
    assert "repeat 2/2" in err and "[abbeel-rtdp-farfield]" in err


def test_reported_time_covers_the_set_up_a_fresh_run_pays(sweep):
    out, _, _ = sweep
    table_s = out["config"]["farfield_table_seconds"]
    assert table_s > 0 and out["config"]["jit_warmup_seconds"] > 0
    for r in out["results"]:
        method = METHODS[r["method"]]
        assert r["seconds"] == pytest.approx(r["run_seconds"] + r["setup_seconds"])
        assert r["seconds_min"] >= r["setup_seconds"]  # every run carries the one-off cost
        if method.planner == "rtdp-farfield":
            assert r["setup_seconds"] == table_s  # the far-field table build, counted
        elif method.parallel:
            assert r["setup_seconds"] > 0  # starting the worker pool
        else:
            assert r["setup_seconds"] == 0.0


def test_parallel_runs_equal_serial_and_the_plot_is_written(sweep):
    out, _, plot = sweep
    res = out["results"]
    serial = {r["states"]: r["policy_loss"] for r in res if r["method"] == "bnirl-rtdp"}
    for r in res:
        if r["method"] == "bnirl-rtdp-parallel":
            assert r["identical_to_serial"] is True and r["policy_loss"] == serial[r["states"]]
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot.stat().st_mode & 0o044  # readable by others, like any written file
    assert not list(plot.parent.glob(".gridworld-*"))  # no temp file left behind


def test_figure1_shows_the_sample_set_growing(tmp_path: Path, capsys):
    png = tmp_path / "fig1.png"
    assert main(["--figure1", str(png), "--json"]) == 0
    fig = json.loads(capsys.readouterr().out)["figure1"]
    assert fig["grid"] == "40x40" and fig["converged"]
    assert fig["boundary"] in ("stay-put", "zero-outside") and isinstance(fig["seeds_tried"], int)
    sizes = fig["sizes"]
    assert len(sizes) == fig["rounds"] and all(b > a for a, b in zip(sizes, sizes[1:], strict=False))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_methods_that_cannot_run_are_reported_as_skipped(capsys):
    assert (
        main(
            [
                "--sizes",
                "2500",
                "--methods",
                "bnirl-vi,abbeel-vi,bnirl-rtdp",
                "--repeats",
                "1",
                "--max-memory-mb",
                "0.01",
                "--json",
            ]
        )
        == 0
    )
    res = {r["method"]: r for r in json.loads(capsys.readouterr().out)["results"]}
    for m in ("bnirl-vi", "abbeel-vi"):
        assert res[m]["skipped"] is True and "too large" in res[m]["reason"]
    assert "skipped" not in res["bnirl-rtdp"]
    assert main(["--sizes", "2500", "--methods", "bnirl-vi", "--repeats", "1", "--budget-s", "1e-6", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)["results"][0]
    assert r["skipped"] is True and "too slow" in r["reason"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--sizes", "100,abc"], "--sizes"),
        (["--methods", "bnirl-vi,magic"], "magic"),
        (["--repeats", "0"], "--repeats"),
        (["--sizes", "97"], "aspect"),
        (["--plot", "out.svg"], "png"),
        (["--figure1", "/nonexistent-dir/f.png"], "does not exist"),
        (["--tie-tol", "1.5"], "--tie-tol"),
        (["--sizes", "100", "--demo-length", "50"], "--demo-length"),
        (["--out", "results.txt"], "JSON"),
        (["--cell-budget-s", "0"], "--cell-budget-s"),
        (["--first-repeat", "-1"], "--first-repeat"),
        (["--out", "/nonexistent-dir/r.json"], "does not exist"),
    ],
)
def test_bad_usage_exits_2_with_one_line(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_unknown_option_is_bad_usage(capsys):
    assert main(["--frobnicate"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "--frobnicate" in out.err


def test_gcs_bench_gridworld_runs_the_driver():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation.cli.main",
            "bench",
            "gridworld",
            "--sizes",
            "100",
            "--methods",
            "bnirl-rtdp",
            "--repeats",
            "1",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["results"][0]["method"] == "bnirl-rtdp"


def test_grid_shapes_have_exactly_the_requested_states():
    for n in (100, 1000, 10_000, 100_000, 1_000_000):
        w, h = grid_shape(n)
        assert w * h == n and w >= h and w / h <= 16


def test_parallel_method_on_a_dask_scheduler(capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0, dashboard_address=None
    ) as cluster:
        rc = main(
            [
                "--sizes",
                "400",
                "--methods",
                "bnirl-rtdp,bnirl-rtdp-parallel",
                "--repeats",
                "2",
                "--scheduler",
                cluster.scheduler_address,
                "--json",
            ]
        )
    assert rc == 0
    res = {r["method"]: r for r in json.loads(capsys.readouterr().out)["results"]}
    par = res["bnirl-rtdp-parallel"]
    assert par["engine"] == "dask.distributed" and par["workers"] == 2
    assert par["identical_to_serial"] is True
    assert par["policy_loss"] == res["bnirl-rtdp"]["policy_loss"]


def test_cell_budget_stops_a_method_after_the_repeat_that_spends_it(capsys):
    assert (
        main(
            [
                "--sizes",
                "100",
                "--methods",
                "bnirl-vi,bnirl-rtdp",
                "--repeats",
                "3",
                "--cell-budget-s",
                "1e-9",
                "--json",
            ]
        )
        == 0
    )
    for r in json.loads(capsys.readouterr().out)["results"]:
        assert r["repeats"] == 1 and len(r["per_run"]["policy_loss"]) == 1
        assert "stopped after 1 of 3 repeats" in r["note"] and "--cell-budget-s" in r["note"]
