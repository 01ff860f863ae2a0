"""Benchmark: demonstration file to landed flight, ``gcs fly missions/square.csv --speedup 20``.

Runs the command as a user would (a subprocess: Python start-up, imports,
learning, starting the bundled SITL, upload and verification, the flight at 20x,
landing and disarm, the report) ``--repeats`` times and reports the median wall
time with the breakdown the command itself reports.

Usage: ``python benchmarks/bench_fly.py [--demo missions/square.csv] [--speedup 20] [--repeats 3] [--3d]``.
``--3d``: a generated 3-D demonstration (``t,x,y,z,yaw`` CSV of an ArduCopter-like flight through three
waypoints 40-64 m apart with a 10 m climb, :mod:`groundstation.testing.synthetic3d`, seed 1), learned in 3-D
and flown on the bundled ``vehicle-sim --model quad3d``. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def write_demo_3d(path: Path) -> Path:
    """The 3-D demonstration of ``--3d`` (see the module docstring)."""
    import numpy as np

    from groundstation.testing.synthetic3d import FlightPlan, simulate_log
    from groundstation.testing.synthetic3d_files import write_csv3d

    waypoints = np.array([[40.0, 0.0, 15.0], [40.0, 50.0, 15.0], [0.0, 50.0, 25.0]])
    return write_csv3d(simulate_log(FlightPlan(waypoints=waypoints, laps=1), np.random.default_rng(1)), path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", default=str(ROOT / "missions" / "square.csv"))
    parser.add_argument("--speedup", default="20")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--3d", dest="three_d", action="store_true", help="fly a generated 3-D demonstration")
    args = parser.parse_args()
    keep = tempfile.TemporaryDirectory()
    if args.three_d:
        args.demo = str(write_demo_3d(Path(keep.name) / "demo3d.csv"))
    runs = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            proc = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "groundstation.cli.main",
                    "fly",
                    args.demo,
                    "--speedup",
                    args.speedup,
                    "--json",
                    "--quiet",
                    "--tlog",
                    str(Path(tmp) / "f.tlog"),
                ],
                capture_output=True,
                text=True,
                check=True,
                cwd=tmp,
            )
            wall = time.perf_counter() - t0
        out = json.loads(proc.stdout)
        runs.append(
            {
                "wall_s": wall,
                "upload_s": out["upload_s"],
                "flight_s": out["flight_s"],
                "vehicle_flight_s": out["vehicle_flight_s"],
                "timing_s": out["timing_s"],
                "all_reached": out["all_reached"] and all(s["reached"] for s in out.get("subgoals", [])),
            }
        )
    print(
        json.dumps(
            {
                "benchmark": "fly",
                "demo": "generated 3-D (--3d)" if args.three_d else args.demo,
                "speedup": float(args.speedup),
                "repeats": args.repeats,
                "wall_s_median": statistics.median(r["wall_s"] for r in runs),
                "wall_s_max": max(r["wall_s"] for r in runs),
                "runs": runs,
            },
            indent=1,
        )
    )
    keep.cleanup()


if __name__ == "__main__":
    main()
