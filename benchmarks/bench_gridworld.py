"""Grid World benchmark (ICRA 2013 Fig. 3): BNIRL and Abbeel IRL with value iteration and RTDP.

Same code and options as ``gcs bench gridworld`` (:func:`bnirl.gridworld.fig3.main`);
prints one JSON object on stdout (``--json`` is implied), progress on stderr::

    python benchmarks/bench_gridworld.py --sizes 100,1000,10000,100000,1000000 --repeats 30 \\
        --plot benchmarks/results/gridworld_fig3.png

Long sweeps can run size by size (demonstrations are seeded by size, so separate
invocations see the same ones) and be put back together::

    python benchmarks/bench_gridworld.py --merge A.json B.json ... [--plot fig3.png]

``--merge`` prints one JSON object ``{"results": [...], "config": {...},
"parts": [...], "replaced": [...], "pooled": [...]}``: the results of every
part in order of states, the first part's ``config`` with the union of sizes
and methods, the most repeats, the summed wall time and ``complete`` (every
part complete), and each part's own ``config`` under ``parts``. Per method and
size (:mod:`bnirl.gridworld.merge`): a later part's cell with demonstrations an
earlier one has is a re-run and replaces it (``replaced``: ``{"method",
"states", "by_part"}``); one with other demonstrations (``--first-repeat``) is
pooled with it, its statistics computed again from every run (``pooled``:
``{"method", "states", "parts": [{"part", "first_repeat", "repeats"}]}``).
A long cell in parts, e.g. demonstrations 10-19 and 20-29 side by side::

    python benchmarks/bench_gridworld.py --sizes 1000000 --methods bnirl-rtdp --repeats 10 \\
        --first-repeat 10 --budget-s 5000 --out r10.json

``--markdown OUT.md`` also writes the
results tables of ``docs/gridworld.md`` (:mod:`bnirl.gridworld.report`).

Where the planners lose accuracy, on the same demonstrations
(:mod:`bnirl.gridworld.diagnostics`)::

    python benchmarks/bench_gridworld.py --gap --sizes 1000,10000,100000 --repeats 30

prints ``{"gap": [{"states", "planner", "repeats", "oracle_loss", "oracle_loss_ci95",
"mismatches", "geometric_tie_fraction"}, ...]}``.

The paper's RTDP per candidate on one Fig. 3 demonstration, from a random sample
of its candidates (``default_rng(11)``), each planned alone as BNIRL plans it,
under several configurations side by side in one process (Barto's per-trial
updates against the full re-solve every round, each boundary)::

    python benchmarks/bench_gridworld.py --probe --sizes 1000000 --repeat 9 --candidates 16 \\
        [--configs trial:stay-put,full:stay-put,trial:zero-outside,full:zero-outside]

prints ``{"probe": {"states", "repeat", "candidates", "observations", "sampled",
"configs": [{"updates", "boundary", "mean_s_per_candidate", "extrapolated_planning_s",
"rounds_mean", "sample_states_mean", "sweeps_mean", "time_ratio_to_first", "runs":
[{"seconds", "sample_states", "rounds", "sweeps"}]}], "load_average"}}``. Bad input: one line on stderr,
exit status 2.
"""

from __future__ import annotations

import os

# the process set-up of `gcs bench gridworld` (groundstation/cli/__init__.py): numpy's huge-page advice off,
# before numpy is imported; on this machine it cut the 10^6-state world build from 0.7 to 0.1 s
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from bnirl.gridworld.benchmark import demonstration_for
from bnirl.gridworld.diagnostics import oracle_loss
from bnirl.gridworld.evaluation import bnirl_paper_loss
from bnirl.gridworld.fig3 import UsageError, grid_shape, main
from bnirl.gridworld.files import write_atomic
from bnirl.gridworld.learn import candidate_states, learn_bnirl
from bnirl.gridworld.merge import merge_parts
from bnirl.gridworld.methods import METHODS
from bnirl.gridworld.parallel import WorldSpec, world_for
from bnirl.gridworld.planners.rtdp import RTDPConfig, rtdp_subgoal_q
from bnirl.gridworld.planners.sample_set import Workspace
from bnirl.gridworld.plots import write_fig3
from bnirl.gridworld.report import detail_table, grid_table
from bnirl.gridworld.stats import summarize
from bnirl.gridworld.warmup import compile_kernels


