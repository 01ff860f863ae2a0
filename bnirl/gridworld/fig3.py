"""``gcs bench gridworld``: the ICRA 2013 paper's Fig. 3 (and Fig. 1) on the Grid World.

CPU time (3a) and 0-1 policy loss (3b) of BNIRL and Abbeel IRL, each with
exact value iteration and with the paper's RTDP, BNIRL with parallel RTDP, and
our far-field RTDP for both learners, for grids of 10^2 .. 10^6 states, over
``--repeats`` random demonstrations per size (the paper's 30 by default).
Protocol and timing: :mod:`bnirl.gridworld.benchmark`; the full write-up is
``docs/gridworld.md``.

Usage::

    gcs bench gridworld --sizes 100,10000,1000000 [--methods M1,M2,...] [--repeats 30]
        [--seed S] [--scheduler tcp://host:port] [--plot fig3.png] [--out fig3.json] [--json]
    gcs bench gridworld --figure1 fig1.png [--seed S] [--json]

With ``--json`` exactly one JSON object goes to stdout:
``{"results": [{"method", "states", "grid", "repeats", "seconds", "seconds_ci95",
"seconds_median", "seconds_min", "seconds_max", "run_seconds", "setup_seconds",
"policy_loss", "policy_loss_ci95", "policy_loss_median", "policy_loss_min",
"policy_loss_max", "policy_loss_count", "policy_loss_count_ci95", "peak_mb",
"candidates_mean", "observations_mean", ...}], "config": {...}}``; RTDP methods
add ``rounds_mean``, ``sample_states_mean`` and ``grew_fraction``, Abbeel adds
``policy_loss_mixture`` (+ CI, count); a method that cannot run at a size has
``"skipped": true`` and a ``"reason"``. ``--figure1`` prints
``{"figure1": {...}}`` instead. Every result also carries ``per_run`` (each
repeat's ``run_seconds``, ``policy_loss`` and ``policy_loss_count``, in repeat
order, for paired comparisons). ``--out FILE.json`` writes the same object to
a file after every repeat (atomically; ``config.complete`` is false until the
sweep has ended), so an interrupted sweep keeps the repeats it finished.
Progress goes to stderr. Peak memory is the
peak resident set size of the process during a run (Linux ``/proc``
high-water mark, reset before each run), plus that of the local worker
processes for the parallel method.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from typing import Any

from bnirl.gridworld.agreement import annotate
from bnirl.gridworld.benchmark import BenchConfig, SweepOutcome, run_benchmark
from bnirl.gridworld.figure1 import figure1_data
from bnirl.gridworld.files import write_json_atomic
from bnirl.gridworld.learn import DEFAULT_ALPHA, DEFAULT_ETA, DEFAULT_SWEEPS
from bnirl.gridworld.methods import METHODS
from bnirl.gridworld.metrics import DEFAULT_TIE_TOL
from bnirl.gridworld.planners.value_iteration import DEFAULT_CHUNK_MB
from bnirl.gridworld.plots import write_fig3, write_figure1

DEFAULT_METHODS = tuple(METHODS)
DEFAULT_REPEATS = 30
"""The paper's "averaged over 30 samples"."""
MAX_ASPECT = 16
PROTOCOL = {
    "loss": "the paper's 0-1 loss: over the demonstration's observed state-action pairs, the count of "
    "pairs whose action is not optimal for the learned reward (policy_loss_count), from exact "
    "Q* (value iteration on the whole grid; for BNIRL each observation's partition subgoal, "
    "for Abbeel the output component's w.phi), and that count over the number of pairs "
    "(policy_loss); the exact solves are timed apart (eval_seconds)",
    "planner_loss": "planner fidelity: the same 0-1 loss of the policy greedy in the planner's own Q "
    "(RTDP's approximate values; equal to policy_loss for value iteration)",
    "tie_tol": "an action counts as the learned policy's if its Q is within tie_tol of the "
    "state's Q range from the best",
    "agreement": "target_agreement: fraction of observations whose learned subgoal is the true "
    "target (Abbeel: the state its output reward peaks at); vi_agreement: fraction equal "
    "to BNIRL-VI's subgoal on the same demonstration",
    "abbeel_policy": "policy_loss: the component pi_i with the smallest ||mu_E - mu_i|| (one "
    "policy, as a user takes it); planner_loss_mixture: the mixture's expected "
    "planner-fidelity loss",
    "rtdp": "paper RTDP: seed = demonstration states + one-step successors, solved once; one greedy "
    "trial per round from a random demonstration state with outcomes sampled from the 0.7/0.3 "
    "model, Barto's backups of the new states and the trial (two backward passes), stop when a "
    "trial adds no state, then one solve to tol; boundary stay-put (the sample set as its own "
    "MDP) unless the method says zero-outside",
    "seconds": "per demonstration, mean with Student-t 95% CI; includes setup_seconds (far-field "
    "table, worker-pool start); kernel warm-up is separate (jit_warmup_seconds); the "
    "exact evaluation is not included (eval_seconds)",
}


