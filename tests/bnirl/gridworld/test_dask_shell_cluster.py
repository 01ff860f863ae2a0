"""The parallel method on a Dask cluster started the way a user starts one: ``dask scheduler`` and
``dask worker --nworkers 2`` as separate processes (not an in-process LocalCluster)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bnirl.gridworld.fig3 import main

distributed = pytest.importorskip("distributed")

START_S = 90.0


def _dask_cli() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("dask")
    if found is None:
        pytest.skip("the dask command is not installed")
    return [found]


def _wait_for_file(path: Path, procs: list[subprocess.Popen]) -> None:
    deadline = time.monotonic() + START_S
    while not path.exists() or not path.read_text().strip():
        if any(p.poll() is not None for p in procs):
            raise AssertionError("a dask process exited before the scheduler file was written")
        if time.monotonic() > deadline:
            raise AssertionError("the scheduler did not write its file in time")
        time.sleep(0.2)


@pytest.mark.timeout(600)
def test_parallel_rows_on_a_scheduler_and_two_worker_processes_started_from_the_shell(tmp_path, capsys):
    cli = _dask_cli()
    sched_file = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen] = []
    logs = [open(tmp_path / name, "w") for name in ("scheduler.log", "workers.log")]  # noqa: SIM115
    try:
        procs.append(
            subprocess.Popen(
                [*cli, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
                + ["--scheduler-file", str(sched_file)],
                stdout=logs[0],
                stderr=subprocess.STDOUT,
            )
        )
        _wait_for_file(sched_file, procs)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(
            subprocess.Popen(
                [*cli, "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
                stdout=logs[1],
                stderr=subprocess.STDOUT,
            )
        )
        with distributed.Client(address, timeout=START_S) as client:
            client.wait_for_workers(2, timeout=START_S)
            pids = set(client.run(lambda: __import__("os").getpid()).values())
        assert len(pids) == 2  # two worker processes, not threads of one
        rc = main(
            [
                "--sizes",
                "400",
                "--methods",
                "bnirl-rtdp,bnirl-rtdp-parallel",
                "--repeats",
                "2",
                "--scheduler",
                address,
                "--json",
            ]
        )
        assert rc == 0
        res = {r["method"]: r for r in json.loads(capsys.readouterr().out)["results"]}
        par, serial = res["bnirl-rtdp-parallel"], res["bnirl-rtdp"]
        assert par["engine"] == "dask.distributed" and par["workers"] == 2
        assert par["identical_to_serial"] is True and par["identical_compared"] == 2
        assert par["per_run"]["subgoals_sha1"] == serial["per_run"]["subgoals_sha1"]
        assert par["policy_loss"] == serial["policy_loss"]
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for fh in logs:
            fh.close()
