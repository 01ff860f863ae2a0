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
* ``box``: the box evaluation flights (:mod:`groundstation.testing.box_flights`: ArduCopter waypoint navigation,
  a hover at the last waypoint, RTL or LAND; ``--box-seeds`` evaluation seeds from 1000, never the tuning seeds
  0-99), each as its onboard DataFlash log and its 1-2 Hz telemetry log, scored apart as a pilot reads them
  (:mod:`groundstation.testing.score3d`): the share of flights where every reached waypoint has a subgoal at most
  2 m beyond the log's own track's closest approach horizontally and within 2 m vertically, holds of 5 s or more
  found, at most waypoints + 3 subgoals, the extras labelled by ``kind``.
* ``joint``: ``--joint-seeds`` box cases flown twice in one log, the two flights learned together; the share of
  logs whose one set of subgoals finds every reached waypoint of both flights.
* ``joint_speed``: ``--joint-flights`` 30-minute flights of one route (one ``.tlog`` each) learned together by one
  fresh ``gcs learn --joint --json`` process, caches warm.

Usage: ``python benchmarks/bench_learn3d.py [--logs 100] [--distinct 10] [--missions 20] [--box-seeds 60]
[--joint-seeds 20] [--joint-flights 10] [--skip PARTS] [--quick]``.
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


def thirty_minute_rows(seed: int, minutes: float = 30.0, flight_seed: int | None = None):
    """A mission flown lap after lap in one flight until the log is ``minutes`` long (10 Hz rows); the mission is
    drawn from ``seed``, the flight (gusts, GPS) from ``flight_seed`` (default ``seed``)."""
    from groundstation.testing import synthetic3d as s3

    rng = np.random.default_rng(seed)
    wps = s3.random_mission(rng)
    laps = 8
    flight_seed = seed if flight_seed is None else flight_seed
    while True:
        rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=laps), np.random.default_rng(flight_seed))
        if rows.t_s[-1] >= minutes * 60.0:
            break
        laps = int(np.ceil(laps * minutes * 60.0 / rows.t_s[-1])) + 1
    keep = rows.t_s < minutes * 60.0  # trimmed to length: the log ends in flight, as one cut by a full card would
    return dataclasses.replace(
        rows, **{k: getattr(rows, k)[keep] for k in ("t_s", "armed", "pose", "vel", "roll_pitch", "flight")}
    )


def timed_process(path: Path | list[Path], env: dict[str, str], options: tuple[str, ...] = ()) -> dict:
    """Learn one file (or several, with ``options``) in a fresh process; wall, CPU and peak RSS from outside, the
    JSON from inside."""
    paths = [str(p) for p in (path if isinstance(path, list) else [path])]
    command = [*GCS_LEARN, *paths] if not options else [*GCS_LEARN[:-1], *options, *paths]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True, env=env, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    if options:
        (out,) = results
        return {
            "wall_s": round(wall, 3),
            "cpu_s": round((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), 3),
            "peak_rss_mb": round(after.ru_maxrss / 1024.0, 1),
            "files": len(paths),
            "flights": len(out["flights"]),
            "fitting": sum(f["fits"] for f in out["flights"]),
            "observations": out["observations"],
            "candidates": out["candidates"],
            "subgoals": len(out["subgoals"]),
            "in_process_s": out["timing_s"],
        }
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


def joint_speed(tmp: Path, flights: int) -> dict:
    """``flights`` 30-minute flights of one route (one mission, each flight its own gusts and GPS wander), one
    ``.tlog`` each, learned together by one fresh ``gcs learn --joint --json`` process (caches warm)."""
    from groundstation.testing import synthetic3d_files as f3

    paths = [f3.write_tlog(thirty_minute_rows(0, flight_seed=500 + k), tmp / f"joint{k}.tlog") for k in range(flights)]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    timed_process(paths[:2], env, ("--joint", "--json"))  # caches warm
    return timed_process(paths, env, ("--joint", "--json"))


