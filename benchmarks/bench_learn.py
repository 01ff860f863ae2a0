"""Benchmark: learning time and memory from 500 to 72,000 samples, against a straightforward reference.

For each size a hand-held demonstration of 8 scattered stations visited in
random order (:func:`groundstation.testing.handheld.long_task`; 72,000 samples
is an hour at 20 Hz, the stations visited about 860 times) is written as a
20 Hz CSV. Then, each in a fresh process:

* ``cli``: ``gcs learn FILE --json`` as a user runs it, whole-process wall time
  and peak resident memory (``os.wait4``), and whether every station was found
  (a learned subgoal within 5 cm); from 10,000 samples also ``cli.hugepage_advice_on``,
  the same with numpy's transparent-huge-page advice left on (``gcs`` turns it off);
* in-process: learned once cold (numba's start-up and the compiled-controller
  cache load are paid here; its raw-mode partitions, the best sample's before the
  polish, and the split-merge counts are reported) and ``--repeats`` times warm; where it fits
  (N <= 2000 by default), benchmarks/reference_bnirl.py runs on the same
  demonstration in the same process, and the ratio of the two (likelihood +
  sampling, warm) is reported.

``growth`` is each size's warm and whole-process time over the smallest size's.

``cold_start``: the start-up a user meets, the median (and all) of ``--cold-runs`` fresh processes'
whole-process wall time (and CPU time, less sensitive to a loaded machine) of ``gcs learn
missions/square.csv --json`` and of ``gcs --help`` (the ``gcs`` script next to this Python, else
``python -m groundstation.cli.main``).

Usage: ``python benchmarks/bench_learn.py [--sizes 500,1000,2000,5000,10000,20000,72000] [--repeats 3]
[--cold-runs 5] [--cold-only]``
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


RATE_HZ = 20.0
STATIONS = 8
HUGEPAGE_COMPARE_MIN = 10_000
"""From this size on, ``cli`` is also run with numpy's transparent-huge-page advice on
(``NUMPY_MADVISE_HUGEPAGE=1``; ``gcs`` turns it off, see groundstation/cli/__init__.py)."""


def make_demo_csv(n_samples: int, path: Path, seed: int = 0) -> np.ndarray:
    """An 8-station random-order demonstration of ``n_samples`` at 20 Hz; returns its stations."""
    from groundstation.testing.handheld import Capture, generate, long_task

    capture = Capture(rate_hz=RATE_HZ, jitter=0.05, noise_m=0.0005, noise_rad=0.003, drop_fraction=0.0, dropouts=0)
    visits = max(4, round(n_samples / RATE_HZ / 4.2) + 4)  # about 4.2 s per visit
    task = long_task(np.random.default_rng(seed), STATIONS, visits)
    demo = generate(seed, task=task, capture=capture)
    data = demo.samples[:n_samples]
    path.write_text("t,y,z,theta\n" + "\n".join(f"{r[0]:.4f},{r[1]:.5f},{r[2]:.5f},{r[3]:.5f}" for r in data) + "\n")
    reached = [v for v, (arrive, _) in zip(task.visits, demo.visit_times_s, strict=True) if arrive <= data[-1, 0]]
    return task.stations[sorted(set(reached))]


def run_cli(path: Path, stations: np.ndarray, env: dict[str, str] | None = None) -> dict:
    """``gcs learn FILE --json`` in a fresh process: wall time, peak memory, stations found."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "groundstation.cli.main", "learn", str(path), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=None if env is None else {**os.environ, **env},
    )
    stdout = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    out = json.loads(stdout)
    learned = np.array([[s["y"], s["z"]] for s in out["subgoals"]]).reshape(-1, 2)
    found = [bool(learned.size and np.min(np.hypot(*(learned - st[:2]).T)) < 0.05) for st in stations]
    return {
        "wall_s": wall,
        "peak_rss_mb": usage.ru_maxrss / 1024.0,
        "subgoals": len(out["subgoals"]),
        "raw_partitions": out["raw_partitions"],
        "stations_found": f"{sum(found)}/{len(found)}",
        "timing_s": out["timing_s"],
    }


def gcs_command() -> list[str]:
    """How a user starts ``gcs``: the installed script if there is one beside this Python."""
    script = Path(sys.executable).with_name("gcs")
    return [str(script)] if script.exists() else [sys.executable, "-m", "groundstation.cli.main"]


