"""The Fig. 3 benchmark driver as a user runs it: a subprocess, JSON on stdout, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bnirl.gridworld.fig3 import grid_shape, main

ALL = "bnirl-vi,abbeel-vi,bnirl-rtdp,abbeel-rtdp,bnirl-rtdp-parallel"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bnirl.gridworld.fig3", *args],
                          capture_output=True, text=True, timeout=300)


def test_json_run_with_plot(tmp_path: Path):
    plot = tmp_path / "fig3.png"
    proc = _run("--sizes", "100,400", "--methods", ALL, "--repeats", "2", "--seed", "3",
                "--workers", "2", "--plot", str(plot), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)  # exactly one JSON object
    res = out["results"]
    assert {(r["method"], r["states"]) for r in res} == {
        (m, n) for m in ALL.split(",") for n in (100, 400)}
    for r in res:
        assert r["repeats"] == 2
        assert r["seconds"] > 0 and 0.0 <= r["policy_loss"] <= 1.0 and r["peak_mb"] > 0
    par = [r for r in res if r["method"] == "bnirl-rtdp-parallel"]
    assert all(r["identical_to_serial"] for r in par)
    serial = {r["states"]: r["policy_loss"] for r in res if r["method"] == "bnirl-rtdp"}
    assert all(r["policy_loss"] == serial[r["states"]] for r in par)
    assert "repeat 2/2" in proc.stderr and "[abbeel-rtdp]" in proc.stderr
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot.stat().st_mode & 0o044  # readable by others, like any written file
    assert not list(tmp_path.glob(".fig3-*"))  # no temp file left behind


def test_methods_that_cannot_run_are_reported_as_skipped():
    proc = _run("--sizes", "2500", "--methods", "bnirl-vi,abbeel-vi,bnirl-rtdp", "--repeats", "1",
                "--max-memory-mb", "0.01", "--json")
    assert proc.returncode == 0, proc.stderr
    res = {r["method"]: r for r in json.loads(proc.stdout)["results"]}
    for m in ("bnirl-vi", "abbeel-vi"):
        assert res[m]["skipped"] is True and "too large" in res[m]["reason"]
    assert "skipped" not in res["bnirl-rtdp"]
    proc = _run("--sizes", "2500", "--methods", "bnirl-vi", "--repeats", "1", "--budget-s", "1e-6",
                "--json")
    r = json.loads(proc.stdout)["results"][0]
    assert r["skipped"] is True and "too slow" in r["reason"]


@pytest.mark.parametrize("args, message", [
    (["--sizes", "100,abc"], "--sizes"),
    (["--methods", "bnirl-vi,magic"], "magic"),
    (["--repeats", "0"], "--repeats"),
    (["--sizes", "97"], "aspect"),
    (["--plot", "out.svg"], "png"),
    (["--sizes", "100", "--demo-length", "50"], "--demo-length"),
])
def test_bad_usage_exits_2_with_one_line(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_unknown_option_is_bad_usage():
    proc = _run("--frobnicate")
    assert proc.returncode == 2 and proc.stdout == ""


def test_grid_shapes_have_exactly_the_requested_states():
    for n in (100, 1000, 10_000, 100_000, 1_000_000):
        w, h = grid_shape(n)
        assert w * h == n and w >= h and w / h <= 16


def test_parallel_method_on_a_dask_scheduler(capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=None) as cluster:
        rc = main(["--sizes", "400", "--methods", "bnirl-rtdp,bnirl-rtdp-parallel", "--repeats", "2",
                   "--scheduler", cluster.scheduler_address, "--json"])
    assert rc == 0
    res = {r["method"]: r for r in json.loads(capsys.readouterr().out)["results"]}
    par = res["bnirl-rtdp-parallel"]
    assert par["engine"] == "dask.distributed" and par["workers"] == 2
    assert par["identical_to_serial"] is True
    assert par["policy_loss"] == res["bnirl-rtdp"]["policy_loss"]
