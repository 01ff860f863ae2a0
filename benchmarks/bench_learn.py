"""Benchmark: learning time and memory from 500 to 20,000 samples, against a straightforward reference.

Each size runs in a fresh subprocess (so peak memory is that size's own): a
synthetic cluttered hand-held demonstration (groundstation.ingest.synthetic) is
written as a 100 Hz CSV, then learned with the default settings: once cold
(first call in the process: numba's start-up and the compiled-controller cache
load are paid here) and ``--repeats`` times warm. Where it fits (N <= 2000 by
default), benchmarks/reference_bnirl.py runs on the same demonstration in the
same process, and the ratio of the two (likelihood + sampling, warm) is reported.
``peak_rss_mb`` is the process's peak resident memory after our runs, before
the reference runs (the whole Python process: numpy, CasADi, numba included).

Usage: ``python benchmarks/bench_learn.py [--sizes 500,1000,2000,5000,10000,20000] [--repeats 3]``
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


def make_demo_csv(n_samples: int, path: Path, seed: int = 0) -> None:
    """A cluttered demonstration long enough for ``n_samples`` at 20 Hz, written at 100 Hz."""
    from groundstation.ingest.synthetic import cluttered

    moves = max(2, round(n_samples / 62) + 2)
    data, _, _ = cluttered(np.random.default_rng(seed), moves=moves)
    data = data[data[:, 0] <= (n_samples - 1) / 20.0 + 1e-6]
    path.write_text("t,y,z,theta\n" + "\n".join(f"{r[0]:.4f},{r[1]:.5f},{r[2]:.5f},{r[3]:.5f}" for r in data) + "\n")


def one_size(n: int, repeats: int, reference_max: int) -> dict:
    """Measure one size in this process."""
    t_import = time.perf_counter()
    from groundstation.learning.pipeline import LearnSettings, learn_file

    import_s = time.perf_counter() - t_import
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "demo.csv"
        make_demo_csv(n, path)
        settings = LearnSettings()
        cold = learn_file(path, settings)
        warm = [learn_file(path, settings) for _ in range(repeats)]
        out = {
            "samples": cold.demo.n,
            "candidates": cold.candidates.g,
            "subgoals": len(cold.result.subgoals),
            "import_s": import_s,
            "cold_s": cold.timing_s,
            "warm_s": {k: statistics.median(w.timing_s[k] for w in warm) for k in cold.timing_s},
        }
        out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        if n <= reference_max:
            sys.path.insert(0, str(HERE))
            from reference_bnirl import learn_reference

            ref = learn_reference(cold.demo.pose, cold.demo.vel, settings.effective_alpha, settings.eta,
                                  settings.sweeps)
            out["reference_s"] = ref
            out["speedup_vs_reference"] = ref["total"] / (out["warm_s"]["total"] - out["warm_s"]["ingest"])
            out["reference_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="500,1000,2000,5000,10000,20000")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reference-max", type=int, default=2000)
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one_size(args.one, args.repeats, args.reference_max)))
        return
    results = []
    for n in [int(s) for s in args.sizes.split(",")]:
        print(f"bench_learn: {n} samples...", file=sys.stderr, flush=True)
        proc = subprocess.run(
            [sys.executable, __file__, "--one", str(n), "--repeats", str(args.repeats),
             "--reference-max", str(args.reference_max)],
            capture_output=True, text=True, check=True, env={**os.environ, "PYTHONHASHSEED": "0"},
        )
        results.append(json.loads(proc.stdout))
    print(json.dumps({"benchmark": "learn", "cpu_count": os.cpu_count(), "results": results}, indent=1))


if __name__ == "__main__":
    main()
