"""Benchmark: 3-D learning from flight logs: a 30-minute log, a batch of logs on a 2-process pool, and accuracy.

* ``single``: a 30-minute ArduCopter-like log at 10 Hz (18,000 rows: a mission flown lap after lap, from
  :mod:`groundstation.testing.synthetic3d`), written as a ``.tlog``, a DataFlash ``.bin`` and a 3-D CSV; each is
  learned by a fresh ``gcs learn FILE --jsonl`` process (imports, reading, learning: the whole process), timed
  from outside (wall and CPU) with its peak resident memory. The on-disk caches (the compiled controller, numba's
  sampler) are warm, as after the first run on a machine; ``cold_cache_s`` is that first run, in a fresh cache dir.
* ``pool``: ``--logs`` such logs learned on a local 2-process pool (each worker single-threaded) by
  :func:`groundstation.learning.batch.run_jobs`, what ``gcs learn DIR --workers 2`` runs; throughput in logs and
  samples (log rows) per second; ``--distinct`` different logs are generated and cycled through.
* ``accuracy``: ``--missions`` generated missions (5 waypoints and a vertical leg), 2 flights of 2 laps each,
  wind gusts, GPS wander, corner cuts; per flight, the waypoints matched by a learned subgoal within 10 m
  horizontally and 3 m vertically, the subgoals beyond the waypoints, and those matching no waypoint.

Usage: ``python benchmarks/bench_learn3d.py [--logs 100] [--distinct 10] [--missions 20] [--quick]``.
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GCS_LEARN = [sys.executable, "-m", "groundstation.cli.main", "learn", "--jsonl"]


def thirty_minute_rows(seed: int, minutes: float = 30.0):
    """A mission flown lap after lap in one flight until the log is ``minutes`` long (10 Hz rows)."""
    from groundstation.testing import synthetic3d as s3

    rng = np.random.default_rng(seed)
    wps = s3.random_mission(rng)
    laps = 8
    while True:
        rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=laps), np.random.default_rng(seed))
        if rows.t_s[-1] >= minutes * 60.0:
            break
        laps = int(np.ceil(laps * minutes * 60.0 / rows.t_s[-1])) + 1
    keep = rows.t_s < minutes * 60.0  # trimmed to length: the log ends in flight, as one cut by a full card would
    return dataclasses.replace(
        rows, **{k: getattr(rows, k)[keep] for k in ("t_s", "armed", "pose", "vel", "roll_pitch", "flight")}
    )


def timed_process(path: Path, env: dict[str, str]) -> dict:
    """Learn one file in a fresh process; wall, CPU and peak RSS from outside, the JSON from inside."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([*GCS_LEARN, str(path)], capture_output=True, text=True, env=env, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    return {
        "wall_s": round(wall, 3),
        "cpu_s": round((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), 3),
        "peak_rss_mb": round(after.ru_maxrss / 1024.0, 1),
        "flights": len(results),
        "observations": sum(r["observations"] for r in results),
        "candidates": [r["candidates"] for r in results],
        "subgoals": [len(r["subgoals"]) for r in results],
        "in_process_s": results[0]["timing_s"],
    }


def single(tmp: Path) -> dict:
    """The 30-minute log in each format, learned by a fresh process."""
    from groundstation.testing import synthetic3d_files as f3

    rows = thirty_minute_rows(0)
    files = {
        "tlog": f3.write_tlog(rows, tmp / "30min.tlog"),
        "bin": f3.write_dataflash(rows, tmp / "30min.bin"),
        "csv": f3.write_csv3d(rows, tmp / "30min.csv"),
    }
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    out: dict = {"log_rows": int(rows.t_s.shape[0]), "log_minutes": round(float(rows.t_s[-1]) / 60.0, 1)}
    cold_env = {**env, "BNIRL_GCS_CACHE": str(tmp / "cold-cache"), "NUMBA_CACHE_DIR": str(tmp / "cold-numba")}
    out["cold_cache_s"] = timed_process(files["tlog"], cold_env)["wall_s"]
    timed_process(files["tlog"], env)  # warm the default caches
    for kind, path in files.items():
        out[kind] = timed_process(path, env)
        out[kind]["file_mb"] = round(path.stat().st_size / 1e6, 1)
    return out


