"""Benchmark: how well the defaults learn hand-held demonstrations we did not make.

Runs the fixed evaluation set of :mod:`groundstation.testing.handheld`
(``EVALUATION_SEEDS``, never tuned on; tuning used seeds 0-199 of ``TUNING_SEEDS``)
with the default settings, on ``--workers`` processes, and scores each run with
:mod:`groundstation.testing.quality`: exact subgoal count (after the default
post-processing, ``exact_count_rate``; from the raw posterior mode,
``raw_count_rate``; and from the best sample before the polishing climb,
``sampled_count_rate``), position and roll error of the matched subgoals,
visit-sequence exactness and similarity. Also learns the
three ``missions/`` demonstrations (raw-mode partitions), and sweeps ``alpha``
and ``eta`` on the first ``--sweep-seeds`` evaluation demonstrations (the
action errors are computed once per demonstration; only the sampler reruns).

``--evidence [SEED]`` instead prints the log-likelihood comparison on banked
transit behind the model change (docs/learning.md), before and after it.

Usage: ``python benchmarks/bench_quality.py [--seeds 1000000:1000240] [--workers 2] [--sweep-seeds 80]
[--set FIELD=NUMBER ...]`` (``--set partition_moves=0``: a tuning experiment, nothing written)
Prints one JSON object; writes ``benchmarks/results/quality_eval.json``,
``quality_sweep.json`` and the plot ``quality_sweep.png``.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
SWEEP_ALPHA = (3.0, 4.5, 6.0, 9.0, 12.0)
SWEEP_ETA = (0.01, 0.1, 1.0, 10.0)


def _learned(result) -> np.ndarray:
    return np.array([s.pose() for s in result.subgoals]).reshape(-1, 3)


def run_seed(seed: int, sweep: bool, overrides: dict | None = None) -> dict:
    """Learn one evaluation demonstration with the defaults, or with ``overrides`` of
    :class:`~groundstation.learning.pipeline.LearnSettings` fields (and the sweep's settings if asked)."""
    from dataclasses import replace

    from groundstation.ingest.track import RawTrack, resample
    from groundstation.learning.pipeline import LearnSettings, action_distances, learn_from_distances
    from groundstation.testing.handheld import generate
    from groundstation.testing.quality import score_run

    demo_truth = generate(seed)
    samples = demo_truth.samples
    demo = resample(RawTrack(t_s=samples[:, 0], pose=samples[:, 1:4], vel=None, source=f"seed {seed}"))
    settings = LearnSettings(**(overrides or {}))
    t0 = time.perf_counter()
    dist = action_distances(demo, settings)
    result = learn_from_distances(demo, dist, settings, reuse=True)
    elapsed = time.perf_counter() - t0

    def score(res) -> dict:
        return score_run(
            _learned(res),
            res.sequence,
            res.posterior.n_partitions,
            demo_truth.task.stations,
            demo_truth.task.visits,
        )

    out = {"seed": seed, "observations": demo.n, "learn_s": elapsed, "families": demo_truth.families, **score(result)}
    out["sampled_count_ok"] = result.posterior.sampled_partitions == out["expected"]
    if sweep:
        out["sweep"] = {
            f"{a:g},{e:g}": score(learn_from_distances(demo, dist, replace(settings, alpha=a, eta=e), reuse=True))
            for a in SWEEP_ALPHA
            for e in SWEEP_ETA
        }
    return out


EVIDENCE_MODELS = {"before": {"alpha": 12.0, "eta": 1.0, "cross_track": 1.0, "roll": 1.0}, "after": None}
"""The likelihood before the hand-held study (equal weights, alpha 12, eta 1) and the defaults."""


def _component_errors(spec, pose, vel, goal, scales) -> np.ndarray:
    """(along, across, roll) parts of the normalised squared action error of one pair, unweighted."""
    from groundstation.learning.controller import DIRECTION_SOFTENING_M, controller_action

    a_cl = controller_action(spec, pose, vel, goal, scales)
    d = goal[:2] - pose[:2]
    u = d / np.sqrt(d @ d + DIRECTION_SOFTENING_M**2)
    e = (vel[:2] - a_cl[:2]) / scales.speed_m_s
    along = float(e @ u)
    across = e - along * u
    return np.array([along**2, float(across @ across), ((vel[2] - a_cl[2]) / scales.turn_rad_s) ** 2])


def evidence(seed: int) -> dict:
    """Why banked transit was explained by extra subgoals: for every transit observation of a banked
    demonstration, the log-likelihood gap between the best off-station candidate and the next station's,
    split into its parts, before and after the change of model; and the learned counts of both."""
    from dataclasses import replace

    from groundstation.ingest.track import RawTrack, resample
    from groundstation.learning.controller_planar import ErrorWeights, PlanarProportional
    from groundstation.learning.pipeline import LearnSettings, action_distances, learn_from_distances
    from groundstation.testing.handheld import generate

    truth = generate(seed)
    demo = resample(RawTrack(t_s=truth.samples[:, 0], pose=truth.samples[:, 1:4], vel=None, source=str(seed)))
    stations = truth.task.stations
    out: dict = {
        "seed": seed,
        "families": truth.families,
        "bank_max_deg": float(np.degrees(truth.person.bank_max_rad)),
        "expected_subgoals": truth.expected_subgoals,
    }
    heading = np.array(
        [
            next(
                (truth.task.visits[k] for k, (_, leave) in enumerate(truth.visit_times_s) if t <= leave),
                truth.task.visits[-1],
            )
            for t in demo.t_s
        ]
    )
    for name, model in EVIDENCE_MODELS.items():
        settings = LearnSettings()
        if model is not None:
            spec = PlanarProportional(weights=ErrorWeights(cross_track=model["cross_track"], roll=model["roll"]))
            settings = replace(settings, alpha=model["alpha"], eta=model["eta"], controller=spec)
        dist = action_distances(demo, settings)
        cand = dist.candidates.pose
        off = (
            np.min(np.hypot(cand[:, None, 0] - stations[None, :, 0], cand[:, None, 1] - stations[None, :, 1]), axis=1)
            > 0.1
        )
        near_station = np.array([int(np.argmin(np.hypot(cand[:, 0] - st[0], cand[:, 1] - st[1]))) for st in stations])
        speed = np.hypot(demo.vel[:, 0], demo.vel[:, 1])
        dist_st = np.min(
            np.hypot(demo.pose[:, None, 0] - stations[None, :, 0], demo.pose[:, None, 1] - stations[None, :, 1]), axis=1
        )
        transit = np.flatnonzero((speed > 0.2) & (dist_st > 0.15))
        alpha = settings.effective_alpha
        w = np.array([1.0, settings.controller.weights.cross_track, settings.controller.weights.roll])
        gaps, parts = [], []
        for i in transit:
            g_next = near_station[heading[i]]
            row = -alpha * dist.sq_dist[i]
            g_off = int(np.flatnonzero(off)[np.argmax(row[off])])
            gaps.append(row[g_off] - row[g_next])
            parts.append(
                alpha
                * w
                * (
                    _component_errors(settings.controller, demo.pose[i], demo.vel[i], cand[g_next], dist.scales)
                    - _component_errors(settings.controller, demo.pose[i], demo.vel[i], cand[g_off], dist.scales)
                )
            )
        gaps, parts = np.array(gaps), np.array(parts)
        res = learn_from_distances(demo, dist, settings, reuse=True)
        out[name] = {
            "alpha": alpha,
            "eta": settings.eta,
            "weights": {"cross_track": float(w[1]), "roll": float(w[2])},
            "transit_observations": int(transit.size),
            "off_station_better_by_5_nats": float(np.mean(gaps > 5.0)),
            "median_gap_nats": float(np.median(gaps)),
            "mean_gap_parts_nats": {
                "along": float(parts[:, 0].mean()),
                "across": float(parts[:, 1].mean()),
                "roll": float(parts[:, 2].mean()),
            },
            "raw_partitions": res.posterior.n_partitions,
            "subgoals": len(res.subgoals),
        }
    return out


def first_banked_seed() -> int:
    """First tuning seed whose demonstrator banks with velocity by 8 deg or more, stations level."""
    from groundstation.testing.handheld import TUNING_SEEDS, generate

    for seed in TUNING_SEEDS:
        d = generate(seed)
        fam = d.families
        if (
            fam["bank"] == "velocity"
            and d.person.bank_max_rad >= np.radians(8)
            and fam["roll"] == "level"
            and (fam["pass_through"] == "no" and fam["profile"] == "minjerk")
        ):
            return seed
    raise RuntimeError("no banked demonstration among the tuning seeds")


def missions_raw() -> dict:
    """Raw-mode partitions and subgoals of the three sample demonstrations."""
    from groundstation.learning.pipeline import learn_file

    out = {}
    for name in ("square", "cluttered", "flip"):
        (res,) = learn_file(ROOT / "missions" / f"{name}.csv")
        out[name] = {"raw_partitions": res.posterior.n_partitions, "subgoals": len(res.subgoals)}
    return out


def failures(runs: list[dict]) -> tuple[list[dict], dict]:
    """Runs that miss the count (either way) or the sequence, and how many per family label."""
    bad = [r for r in runs if not (r["count_ok"] and r["raw_count_ok"] and r["sequence_exact"])]
    listed = [
        {k: r[k] for k in ("seed", "expected", "learned", "raw_partitions", "sequence_exact", "families")} for r in bad
    ]
    by_family: collections.Counter = collections.Counter()
    for r in bad:
        for key, value in r["families"].items():
            by_family[f"{key}={value}"] += 1
    return listed, dict(by_family.most_common())


def sweep_table(runs: list[dict]) -> dict:
    """Exact-count rates (post-processed and raw) over the alpha x eta grid."""
    from groundstation.testing.quality import summarise

    with_sweep = [r for r in runs if "sweep" in r]
    post = [[0.0] * len(SWEEP_ETA) for _ in SWEEP_ALPHA]
    raw = [[0.0] * len(SWEEP_ETA) for _ in SWEEP_ALPHA]
    seq = [[0.0] * len(SWEEP_ETA) for _ in SWEEP_ALPHA]
    for i, a in enumerate(SWEEP_ALPHA):
        for j, e in enumerate(SWEEP_ETA):
            s = summarise([r["sweep"][f"{a:g},{e:g}"] for r in with_sweep])
            post[i][j], raw[i][j], seq[i][j] = s["exact_count_rate"], s["raw_count_rate"], s["sequence_exact_rate"]
    return {
        "seeds": [r["seed"] for r in with_sweep],
        "alpha": list(SWEEP_ALPHA),
        "eta": list(SWEEP_ETA),
        "exact_count_rate": post,
        "raw_count_rate": raw,
        "sequence_exact_rate": seq,
    }


def plot_sweep(table: dict, path: Path) -> None:
    """Exact-count rate against alpha, one line per eta, post-processed and raw side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    for ax, key, title in zip(
        axes,
        ("exact_count_rate", "raw_count_rate", "sequence_exact_rate"),
        ("exact count (post-processed)", "exact count (raw mode)", "visit sequence exact"),
        strict=True,
    ):
        for j, eta in enumerate(table["eta"]):
            ax.plot(table["alpha"], [row[j] for row in table[key]], marker="o", label=f"eta {eta:g}")
        ax.set_xscale("log")
        ax.set_xticks(table["alpha"], [f"{a:g}" for a in table["alpha"]])
        ax.minorticks_off()
        ax.set_xlabel("alpha")
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"fraction of {len(table['seeds'])} evaluation demonstrations")
    axes[0].legend()
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def write_json(path: Path, obj: dict) -> None:
    """Atomic JSON write."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    os.replace(tmp, path)


def main() -> None:
    from groundstation.learning import pipeline
    from groundstation.testing.handheld import EVALUATION_SEEDS
    from groundstation.testing.quality import summarise

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default=f"{EVALUATION_SEEDS.start}:{EVALUATION_SEEDS.stop}")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--sweep-seeds", type=int, default=80)
    parser.add_argument("--no-write", action="store_true", help="do not write benchmarks/results/")
    parser.add_argument(
        "--evidence",
        type=int,
        metavar="SEED",
        nargs="?",
        const=-1,
        help="print the banked-transit log-likelihood evidence for SEED (default: the first tuning "
        "seed with a level, velocity-banked demonstration) and exit",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=NUMBER",
        help="override a numeric LearnSettings field (tuning experiments; implies --no-write)",
    )
    args = parser.parse_args()
    overrides = {k: float(v) if "." in v else int(v) for k, v in (item.split("=", 1) for item in args.set)}
    if args.evidence is not None:
        print(json.dumps(evidence(args.evidence if args.evidence >= 0 else first_banked_seed())))
        return
    lo, hi = (int(x) for x in args.seeds.split(":"))
    seeds = list(range(lo, hi))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(run_seed, s, k < args.sweep_seeds, overrides) for k, s in enumerate(seeds)]
        missions = pool.submit(missions_raw)
        runs = [f.result() for f in futures]
        mission_counts = missions.result()
    listed, by_family = failures(runs)
    learn_s = [r["learn_s"] for r in runs]
    out = {
        "benchmark": "quality",
        "evaluation_seeds": f"{lo}-{hi - 1}",
        "defaults": {
            "alpha": pipeline.LearnSettings().effective_alpha,
            "eta": pipeline.LearnSettings().eta,
            "sweeps": pipeline.DEFAULT_SWEEPS,
            "split_merge": pipeline.LearnSettings().split_merge,
            "partition_moves": pipeline.DEFAULT_PARTITION_MOVES,
            "partition_moves_min_n": pipeline.PARTITION_MOVES_MIN_N,
            "max_chains": pipeline.MAX_CHAINS,
        },
        "overrides": overrides,
        **summarise(runs),
        "sampled_count_rate": sum(r["sampled_count_ok"] for r in runs) / len(runs),
        "missions_raw": mission_counts,
        "learn_s": {"median": statistics.median(learn_s), "max": max(learn_s)},
        "failures": listed,
        "failures_by_family": by_family,
        "wall_s": time.perf_counter() - t0,
        "cpu_count": os.cpu_count(),
    }
    table = sweep_table(runs) if args.sweep_seeds else None
    if table is not None:
        out["sweep"] = table
    if not args.no_write and not overrides:
        RESULTS.mkdir(parents=True, exist_ok=True)
        write_json(
            RESULTS / "quality_eval.json", {**out, "runs": [{k: v for k, v in r.items() if k != "sweep"} for r in runs]}
        )
        if table is not None:
            write_json(RESULTS / "quality_sweep.json", table)
            plot_sweep(table, RESULTS / "quality_sweep.png")
    print(json.dumps(out))


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