def _merge_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="bench_gridworld.py --merge")
    ap.add_argument("--merge", nargs="+", required=True, metavar="JSON")
    ap.add_argument("--plot", default=None)
    ap.add_argument(
        "--markdown",
        default=None,
        metavar="OUT.md",
        help="also write the detailed and the compact results tables (Markdown)",
    )
    args = ap.parse_args(argv)
    try:
        parts = []
        for path in args.merge:
            with open(path) as fh:
                parts.append(json.load(fh))
        out = merge_parts(parts)
    except (OSError, ValueError, KeyError) as exc:
        print(f"bench_gridworld.py: error: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        write_fig3(
            out["results"], {m: METHODS[m].label for m in out["config"]["methods"]}, args.plot, _title(out["results"])
        )
    if args.markdown:
        text = detail_table(out["results"]) + "\n\n" + grid_table(out["results"]) + "\n"
        write_atomic(args.markdown, lambda tmp: Path(tmp).write_text(text), suffix=".md")
    print(json.dumps(out))
    return 0


def _title(results: list[dict]) -> str:
    """Plot title with the demonstrations per size (and the fewest, where runs were cut)."""
    counts = [r["repeats"] for r in results if not r.get("skipped")]
    title = f"Grid World, {max(counts)} random demonstrations per size"
    if min(counts) < max(counts):
        title += f" (as few as {min(counts)} where a run was cut by time; see the table)"
    return title


GAP_PLANNERS = (("vi", "stay-put"), ("rtdp", "stay-put"), ("rtdp", "zero-outside"), ("rtdp-farfield", "stay-put"))
"""Planners of ``--gap`` (the boundary is the paper RTDP's; the others ignore it)."""


def gap(sizes: list[int], repeats: int, seed: int) -> list[dict]:
    """Oracle loss of every planner on the Fig. 3 demonstrations of each size."""
    rows = []
    for n in sizes:
        world = world_for(WorldSpec(*grid_shape(n)))
        demos = [demonstration_for(world, seed, r, 1, None) for r in range(repeats)]
        for planner, boundary in GAP_PLANNERS:
            recs = [oracle_loss(world, d, planner, seed=r, boundary=boundary) for r, d in enumerate(demos)]
            loss = summarize([r.loss for r in recs], lower=0.0, upper=1.0)
            wrong = sum(r.mismatches for r in recs)
            rows.append(
                {
                    "states": n,
                    "planner": recs[0].planner,
                    "repeats": repeats,
                    "oracle_loss": loss.mean,
                    "oracle_loss_ci95": None if loss.ci95 is None else list(loss.ci95),
                    "mismatches": wrong,
                    "observations": sum(r.observations for r in recs),
                    "geometric_tie_fraction": (sum(r.geometric_ties for r in recs) / wrong if wrong else None),
                }
            )
            print(f"gap: {n} states, {recs[0].planner}: oracle loss {loss.mean:.3f}", file=sys.stderr)
    return rows


