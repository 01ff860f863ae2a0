"""``gcs teach``'s targets, measured as a user meets them. Prints one JSON object.

* ``lag``: a 2-minute demonstration streamed at 100 Hz in real time through the teach loop
  (:func:`groundstation.flight.teach.demonstrate`, what ``gcs teach`` runs on its pose stream), planar (a hand-held
  demonstration of 8 stations visited in random order, :func:`groundstation.testing.handheld.long_task`) and 3-D
  (a simulated ArduCopter-like flight's track, :mod:`groundstation.testing.synthetic3d`, interpolated to 100 Hz).
  For every published mode, the lag of the oldest pose new to it (arrival to publication); reported: at the end
  of the demonstration, the largest over its last 10 s and over all of it, the last update's time, and the time
  from the end to the learned result (the offline check included). Target: under 0.5 s at the end.
* ``loop``: ``gcs teach --demo missions/NAME.csv --yes --json`` on the bundled SITL in carried mode, ``--runs``
  times per demonstration, each a fresh process: the report's ``end_to_uploaded_s`` (end of the demonstration to
  the mission uploaded and verified) and ``end_to_takeoff_s`` (to the take-off command), medians; whether the
  stream's mode was the offline one and the flight reached every subgoal. Targets: 1.0 s and 1.5 s median.
* ``agreement``: the planar evaluation set (:data:`groundstation.testing.handheld.EVALUATION_SEEDS`) replayed as
  live streams, in process and without waiting: the samples fed in arrival order, an update every 0.25 s of the
  source's time (``gcs teach`` updates every 0.25 s of wall time), then the end. Reported: the share of streams
  whose own final mode is the offline one (same count and order, subgoals within 2 cm and 5 deg:
  ``streamed_is_offline``), and the share whose answer equals an independent ``gcs learn`` of the recording as
  written (``final_equals_offline``; target 95 %).

    python benchmarks/bench_teach.py [--part lag|loop|agreement]... [--runs N] [--seeds N] [--speedup K]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
STREAM_HZ = 100.0
DEMO_S = 120.0
UPDATE_EVERY_SOURCE_S = 0.25


# ---------------------------------------------------------------------------------------------- lag at 100 Hz


def planar_poses(seed: int = 7) -> list:
    """A 2-minute hand-held planar demonstration at 100 Hz, as world poses (east = y, up = z, roll = theta)."""
    from groundstation.flight.poses import WorldPose
    from groundstation.testing.handheld import Capture, generate, long_task

    capture = Capture(rate_hz=STREAM_HZ, jitter=0.05, noise_m=0.0005, noise_rad=0.003, drop_fraction=0.0, dropouts=0)
    task = long_task(np.random.default_rng(seed), 8, 40)
    demo = generate(seed, task=task, capture=capture)
    rows = demo.samples[demo.samples[:, 0] <= DEMO_S]
    return [WorldPose(float(t), 0.0, float(y), float(z), roll_rad=float(r), source="stdin") for t, y, z, r in rows]


def flight_poses(seed: int = 3) -> list:
    """A 2-minute 3-D flight's track (north, east, up, yaw) interpolated to 100 Hz, as world poses."""
    from groundstation.flight.poses import WorldPose
    from groundstation.testing.synthetic3d import FlightPlan, simulate_log

    waypoints = np.array([[60.0, 0.0, 15.0], [60.0, 60.0, 20.0], [0.0, 60.0, 25.0], [30.0, 30.0, 15.0]])
    rows = simulate_log(FlightPlan(waypoints=waypoints, laps=3), np.random.default_rng(seed))
    armed = np.flatnonzero(rows.armed)
    t = rows.t_s[armed[0] : armed[-1] + 1]
    pose = rows.pose[armed[0] : armed[-1] + 1]
    grid = np.arange(t[0], min(t[-1], t[0] + DEMO_S), 1.0 / STREAM_HZ)
    yaw = np.unwrap(pose[:, 3])
    cols = [np.interp(grid, t, pose[:, k]) for k in range(3)] + [np.interp(grid, t, yaw)]
    return [
        WorldPose(float(s - grid[0]), float(n), float(e), float(u), yaw_rad=float(y), source="stdin")
        for s, n, e, u, y in zip(grid, *cols, strict=True)
    ]