def pool(tmp: Path, logs: int, distinct: int) -> dict:
    """``logs`` 30-minute logs on a 2-process pool (``gcs learn``'s batch runner)."""
    from groundstation.learning.batch import LearnJob, run_jobs
    from groundstation.testing import synthetic3d_files as f3

    made = [(thirty_minute_rows(100 + k), tmp / f"pool{k}.tlog") for k in range(distinct)]
    rows_per_log = [int(rows.t_s.shape[0]) for rows, _ in made]
    paths = [str(f3.write_tlog(rows, path)) for rows, path in made]
    jobs = [LearnJob(paths[k % distinct]) for k in range(logs)]
    run_jobs(jobs[:2], workers=2)  # caches warm (a separate pool: start-up is timed below)
    t0 = time.perf_counter()
    outcomes = run_jobs(jobs, workers=2)
    wall = time.perf_counter() - t0
    samples = sum(rows_per_log[k % distinct] for k in range(logs))
    return {
        "logs": logs,
        "distinct_logs": distinct,
        "flights": sum(len(o.lines) for o in outcomes),
        "refused": sum(o.refusal is not None for o in outcomes),
        "processes": 2,
        "wall_s_with_pool_start": round(wall, 2),
        "log_rows": samples,
        "logs_per_s": round(logs / wall, 3),
        "samples_per_s": round(samples / wall, 0),
    }


def accuracy(tmp: Path, missions: int, settings=None) -> dict:
    """Waypoints matched (10 m horizontally, 3 m vertically) and extra subgoals per generated flight."""
    from groundstation.frames import FRAME_3D
    from groundstation.learning.pipeline import LearnSettings, learn_file
    from groundstation.testing import synthetic3d as s3
    from groundstation.testing import synthetic3d_files as f3

    settings = settings or LearnSettings.for_frame(FRAME_3D)

    matched, total, beyond, unmatched, errors_h, errors_v, raw_ok = 0, 0, [], [], [], [], []
    for seed in range(missions):
        rng = np.random.default_rng(seed)
        wps = s3.random_mission(rng)
        rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=2, flights=2), rng)
        faults = f3.LogFaults(no_fix_s=20.0, duplicate_link=seed % 2 == 1, reboot_before=(2,) if seed % 3 == 0 else ())
        for result in learn_file(f3.write_tlog(rows, tmp / f"acc{seed}.tlog", faults), settings):
            raw_ok.append(result.posterior.n_partitions == len(result.subgoals))
            sg = np.array([[s.north_m, s.east_m, s.up_m] for s in result.subgoals])
            dh = np.hypot(sg[:, None, 0] - wps[None, :, 0], sg[:, None, 1] - wps[None, :, 1])
            dv = np.abs(sg[:, None, 2] - wps[None, :, 2])
            ok = (dh <= 10.0) & (dv <= 3.0)
            matched += int(ok.any(axis=0).sum())
            total += len(wps)
            beyond.append(len(sg) - len(wps))
            unmatched.append(int((~ok.any(axis=1)).sum()))
            best = np.argmin(dh + 3.0 * dv, axis=0)
            errors_h += [float(dh[b, w]) for w, b in enumerate(best)]
            errors_v += [float(dv[b, w]) for w, b in enumerate(best)]
    return {
        "flights": len(beyond),
        "waypoints": total,
        "matched": matched,
        "match_rate": round(matched / total, 4),
        "raw_mode_equals_postprocessed": {"flights": int(sum(raw_ok)), "rate": round(float(np.mean(raw_ok)), 4)},
        "subgoals_beyond_waypoints_per_flight": {"mean": round(float(np.mean(beyond)), 2), "max": int(max(beyond))},
        "subgoals_matching_no_waypoint_per_flight": {
            "mean": round(float(np.mean(unmatched)), 2),
            "max": int(max(unmatched)),
        },
        "nearest_subgoal_error_m": {
            "horizontal_median": round(float(np.median(errors_h)), 2),
            "horizontal_p95": round(float(np.percentile(errors_h, 95)), 2),
            "vertical_median": round(float(np.median(errors_v)), 2),
            "vertical_p95": round(float(np.percentile(errors_v, 95)), 2),
        },
    }


def main() -> None:
    """Run the parts asked for and print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=100)
    parser.add_argument("--distinct", type=int, default=10)
    parser.add_argument("--missions", type=int, default=20)
    parser.add_argument("--quick", action="store_true", help="4 pool logs, 4 missions")
    parser.add_argument("--skip", default="", help="comma-separated parts to skip: single,pool,accuracy")
    args = parser.parse_args()
    if args.quick:
        args.logs, args.distinct, args.missions = 4, 2, 4
    skip = set(filter(None, args.skip.split(",")))
    out: dict = {"benchmark": "learn3d", "cpu_count": os.cpu_count(), "load_average": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for name, part in (
            ("single", lambda: single(tmp)),
            ("pool", lambda: pool(tmp, args.logs, args.distinct)),
            ("accuracy", lambda: accuracy(tmp, args.missions)),
        ):
            if name not in skip:
                print(f"bench_learn3d: {name}...", file=sys.stderr, flush=True)
                out[name] = part()
    out["load_average_after"] = os.getloadavg()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