class UsageError(ValueError):
    """Bad command-line input (exit status 2)."""


def grid_shape(states: int) -> tuple[int, int]:
    """``(width, height)`` with ``width * height == states``, as square as possible."""
    if states < 4:
        raise UsageError(f"--sizes: {states} states is too small (need at least 4)")
    w = math.isqrt(states)
    while states % w:
        w -= 1
    h = states // w
    if h / w > MAX_ASPECT:
        raise UsageError(
            f"--sizes: {states} states has no W x H factorisation with aspect "
            f"<= {MAX_ASPECT} (use e.g. a square number)"
        )
    return h, w  # wider than tall


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``gcs bench gridworld``."""
    ap = argparse.ArgumentParser(
        prog="gcs bench gridworld", description="Reproduce Fig. 3 (and Fig. 1) of Michini, Cutler & How (ICRA 2013)."
    )
    add = ap.add_argument
    add("--sizes", default="100,10000,1000000", help="comma-separated numbers of states (default: %(default)s)")
    add("--methods", default=",".join(DEFAULT_METHODS), help=f"comma-separated subset of {', '.join(METHODS)}")
    add(
        "--repeats",
        type=int,
        default=DEFAULT_REPEATS,
        help="demonstrations per size (default %(default)s, the paper's)",
    )
    add(
        "--first-repeat",
        type=int,
        default=0,
        metavar="K",
        help="run demonstrations K ... K+repeats-1 of each size (default 0), so a long cell can "
        "be run in parts and put back together with bench_gridworld.py --merge",
    )
    add("--seed", type=int, default=0, help="base seed (default 0)")
    add(
        "--scheduler",
        default=None,
        help="dask.distributed scheduler address for bnirl-rtdp-parallel (default: local worker processes)",
    )
    add("--workers", type=int, default=None, help="local worker processes for bnirl-rtdp-parallel (default: CPU count)")
    add("--plot", default=None, help="write Fig. 3 (log-log, 95%% CIs) to this PNG file")
    add(
        "--figure1",
        default=None,
        metavar="OUT.png",
        help="instead of Fig. 3, draw Fig. 1 (RTDP's sample-set growth on a 40 x 40 demonstration)",
    )
    add("--json", action="store_true", help="print one JSON object on stdout")
    add(
        "--out",
        default=None,
        metavar="OUT.json",
        help="also write the JSON object to this file, rewritten atomically after every repeat "
        "(config.complete is false until the sweep ends), so a long sweep is kept as it goes",
    )
    add(
        "--demo-length",
        type=int,
        default=None,
        help="king-move distance of every demonstration leg (default: random end)",
    )
    add("--subgoals", type=int, default=1, help="states the demonstrator visits in turn (default 1)")
    add("--alpha", type=float, default=DEFAULT_ALPHA, help="BNIRL confidence alpha")
    add("--eta", type=float, default=DEFAULT_ETA, help="BNIRL CRP concentration eta")
    add("--sweeps", type=int, default=DEFAULT_SWEEPS, help="Gibbs sweeps")
    add("--abbeel-iters", type=int, default=20, help="projection-method iterations")
    add(
        "--tie-tol",
        type=float,
        default=DEFAULT_TIE_TOL,
        help="0-1 loss tie tolerance, a fraction of a state's Q range (default %(default)s)",
    )
    add(
        "--budget-s",
        type=float,
        default=120.0,
        help="skip a method at a size if one run is predicted (or measured) to take longer than "
        "this (default %(default)s s)",
    )
    add(
        "--cell-budget-s",
        type=float,
        default=None,
        help="stop a method at a size once its runs have taken this long in total; the repeats "
        "done are reported with a note (default: run every repeat)",
    )
    add(
        "--max-memory-mb",
        type=float,
        default=2000.0,
        help="skip value iteration where its tables would exceed this (default %(default)s)",
    )
    add(
        "--vi-chunk-mb",
        type=float,
        default=DEFAULT_CHUNK_MB,
        help="BNIRL value iteration: memory for one chunk of reward columns (default %(default)s)",
    )
    return ap


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse and validate the command line (raises UsageError, or SystemExit(2) from argparse)."""
    args = build_parser().parse_args(argv)
    try:
        args.size_list = [int(x) for x in args.sizes.split(",") if x.strip()]
    except ValueError as exc:
        raise UsageError(f"--sizes: not a comma-separated list of integers: {args.sizes!r}") from exc
    if not args.size_list:
        raise UsageError("--sizes: no sizes given")
    args.shapes = [grid_shape(n) for n in args.size_list]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise UsageError(
            f"--methods: unknown method(s) {', '.join(bad) or '(none given)'}; choose from {', '.join(METHODS)}"
        )
    args.method_list = list(dict.fromkeys(methods))
    _check_numbers(args)
    for flag, path in (("--plot", args.plot), ("--figure1", args.figure1)):
        _check_output(flag, path, ".png", "the figure is written as PNG")
    _check_output("--out", args.out, ".json", "the results are written as JSON")
    return args