def measure_lag(name: str, poses: list) -> dict:
    """Stream ``poses`` at their own pace (real time) through the teach loop; the lag figures (module docstring)."""
    from groundstation.flight.teach import EndRules, demonstrate
    from groundstation.learning.pipeline import LearnSettings
    from groundstation.learning.streaming import warm_up

    frame = None
    warm_up(LearnSettings.for_frame(_frame_of(name)))
    items: queue.Queue = queue.Queue()
    t_source0 = poses[0].t_s

    def feed() -> None:
        t0 = time.perf_counter()
        for p in poses:
            time.sleep(max(0.0, t0 + (p.t_s - t_source0) - time.perf_counter()))
            items.put(("pose", p))
        items.put(("end", "end of input"))

    with tempfile.TemporaryDirectory() as tmp:
        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        shown = demonstrate(
            items,
            settings_for=LearnSettings.for_frame,
            demo_path=Path(tmp) / "demo.csv",
            raw_path=Path(tmp) / "raw.csv",
            rules=EndRules(still_s=0.0, until_text=None, silent_s=None),
            frame=frame,
        )
        t_learned = time.perf_counter()
        feeder.join()
    lags = [oldest for oldest, _newest in shown.lags_s]
    updates = shown.updates
    last_10_s = [lag for lag, u in zip(lags, updates, strict=True) if u.newest_t_s >= updates[-1].newest_t_s - 10.0]
    result = shown.finished.result if shown.finished is not None else None
    return {
        "frame": shown.frame.name,
        "samples": shown.samples,
        "stream_hz": STREAM_HZ,
        "demo_s": round(poses[-1].t_s - poses[0].t_s, 1),
        "updates": len(updates),
        "lag_end_s": round(lags[-1], 3),
        "lag_max_last_10_s": round(max(last_10_s), 3),
        "lag_max_s": round(max(lags), 3),
        "lag_p95_s": round(float(np.percentile(lags, 95)), 3),
        "last_update_s": round(updates[-1].update_s, 3),
        "observations_end": updates[-1].result.demo.n,
        "end_to_learned_s": round(t_learned - shown.end_wall_s, 3),
        "subgoals": None if result is None else len(result.subgoals),
        "streamed_is_offline": None if shown.finished is None else shown.finished.agreed,
    }


def _frame_of(name: str):
    from groundstation.frames import FRAME_3D, PLANAR

    return FRAME_3D if name == "3d" else PLANAR


# ---------------------------------------------------------------------------------------------- the whole loop


