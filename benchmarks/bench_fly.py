"""Benchmark: demonstration file to landed flight, ``gcs fly missions/square.csv --speedup 20``.

Runs the command as a user would (a subprocess: Python start-up, imports,
learning, starting the bundled SITL, upload and verification, the flight at 20x,
landing and disarm, the report) ``--repeats`` times and reports the median wall
time with the breakdown the command itself reports.

Usage: ``python benchmarks/bench_fly.py [--demo missions/square.csv] [--speedup 20] [--repeats 3]``.
Prints one JSON object.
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", default=str(ROOT / "missions" / "square.csv"))
    parser.add_argument("--speedup", default="20")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    runs = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "groundstation.cli.main", "fly", args.demo, "--speedup",
                                   args.speedup, "--json", "--quiet", "--tlog", str(Path(tmp) / "f.tlog")],
                                  capture_output=True, text=True, check=True, cwd=tmp)
            wall = time.perf_counter() - t0
        out = json.loads(proc.stdout)
        runs.append({"wall_s": wall, "upload_s": out["upload_s"], "flight_s": out["flight_s"],
                     "vehicle_flight_s": out["vehicle_flight_s"], "timing_s": out["timing_s"],
                     "all_reached": out["all_reached"] and all(s["reached"] for s in out.get("subgoals", []))})
    print(json.dumps({
        "benchmark": "fly",
        "demo": args.demo,
        "speedup": float(args.speedup),
        "repeats": args.repeats,
        "wall_s_median": statistics.median(r["wall_s"] for r in runs),
        "wall_s_max": max(r["wall_s"] for r in runs),
        "runs": runs,
    }, indent=1))


if __name__ == "__main__":
    main()
