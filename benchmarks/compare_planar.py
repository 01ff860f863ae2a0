"""The planar learner's output, to compare two checkouts byte for byte: the ``gcs learn --json`` object (without
``timing_s``) of 69 planar demonstrations, the three samples of ``missions/`` and the first 66 hand-held
evaluation seeds (:mod:`groundstation.testing.handheld`), with the default post-processing and ``--raw``; one
JSON line each, keys sorted.

Usage, from each checkout (``PYTHONPATH`` naming it first)::

    PYTHONPATH=CHECKOUT python benchmarks/compare_planar.py CHECKOUT > CHECKOUT.jsonl
    cmp base.jsonl head.jsonl
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from groundstation.ingest.planar import read_raw
from groundstation.ingest.track import RawTrack, resample
from groundstation.learning.pipeline import LearnSettings, learn_demonstration
from groundstation.testing.handheld import EVALUATION_SEEDS, generate

SAMPLES = ("square", "flip", "cluttered")
SEEDS = 66


def demonstrations(root: Path) -> list[tuple[str, object]]:
    """The 69 demonstrations, named."""
    demos = [(name, resample(read_raw(root / "missions" / f"{name}.csv"))) for name in SAMPLES]
    for seed in list(EVALUATION_SEEDS)[:SEEDS]:
        truth = generate(seed)
        track = RawTrack(t_s=truth.samples[:, 0], pose=truth.samples[:, 1:4], vel=None, source=str(seed))
        demos.append((str(seed), resample(track)))
    return demos


def main() -> None:
    """One line per demonstration and mode on stdout."""
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1]
    base = LearnSettings()
    demos = demonstrations(root)
    for mode, settings in (("default", base), ("raw", replace(base, subgoals=base.subgoals.raw()))):
        for name, demo in demos:
            out = learn_demonstration(demo, settings).as_json()
            out.pop("timing_s", None)
            print(json.dumps({"demo": name, "mode": mode, **out}, sort_keys=True), flush=True)


if __name__ == "__main__":
    main()