def run_loop(name: str, speedup: float) -> dict:
    """``gcs teach --demo missions/NAME.csv --yes --json`` in a fresh process on the bundled SITL."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "groundstation.cli.main", "teach", "--demo", str(MISSIONS / f"{name}.csv")]
            + ["--yes", "--json", "--speedup", str(speedup), "--out", str(Path(tmp) / f"{name}.csv")],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=tmp,
        )
        wall_s = time.perf_counter() - t0
    if proc.returncode != 0:
        return {"demo": name, "status": proc.returncode, "error": proc.stderr.strip().splitlines()[-1:]}
    out = json.loads(proc.stdout)
    teach = out["teach"]
    return {
        "demo": name,
        "status": 0,
        "wall_s": round(wall_s, 2),
        "end_to_learned_s": teach["end_to_learned_s"],
        "end_to_uploaded_s": teach["end_to_uploaded_s"],
        "end_to_takeoff_s": teach["end_to_takeoff_s"],
        "lag_max_s": teach["lag_max_s"],
        "updates": teach["updates"],
        "streamed_is_offline": teach["streamed_is_offline"],
        "all_subgoals_reached": bool(out.get("subgoals")) and all(s["reached"] for s in out["subgoals"]),
    }


def loop_figures(runs: list[dict]) -> dict:
    ok = [r for r in runs if r["status"] == 0]

    def median(key: str) -> float | None:
        return round(statistics.median(r[key] for r in ok), 3) if ok else None

    return {
        "runs": len(runs),
        "succeeded": len(ok),
        "end_to_uploaded_s_median": median("end_to_uploaded_s"),
        "end_to_uploaded_s_max": max((r["end_to_uploaded_s"] for r in ok), default=None),
        "end_to_takeoff_s_median": median("end_to_takeoff_s"),
        "end_to_takeoff_s_max": max((r["end_to_takeoff_s"] for r in ok), default=None),
        "streamed_is_offline": sum(bool(r["streamed_is_offline"]) for r in ok),
        "all_subgoals_reached": sum(r["all_subgoals_reached"] for r in ok),
        "per_run": runs,
    }


# ---------------------------------------------------------------------------------------------- agreement


def replay(seed: int) -> dict:
    """One evaluation demonstration replayed as a stream (module docstring), against ``gcs learn`` of its CSV."""
    from groundstation.frames import PLANAR
    from groundstation.ingest.planar import read_csv
    from groundstation.learning.pipeline import LearnSettings, learn_file
    from groundstation.learning.streaming import StreamingLearner, same_subgoals
    from groundstation.testing.handheld import generate

    samples = generate(seed).samples
    settings = LearnSettings.for_frame(PLANAR)
    learner = StreamingLearner(settings, "replay")
    t0 = time.perf_counter()
    next_update = samples[0, 0] + UPDATE_EVERY_SOURCE_S
    updates = 0
    for t_s, y, z, theta in samples:
        if t_s >= next_update:
            updates += learner.update() is not None
            next_update = t_s + UPDATE_EVERY_SOURCE_S
        learner.extend(float(t_s), (float(y), float(z), float(theta)))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"seed{seed}.csv"
        rows = "\n".join(",".join(repr(float(v)) for v in r) for r in samples)  # exact round trip
        path.write_text("t,y,z,theta\n" + rows + "\n")
        finished = learner.finish(read_csv(path))
        stream_s = time.perf_counter() - t0
        offline = learn_file(path, settings)[0]
    return {
        "seed": seed,
        "updates": updates,
        "stream_s": round(stream_s, 2),
        "streamed_is_offline": finished.agreed,
        "final_equals_offline": same_subgoals(finished.result, offline),
    }


def agreement_figures(seeds: list[int]) -> dict:
    rows = [replay(seed) for seed in seeds]
    n = len(rows)
    return {
        "demonstrations": n,
        "update_every_source_s": UPDATE_EVERY_SOURCE_S,
        "streamed_is_offline": round(sum(r["streamed_is_offline"] for r in rows) / n, 4),
        "final_equals_offline": round(sum(r["final_equals_offline"] for r in rows) / n, 4),
        "stream_s_median": round(statistics.median(r["stream_s"] for r in rows), 2),
        "differing_seeds": [r["seed"] for r in rows if not r["streamed_is_offline"]],
        "final_differing_seeds": [r["seed"] for r in rows if not r["final_equals_offline"]],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", action="append", choices=("lag", "loop", "agreement"))
    p.add_argument("--runs", type=int, default=3, help="gcs teach runs per missions/ demonstration")
    p.add_argument("--seeds", type=int, default=None, help="first N evaluation seeds (default all 240)")
    p.add_argument("--speedup", type=float, default=10.0, help="bundled SITL speed-up of the loop runs")
    args = p.parse_args()
    parts = args.part or ["lag", "loop", "agreement"]
    out: dict = {"cpus": os.cpu_count(), "load_avg_start": os.getloadavg()[0]}
    if "lag" in parts:
        out["lag"] = {"planar": measure_lag("planar", planar_poses()), "3d": measure_lag("3d", flight_poses())}
    if "loop" in parts:
        runs = [run_loop(name, args.speedup) for _ in range(args.runs) for name in ("square", "cluttered", "flip")]
        out["loop"] = loop_figures(runs)
    if "agreement" in parts:
        from groundstation.testing.handheld import EVALUATION_SEEDS

        seeds = list(EVALUATION_SEEDS)[: args.seeds]
        out["agreement"] = agreement_figures(seeds)
    out["load_avg_end"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