def box_scores(tmp: Path, seeds: list[int]) -> dict:
    """The box evaluation flights (:mod:`groundstation.testing.box_flights`, evaluation seeds only) scored as a
    pilot reads them (:mod:`groundstation.testing.score3d`), onboard and telemetry logs apart."""
    from groundstation.testing import box_flights as bf
    from groundstation.testing.box_eval import LOGS, score_case
    from groundstation.testing.score3d import summarise

    assert not set(seeds) & set(bf.TUNING_SEEDS), "evaluation seeds must not be tuning seeds"
    scores: dict[str, list] = {log: [] for log in LOGS}
    misses: list[dict] = []
    for seed in seeds:
        case_dir = tmp / f"box{seed}"
        case_dir.mkdir()
        for log_score in score_case(bf.draw_case(seed), case_dir):
            scores[log_score.log] += log_score.scores
            for k, s in enumerate(log_score.scores):
                if not s.meets_target:
                    misses.append({"seed": seed, "log": log_score.log, "flight": k + 1, **s.as_json()})
    out: dict = {"seeds": f"{seeds[0]}-{seeds[-1]}", "cases": len(seeds)}
    out |= {log: summarise(scores[log]) for log in LOGS}
    out["all"] = summarise(scores["onboard"] + scores["telemetry"])
    out["misses"] = misses
    return out


def joint_scores(tmp: Path, seeds: list[int]) -> dict:
    """``--joint`` over two flights of one route (a box case flown twice, evaluation seeds): the share of logs
    whose one set of subgoals finds every reached waypoint of both flights (the first target for each)."""
    from groundstation.testing import box_flights as bf
    from groundstation.testing.box_eval import LOGS, score_joint_case

    assert not set(seeds) & set(bf.TUNING_SEEDS), "evaluation seeds must not be tuning seeds"
    ok: dict[str, list[bool]] = {log: [] for log in LOGS}
    misses: list[dict] = []
    for seed in seeds:
        case_dir = tmp / f"joint{seed}"
        case_dir.mkdir()
        for log_score in score_joint_case(bf.draw_case(seed, flights=2), case_dir):
            both = all(s.all_found for s in log_score.scores) and len(log_score.scores) == 2
            ok[log_score.log].append(both)
            if not both:
                misses.append({"seed": seed, "log": log_score.log, "flights": [s.as_json() for s in log_score.scores]})
    out: dict = {"seeds": f"{seeds[0]}-{seeds[-1]}", "cases": len(seeds)}
    for log in LOGS:
        out[log] = {"logs": len(ok[log]), "both_flights_all_waypoints_found": round(float(np.mean(ok[log])), 4)}
    out["misses"] = misses
    return out


def main() -> None:
    """Run the parts asked for and print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=100)
    parser.add_argument("--distinct", type=int, default=10)
    parser.add_argument("--missions", type=int, default=20)
    parser.add_argument("--box-seeds", type=int, default=60, help="box evaluation seeds (from 1000)")
    parser.add_argument("--joint-seeds", type=int, default=20, help="box evaluation seeds flown twice (from 1000)")
    parser.add_argument("--joint-flights", type=int, default=10, help="30-minute flights learned together")
    parser.add_argument("--quick", action="store_true", help="4 pool logs, 4 missions, 4 box seeds, 2 joint seeds")
    parser.add_argument(
        "--skip", default="", help="comma-separated parts to skip: single,pool,accuracy,box,joint,joint_speed"
    )
    args = parser.parse_args()
    if args.quick:
        args.logs, args.distinct, args.missions, args.box_seeds, args.joint_seeds = 4, 2, 4, 4, 2
    skip = set(filter(None, args.skip.split(",")))
    out: dict = {"benchmark": "learn3d", "cpu_count": os.cpu_count(), "load_average": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for name, part in (
            ("single", lambda: single(tmp)),
            ("pool", lambda: pool(tmp, args.logs, args.distinct)),
            ("accuracy", lambda: accuracy(tmp, args.missions)),
            ("box", lambda: box_scores(tmp, list(range(1000, 1000 + args.box_seeds)))),
            ("joint", lambda: joint_scores(tmp, list(range(1000, 1000 + args.joint_seeds)))),
            ("joint_speed", lambda: joint_speed(tmp, args.joint_flights)),
        ):
            if name not in skip:
                print(f"bench_learn3d: {name}...", file=sys.stderr, flush=True)
                out[name] = part()
    out["load_average_after"] = os.getloadavg()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