def _gap_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="bench_gridworld.py --gap")
    ap.add_argument("--gap", action="store_true", required=True)
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        sizes = [int(x) for x in args.sizes.split(",") if x.strip()]
        if not sizes or args.repeats < 1:
            raise UsageError("--sizes must list sizes and --repeats be >= 1")
        for n in sizes:
            grid_shape(n)
    except ValueError as exc:
        print(f"bench_gridworld.py: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"gap": gap(sizes, args.repeats, args.seed)}))
    return 0


PROBE_CONFIGS = "trial:stay-put,full:stay-put,trial:zero-outside,full:zero-outside"
"""Default ``--configs`` of ``--probe``: the paper RTDP's updates x boundaries."""


def probe_configs(text: str) -> list[RTDPConfig]:
    """``UPDATES:BOUNDARY,...`` as RTDP configurations (raises UsageError on a bad entry)."""
    out = []
    for item in (x.strip() for x in text.split(",") if x.strip()):
        updates, _, boundary = item.partition(":")
        try:
            # each candidate planned alone: its seed solved alone too (a batched solve would solve its whole block)
            out.append(RTDPConfig(seed=1, updates=updates, boundary=boundary, seed_solve="per-candidate"))
        except ValueError as exc:
            raise UsageError(f"--configs: {item!r}: {exc}") from exc
    if not out:
        raise UsageError("--configs: no configuration given")
    return out


def probe(states: int, repeat: int, n_sample: int, seed: int, configs: list[RTDPConfig]) -> dict:
    """Per-candidate cost of the paper's RTDP on one Fig. 3 demonstration (module docstring): each
    sampled candidate planned alone under every configuration in turn, side by side in this process."""
    world = world_for(WorldSpec(*grid_shape(states)))
    demo = demonstration_for(world, seed, repeat, 1, None)
    cands = candidate_states(demo)
    pick = np.random.default_rng(11).choice(cands.size, size=min(n_sample, cands.size), replace=False)
    compile_kernels(farfield=False)
    work = Workspace(world.n_states)
    runs: list[list[dict]] = [[] for _ in configs]
    for n, i in enumerate(pick):
        for c, config in enumerate(configs):  # interleaved: the machine's drift hits every one alike
            t0 = time.perf_counter()
            _, st = rtdp_subgoal_q(
                world.next_state,
                world.outcome_prob,
                world.gamma,
                world.width,
                cands[i : i + 1],
                demo.states,
                demo.observed_states,
                config=config,
                workspace=work,
            )
            runs[c].append(
                {
                    "seconds": time.perf_counter() - t0,
                    "sample_states": int(st[0, 0]),
                    "rounds": int(st[0, 1]),
                    "sweeps": int(st[0, 2]),
                }
            )
        print(
            f"probe: candidate {n + 1}/{pick.size}: "
            + ", ".join(
                f"{cf.updates}/{cf.boundary} {r[-1]['seconds'] * 1e3:.1f} ms"
                for cf, r in zip(configs, runs, strict=True)
            ),
            file=sys.stderr,
            flush=True,
        )
    rows = []
    for config, rs in zip(configs, runs, strict=True):
        mean_s = float(np.mean([r["seconds"] for r in rs]))
        rows.append(
            {
                "updates": config.updates,
                "boundary": config.boundary,
                "mean_s_per_candidate": mean_s,
                "extrapolated_planning_s": mean_s * cands.size,
                "rounds_mean": float(np.mean([r["rounds"] for r in rs])),
                "sample_states_mean": float(np.mean([r["sample_states"] for r in rs])),
                "sweeps_mean": float(np.mean([r["sweeps"] for r in rs])),
                "runs": rs,
            }
        )
    for row in rows:
        row["time_ratio_to_first"] = row["mean_s_per_candidate"] / rows[0]["mean_s_per_candidate"]
    return {
        "states": states,
        "repeat": repeat,
        "candidates": int(cands.size),
        "observations": demo.n_observations,
        "sampled": int(pick.size),
        "configs": rows,
        "load_average": list(os.getloadavg()),
    }


def _probe_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="bench_gridworld.py --probe")
    ap.add_argument("--probe", action="store_true", required=True)
    ap.add_argument("--sizes", type=int, default=1_000_000, help="states (one size)")
    ap.add_argument("--repeat", type=int, default=0, help="which Fig. 3 demonstration")
    ap.add_argument("--candidates", type=int, default=6, help="candidates to plan")
    ap.add_argument(
        "--configs", default=PROBE_CONFIGS, help="comma-separated UPDATES:BOUNDARY pairs (default %(default)s)"
    )
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        if args.repeat < 0 or args.candidates < 1:
            raise UsageError("--repeat must be >= 0 and --candidates >= 1")
        grid_shape(args.sizes)
        configs = probe_configs(args.configs)
    except ValueError as exc:
        print(f"bench_gridworld.py: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"probe": probe(args.sizes, args.repeat, args.candidates, args.seed, configs)}))
    return 0


SOLVES = {
    "per-candidate": RTDPConfig(seed_solve="per-candidate", solve_kernel="original"),
    "batched": RTDPConfig(),
}
"""``--solves``: the earlier path (each candidate's seed solved alone, the earlier kernel) and the
default (the batched seed solve, the streamlined kernel for the final solves)."""


def solves(states: int, repeats: list[int], seed: int, out: str | None) -> dict:
    """BNIRL with the paper's RTDP on Fig. 3 demonstrations, both paths side by side in this process
    (per demonstration: the earlier path, then the default): times, learned subgoals, losses."""
    world = world_for(WorldSpec(*grid_shape(states)))
    compile_kernels(farfield=False)
    rows: list[dict] = []
    for r in repeats:
        demo = demonstration_for(world, seed, r, 1, None)
        row: dict = {"repeat": r, "candidates": int(candidate_states(demo).size), "load_before": os.getloadavg()[0]}
        res = {}
        for name, config in SOLVES.items():
            rng = np.random.default_rng([seed, world.n_states, r, 1])  # the benchmark's BNIRL stream
            t0 = time.perf_counter()
            res[name] = learn_bnirl(world, demo, rng, planner="rtdp", rtdp=config)
            row[f"{name}_s"] = time.perf_counter() - t0
            row[f"{name}_planning_s"] = res[name].timing_s["planning"]
            row[f"{name}_ms_per_candidate"] = 1e3 * res[name].timing_s["planning"] / row["candidates"]
            row[f"{name}_paper_loss_count"] = bnirl_paper_loss(world, demo, res[name].subgoal_of_observation).count
        old, new = res["per-candidate"], res["batched"]
        row["ratio"] = row["batched_s"] / row["per-candidate_s"]
        row["identical_subgoals"] = bool(np.array_equal(old.subgoal_of_observation, new.subgoal_of_observation))
        row["planner_loss_count"] = [old.policy_loss_count, new.policy_loss_count]
        row["max_abs_dq_learned"] = float(np.abs(old.learned_q - new.learned_q).max())
        row["runs_with_other_growth"] = int((old.planner_stats[:, :2] != new.planner_stats[:, :2]).any(axis=1).sum())
        row["load_after"] = os.getloadavg()[0]
        rows.append(row)
        print(f"solves: {states} states, demonstration {r}: ratio {row['ratio']:.3f}", file=sys.stderr, flush=True)
        result = {"states": states, "rows": rows, "summary": _solves_summary(rows)}
        if out:
            write_atomic(out, lambda tmp, res=result: Path(tmp).write_text(json.dumps(res)), suffix=".json")
    return {"states": states, "rows": rows, "summary": _solves_summary(rows)}


def _solves_summary(rows: list[dict]) -> dict:
    old = sum(r["per-candidate_s"] for r in rows)
    new = sum(r["batched_s"] for r in rows)
    return {
        "demonstrations": len(rows),
        "per-candidate_s_mean": old / len(rows),
        "batched_s_mean": new / len(rows),
        "ratio_of_sums": new / old,
        "ratio_median": float(np.median([r["ratio"] for r in rows])),
        "identical_subgoals": sum(r["identical_subgoals"] for r in rows),
        "identical_paper_loss": sum(r["per-candidate_paper_loss_count"] == r["batched_paper_loss_count"] for r in rows),
        "load_mean": float(np.mean([r["load_before"] for r in rows] + [r["load_after"] for r in rows])),
    }


def _solves_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="bench_gridworld.py --solves")
    ap.add_argument("--solves", action="store_true", required=True)
    ap.add_argument("--sizes", type=int, default=100_000, help="states (one size)")
    ap.add_argument("--repeats", default="0", help="demonstrations: a count N (0..N-1) or a comma-separated list")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the JSON here, atomically after every demonstration")
    args = ap.parse_args(argv)
    try:
        grid_shape(args.sizes)
        reps = (
            [int(x) for x in args.repeats.split(",") if x.strip()]
            if "," in args.repeats
            else list(range(int(args.repeats)))
        )
        if not reps or min(reps) < 0:
            raise UsageError("--repeats must name demonstrations >= 0")
    except ValueError as exc:
        print(f"bench_gridworld.py: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"solves": solves(args.sizes, reps, args.seed, args.out)}))
    return 0


if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--solves" in argv:
        sys.exit(_solves_main(argv))
    if "--probe" in argv:
        sys.exit(_probe_main(argv))
    if "--merge" in argv:
        sys.exit(_merge_main(argv))
    if "--gap" in argv:
        sys.exit(_gap_main(argv))
    if "--json" not in argv:
        argv.append("--json")
    sys.exit(main(argv))