def cold_start(runs: int) -> dict:
    """Whole-process wall time of fresh ``gcs learn missions/square.csv --json`` and ``gcs --help`` runs,
    interleaved so that both see the same load."""
    demo = HERE.parent / "missions" / "square.csv"
    walls: dict[str, list[float]] = {"learn_square_json_s": [], "help_s": []}
    cpu: dict[str, list[float]] = {k: [] for k in walls}
    for _ in range(runs):
        for key, args in (("learn_square_json_s", ["learn", str(demo), "--json"]), ("help_s", ["--help"])):
            t0 = time.perf_counter()
            proc = subprocess.Popen(gcs_command() + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            _, status, usage = os.wait4(proc.pid, 0)
            walls[key].append(time.perf_counter() - t0)
            cpu[key].append(usage.ru_utime + usage.ru_stime)
            if os.waitstatus_to_exitcode(status) != 0:
                raise RuntimeError(f"gcs {' '.join(args)} failed")
    return {
        "runs": runs,
        **{k: statistics.median(v) for k, v in walls.items()},
        "cpu_s": {k: statistics.median(v) for k, v in cpu.items()},
        "all_s": {k: [round(x, 3) for x in v] for k, v in walls.items()},
        "load_average_1min": os.getloadavg()[0],
    }


def one_size(n: int, repeats: int, reference_max: int) -> dict:
    """Measure one size in this process."""
    t_import = time.perf_counter()
    from groundstation.learning.pipeline import LearnSettings, learn_file

    import_s = time.perf_counter() - t_import
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "demo.csv"
        stations = make_demo_csv(n, path)
        cli = run_cli(path, stations)
        if n >= HUGEPAGE_COMPARE_MIN:  # side by side: the same run with numpy's huge-page advice left on
            cli["hugepage_advice_on"] = run_cli(path, stations, {"NUMPY_MADVISE_HUGEPAGE": "1"})
        settings = LearnSettings()
        (cold,) = learn_file(path, settings)
        warm = [learn_file(path, settings)[0] for _ in range(repeats)]
        out = {
            "samples": cold.demo.n,
            "cli": cli,
            "candidates": cold.candidates.g,
            "subgoals": len(cold.subgoals),
            "raw_partitions": cold.posterior.n_partitions,
            "sampled_partitions": cold.posterior.sampled_partitions,
            "split_merge_stats": list(cold.posterior.split_merge_stats),
            "import_s": import_s,
            "cold_s": cold.timing_s,
            "warm_s": {k: statistics.median(w.timing_s[k] for w in warm) for k in cold.timing_s},
        }
        out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        if n <= reference_max:
            sys.path.insert(0, str(HERE))
            from reference_bnirl import learn_reference

            ref = learn_reference(
                cold.demo.pose,
                cold.demo.vel,
                settings.effective_alpha,
                settings.eta,
                cold.posterior.trace_log_posterior.shape[0],
            )
            out["reference_s"] = ref
            out["speedup_vs_reference"] = ref["total"] / (out["warm_s"]["total"] - out["warm_s"]["ingest"])
            out["reference_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="500,1000,2000,5000,10000,20000,72000")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reference-max", type=int, default=2000)
    parser.add_argument("--cold-runs", type=int, default=5)
    parser.add_argument("--cold-only", action="store_true", help="only the cold-start figures")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    cold = cold_start(args.cold_runs)
    if args.cold_only:
        print(json.dumps({"benchmark": "learn", "cpu_count": os.cpu_count(), "cold_start": cold}, indent=1))
        return
    if args.one:
        print(json.dumps(one_size(args.one, args.repeats, args.reference_max)))
        return
    results = []
    for n in [int(s) for s in args.sizes.split(",")]:
        print(f"bench_learn: {n} samples...", file=sys.stderr, flush=True)
        proc = subprocess.run(
            [
                sys.executable,
                __file__,
                "--one",
                str(n),
                "--repeats",
                str(args.repeats),
                "--reference-max",
                str(args.reference_max),
            ],
            capture_output=True,
            text=True,
            check=True,
            env={
                **os.environ,
                "PYTHONHASHSEED": "0",  # in-process figures with the memory advice gcs uses
                "NUMPY_MADVISE_HUGEPAGE": os.environ.get("NUMPY_MADVISE_HUGEPAGE", "0"),
            },
        )
        results.append(json.loads(proc.stdout))
    base = results[0]
    growth = [
        {
            "samples": r["samples"],
            "warm_total": r["warm_s"]["total"] / base["warm_s"]["total"],
            "cli_wall": r["cli"]["wall_s"] / base["cli"]["wall_s"],
        }
        for r in results
    ]
    print(
        json.dumps(
            {
                "benchmark": "learn",
                "cpu_count": os.cpu_count(),
                "cold_start": cold,
                "results": results,
                "growth": growth,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