def _check_numbers(args: argparse.Namespace) -> None:
    if args.repeats < 1:
        raise UsageError(f"--repeats must be >= 1, got {args.repeats}")
    if args.first_repeat < 0:
        raise UsageError(f"--first-repeat must be >= 0, got {args.first_repeat}")
    if args.subgoals < 1:
        raise UsageError(f"--subgoals must be >= 1, got {args.subgoals}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.alpha <= 0 or args.eta <= 0 or args.sweeps < 1 or args.abbeel_iters < 1:
        raise UsageError("--alpha and --eta must be positive, --sweeps and --abbeel-iters >= 1")
    if args.budget_s <= 0 or args.max_memory_mb <= 0 or args.vi_chunk_mb <= 0:
        raise UsageError("--budget-s, --max-memory-mb and --vi-chunk-mb must be positive")
    if args.cell_budget_s is not None and args.cell_budget_s <= 0:
        raise UsageError(f"--cell-budget-s must be positive, got {args.cell_budget_s:g}")
    if not 0.0 <= args.tie_tol < 1.0:
        raise UsageError(f"--tie-tol must be in [0, 1), got {args.tie_tol}")
    if args.demo_length is not None:
        if args.demo_length < 1:
            raise UsageError(f"--demo-length must be >= 1, got {args.demo_length}")
        for (w, h), n in zip(args.shapes, args.size_list, strict=True):
            if args.demo_length > max(w, h) - 1:
                raise UsageError(f"--demo-length {args.demo_length} does not fit a {w} x {h} grid ({n} states)")


def _check_output(flag: str, path: str | None, suffix: str, what: str) -> None:
    """An output path must have ``suffix`` and an existing directory."""
    if path is None:
        return
    if not path.lower().endswith(suffix):
        raise UsageError(f"{flag}: {path}: {what}; use a {suffix} name")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise UsageError(f"{flag}: {path}: directory {parent} does not exist")


def bench_config(args: argparse.Namespace) -> BenchConfig:
    """The sweep's configuration record from the parsed command line."""
    return BenchConfig(
        shapes=args.shapes,
        methods=args.method_list,
        repeats=args.repeats,
        first_repeat=args.first_repeat,
        seed=args.seed,
        subgoals=args.subgoals,
        demo_length=args.demo_length,
        alpha=args.alpha,
        eta=args.eta,
        sweeps=args.sweeps,
        abbeel_iters=args.abbeel_iters,
        scheduler=args.scheduler,
        workers=args.workers,
        budget_s=args.budget_s,
        cell_budget_s=args.cell_budget_s,
        max_memory_mb=args.max_memory_mb,
        vi_chunk_mb=args.vi_chunk_mb,
        tie_tol=args.tie_tol,
    )


def _fmt_ci(mean: float, ci: list[float] | None, digits: int) -> str:
    half = 0.0 if ci is None else (ci[1] - ci[0]) / 2.0
    return f"{mean:.{digits}f}+-{half:.{digits}f}"


def format_table(results: list[dict]) -> str:
    """Human-readable results table (means +- half the 95 % CI)."""
    head = (
        f"{'method':<24}{'states':>9}{'n':>4}{'seconds':>17}{'setup':>8}{'loss':>15}"
        f"{'planner loss':>15}{'target':>8}{'rounds':>8}{'states~':>9}{'MB':>6}"
    )
    lines = [head]
    for r in results:
        if r.get("skipped"):
            lines.append(f"{r['method']:<24}{r['states']:>9}   skipped: {r['reason']}")
            continue
        rounds = f"{r['rounds_mean']:.1f}" if "rounds_mean" in r else "-"
        sample = f"{r['sample_states_mean']:.0f}" if "sample_states_mean" in r else "-"
        lines.append(
            f"{r['method']:<24}{r['states']:>9}{r['repeats']:>4}"
            f"{_fmt_ci(r['seconds'], r['seconds_ci95'], 3):>17}{r['setup_seconds']:>8.2f}"
            f"{_fmt_ci(r['policy_loss'], r['policy_loss_ci95'], 3):>15}"
            f"{_fmt_ci(r['planner_loss'], r['planner_loss_ci95'], 3):>15}"
            f"{r['target_agreement']:>8.3f}{rounds:>8}{sample:>9}{r['peak_mb']:>6.0f}"
        )
    return "\n".join(lines)


def sweep_config(args: argparse.Namespace, outcome: SweepOutcome, complete: bool = True) -> dict[str, object]:
    """The ``config`` object of the JSON output: options, protocol and one-off costs."""
    return {
        "complete": complete,
        "sizes": args.size_list,
        "methods": args.method_list,
        "repeats": args.repeats,
        "first_repeat": args.first_repeat,
        "seed": args.seed,
        "subgoals": args.subgoals,
        "demo_length": args.demo_length,
        "alpha": args.alpha,
        "eta": args.eta,
        "sweeps": args.sweeps,
        "abbeel_iters": args.abbeel_iters,
        "scheduler": args.scheduler,
        "tie_tol": args.tie_tol,
        "budget_s": args.budget_s,
        "cell_budget_s": args.cell_budget_s,
        "max_memory_mb": args.max_memory_mb,
        "vi_chunk_mb": args.vi_chunk_mb,
        "cpu_count": os.cpu_count(),
        "jit_warmup_seconds": outcome.jit_warmup_seconds,
        "farfield_table_seconds": outcome.farfield_table_seconds,
        "world_seconds": {str(k): v for k, v in outcome.world_seconds.items()},
        "wall_seconds": outcome.wall_seconds,
        "load_average": list(os.getloadavg()),
        "code": code_version(),
        "protocol": PROTOCOL,
    }


def code_version() -> str | None:
    """``git describe --always --dirty`` of the checkout this module runs from (None outside one)."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=os.path.dirname(os.path.abspath(__file__)),
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def results_of(outcome: SweepOutcome) -> list[dict]:
    """The result objects of a sweep, with the agreement figures across its cells."""
    results = [c.as_json() for c in outcome.cells]
    annotate(results)
    return results


def _run(args: argparse.Namespace, log) -> dict[str, Any]:
    if args.figure1:
        data = figure1_data(seed=args.seed, subgoals=args.subgoals)
        write_figure1(data, args.figure1)
        log(f"wrote {args.figure1}: {data.result.rounds} rounds, sizes {data.result.sizes.tolist()}")
        return {"figure1": {**data.as_json(), "png": args.figure1}}

    def save(partial: SweepOutcome) -> None:
        write_json_atomic(
            {"results": results_of(partial), "config": sweep_config(args, partial, complete=False)}, args.out
        )

    outcome = run_benchmark(bench_config(args), log, progress=save if args.out else None)
    results = results_of(outcome)
    if args.plot:
        labels = {m: METHODS[m].label for m in args.method_list}
        write_fig3(results, labels, args.plot, f"Grid World, {args.repeats} random demonstrations per size")
        log(f"wrote {args.plot}")
    out: dict[str, Any] = {"results": results, "config": sweep_config(args, outcome)}
    if args.out:
        write_json_atomic(out, args.out)
        log(f"wrote {args.out}")
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (0, 1 runtime failure, 2 bad usage)."""
    try:
        args = parse_args(argv)
    except UsageError as exc:
        print(f"gcs bench gridworld: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # argparse already printed its one-line message
        return int(exc.code) if isinstance(exc.code, int) else 2

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        out = _run(args, log)
    except (OSError, RuntimeError, ValueError, TimeoutError) as exc:
        print(f"gcs bench gridworld: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(out))
    elif "results" in out:
        print(format_table(out["results"]))
    else:
        print(json.dumps(out["figure1"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
