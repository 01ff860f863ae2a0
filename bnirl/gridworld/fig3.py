"""Benchmark driver reproducing the ICRA 2013 paper's Fig. 3 on the Grid World.

CPU time (3a) and 0-1 policy loss (3b) of BNIRL and Abbeel IRL, each with exact
value iteration and with RTDP, and BNIRL with parallel RTDP, for grids of
10^2 .. 10^6 states, averaged over repeated random demonstrations. Every
method sees the same demonstrations (seeded per size and repeat); the time of
a run is the wall time of learning from one demonstration (planning,
likelihood and sampling for BNIRL; the whole projection loop for Abbeel), not
world construction, demonstration generation or worker start-up.

Usage (the lead wires ``gcs bench gridworld`` to :func:`main`)::

    python -m bnirl.gridworld.fig3 --sizes 100,10000,1000000 \\
        --methods bnirl-vi,abbeel-vi,bnirl-rtdp,abbeel-rtdp,bnirl-rtdp-parallel \\
        --repeats 5 [--seed S] [--scheduler tcp://host:port] [--plot fig3.png] [--json]

With ``--json`` exactly one JSON object goes to stdout:
``{"results": [{"method", "states", "repeats", "seconds" (median), "policy_loss"
(mean), "peak_mb", ...}, ...], "config": {...}}``; a method that cannot run at a
size has ``"skipped": true`` and a ``"reason"``. Progress goes to stderr.
Peak memory is the peak resident set size of the process during the run
(Linux ``/proc`` high-water mark, reset before each run), plus that of the
local worker processes for the parallel method.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bnirl.gridworld.abbeel import learn_abbeel
from bnirl.gridworld.demos import Demonstration, random_demonstration
from bnirl.gridworld.learn import DEFAULT_ALPHA, DEFAULT_ETA, DEFAULT_SWEEPS, learn_bnirl
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.parallel import (
    CandidatePlanner,
    DaskPlanner,
    LocalPlanner,
    WorldSpec,
    warm_up,
    world_for,
)

METHODS = ("bnirl-vi", "abbeel-vi", "bnirl-rtdp", "abbeel-rtdp", "bnirl-rtdp-parallel")
LABELS = {
    "bnirl-vi": "BNIRL, value iteration",
    "abbeel-vi": "Abbeel IRL, value iteration",
    "bnirl-rtdp": "BNIRL, RTDP",
    "abbeel-rtdp": "Abbeel IRL, RTDP",
    "bnirl-rtdp-parallel": "BNIRL, parallel RTDP",
}
VI_METHODS = ("bnirl-vi", "abbeel-vi")
DEFAULT_BUDGET_S = 120.0
DEFAULT_MAX_MEMORY_MB = 2000.0
VI_NS_PER_UPDATE = 4.0
"""Assumed cost of one state x reward backup before any run has calibrated it."""
MAX_ASPECT = 16


class UsageError(ValueError):
    """Bad command-line input (exit status 2)."""


@dataclass
class Calibration:
    """Measured VI throughput, used to predict whether bigger runs fit the budget."""

    ns_per_update: float = VI_NS_PER_UPDATE
    measured: bool = False


@dataclass
class Cell:
    """Accumulated runs of one method at one size."""

    method: str
    states: int
    grid: str
    seconds: list[float] = field(default_factory=list)
    losses: list[float] = field(default_factory=list)
    peaks_mb: list[float] = field(default_factory=list)
    candidates: list[int] = field(default_factory=list)
    observations: list[int] = field(default_factory=list)
    extra: dict[str, object] = field(default_factory=dict)
    skipped: str | None = None

    def as_json(self) -> dict[str, object]:
        """The result object of this cell."""
        base: dict[str, object] = {"method": self.method, "states": self.states, "grid": self.grid}
        if self.skipped is not None and not self.seconds:
            base.update({"skipped": True, "reason": self.skipped, "repeats": 0})
            return base
        base.update({
            "repeats": len(self.seconds),
            "seconds": statistics.median(self.seconds),
            "seconds_min": min(self.seconds),
            "seconds_max": max(self.seconds),
            "policy_loss": float(np.mean(self.losses)),
            "policy_loss_std": float(np.std(self.losses)),
            "peak_mb": max(self.peaks_mb),
            "candidates_mean": float(np.mean(self.candidates)),
            "observations_mean": float(np.mean(self.observations)),
        })
        if self.skipped is not None:
            base["note"] = self.skipped
        base.update(self.extra)
        return base


# ----------------------------------------------------------------------------- arguments


def grid_shape(states: int) -> tuple[int, int]:
    """``(width, height)`` with ``width * height == states``, as square as possible."""
    if states < 4:
        raise UsageError(f"--sizes: {states} states is too small (need at least 4)")
    w = math.isqrt(states)
    while states % w:
        w -= 1
    h = states // w
    if h / w > MAX_ASPECT:
        raise UsageError(f"--sizes: {states} states has no W x H factorisation with aspect "
                         f"<= {MAX_ASPECT} (use e.g. a square number)")
    return h, w  # wider than tall


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse and validate the command line (raises UsageError, or SystemExit(2) from argparse)."""
    ap = argparse.ArgumentParser(
        prog="gcs bench gridworld",
        description="Reproduce Fig. 3 of Michini, Cutler & How (ICRA 2013) on the Grid World.",
    )
    ap.add_argument("--sizes", default="100,10000,1000000",
                    help="comma-separated numbers of states (default: %(default)s)")
    ap.add_argument("--methods", default=",".join(METHODS),
                    help=f"comma-separated subset of {', '.join(METHODS)}")
    ap.add_argument("--repeats", type=int, default=5, help="demonstrations per size (default 5)")
    ap.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    ap.add_argument("--scheduler", default=None,
                    help="dask.distributed scheduler address for bnirl-rtdp-parallel "
                         "(default: local worker processes)")
    ap.add_argument("--workers", type=int, default=None,
                    help="local worker processes for bnirl-rtdp-parallel (default: CPU count)")
    ap.add_argument("--plot", default=None, help="write the log-log figure to this PNG file")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ap.add_argument("--demo-length", type=int, default=None,
                    help="king-move distance of every demonstration leg (default: random end)")
    ap.add_argument("--subgoals", type=int, default=1,
                    help="states the demonstrator visits in turn (default 1)")
    ap.add_argument("--alpha", type=float, default=DEFAULT_ALPHA, help="BNIRL confidence alpha")
    ap.add_argument("--eta", type=float, default=DEFAULT_ETA, help="BNIRL CRP concentration eta")
    ap.add_argument("--sweeps", type=int, default=DEFAULT_SWEEPS, help="Gibbs sweeps")
    ap.add_argument("--abbeel-iters", type=int, default=20, help="projection-method iterations")
    ap.add_argument("--budget-s", type=float, default=DEFAULT_BUDGET_S,
                    help="skip a method at a size if one run is predicted (or measured) to take "
                         "longer than this (default %(default)s s)")
    ap.add_argument("--max-memory-mb", type=float, default=DEFAULT_MAX_MEMORY_MB,
                    help="skip value iteration where its value table alone would exceed this")
    args = ap.parse_args(argv)
    try:
        sizes = [int(x) for x in args.sizes.split(",") if x.strip()]
    except ValueError as exc:
        raise UsageError(f"--sizes: not a comma-separated list of integers: {args.sizes!r}"
                         ) from exc
    if not sizes:
        raise UsageError("--sizes: no sizes given")
    args.shapes = [grid_shape(n) for n in sizes]
    args.size_list = sizes
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise UsageError(f"--methods: unknown method(s) {', '.join(bad) or '(none given)'}; "
                         f"choose from {', '.join(METHODS)}")
    args.method_list = list(dict.fromkeys(methods))
    if args.repeats < 1:
        raise UsageError(f"--repeats must be >= 1, got {args.repeats}")
    if args.subgoals < 1:
        raise UsageError(f"--subgoals must be >= 1, got {args.subgoals}")
    if args.demo_length is not None and args.demo_length < 1:
        raise UsageError(f"--demo-length must be >= 1, got {args.demo_length}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.alpha <= 0 or args.eta <= 0 or args.sweeps < 1 or args.abbeel_iters < 1:
        raise UsageError("--alpha and --eta must be positive, --sweeps and --abbeel-iters >= 1")
    if args.budget_s <= 0 or args.max_memory_mb <= 0:
        raise UsageError("--budget-s and --max-memory-mb must be positive")
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise UsageError(f"--plot: {args.plot}: the figure is written as PNG; use a .png name")
    if args.plot is not None:
        parent = os.path.dirname(os.path.abspath(args.plot))
        if not os.path.isdir(parent):
            raise UsageError(f"--plot: {args.plot}: directory {parent} does not exist")
    if args.demo_length is not None:
        for (w, h), n in zip(args.shapes, sizes, strict=True):
            if args.demo_length > max(w, h) - 1:
                raise UsageError(f"--demo-length {args.demo_length} does not fit a {w} x {h} grid "
                                 f"({n} states)")
    return args


# ----------------------------------------------------------------------------- memory


def _pids_rss_reset(pids: list[int]) -> bool:
    """Reset the peak-RSS high-water mark of the given processes (Linux); False if impossible."""
    ok = True
    for pid in pids:
        try:
            with open(f"/proc/{pid}/clear_refs", "w") as fh:
                fh.write("5")
        except OSError:
            ok = False
    return ok


def _pids_peak_mb(pids: list[int]) -> float:
    """Sum of the peak RSS (VmHWM) of the given processes, in MB."""
    total = 0.0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmHWM:"):
                        total += float(line.split()[1]) / 1024.0
                        break
        except OSError:
            if pid == os.getpid():
                import resource

                total += resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return total


# ----------------------------------------------------------------------------- runs


def demonstration_for(world: GridWorld, seed: int, size_index: int, repeat: int,
                      subgoals: int, distance: int | None) -> Demonstration:
    """The demonstration every method sees for this size and repeat."""
    rng = np.random.default_rng([seed, size_index, repeat, 0])
    return random_demonstration(world, rng, n_subgoals=subgoals, distance=distance)


def predicted_vi_seconds(method: str, world: GridWorld, n_candidates: int, iters: int,
                         cal: Calibration) -> float:
    """Rough run time of a value-iteration method.

    Sweeps to the default tolerance grow with the grid's side (measured: 232 for
    100 x 100, 575 for 316 x 316, 1499 for 1000 x 1000): ``100 + 1.4 max(W, H)``.
    """
    sweeps = 100.0 + 1.4 * max(world.width, world.height)
    columns = n_candidates if method == "bnirl-vi" else iters
    return sweeps * world.n_states * columns * cal.ns_per_update * 1e-9


def vi_memory_mb(method: str, world: GridWorld, n_candidates: int) -> float:
    """Memory of the value tables (two S x G float64 arrays) of a value-iteration method."""
    columns = n_candidates if method == "bnirl-vi" else 1
    return 2.0 * world.n_states * columns * 8 / 2**20


def run_benchmark(args: argparse.Namespace, log: Callable[[str], None]) -> list[Cell]:
    """Run every method at every size; returns one cell per (method, size)."""
    cells: list[Cell] = []
    cals = {m: Calibration() for m in VI_METHODS}
    t_begin = time.perf_counter()
    for size_index, (n_states, (width, height)) in enumerate(zip(args.size_list, args.shapes,
                                                                 strict=True)):
        log(f"building {width} x {height} grid ({n_states} states)")
        spec = WorldSpec(width, height)
        world = world_for(spec)
        demos = [demonstration_for(world, args.seed, size_index, r, args.subgoals, args.demo_length)
                 for r in range(args.repeats)]
        g_max = max(int(np.unique(d.states).size) for d in demos)
        warm_up(spec)
        planner_pool: CandidatePlanner | None = None
        serial_subgoals: dict[int, np.ndarray] = {}
        grid = f"{width}x{height}"
        for method in args.method_list:
            cell = Cell(method, n_states, grid)
            cells.append(cell)
            if method in VI_METHODS:
                need_mb = vi_memory_mb(method, world, g_max)
                if need_mb > args.max_memory_mb:
                    cols = g_max if method == "bnirl-vi" else 1
                    cell.skipped = (f"too large: the value table needs {need_mb:.3g} MB "
                                    f"(2 x {n_states} states x {cols} rewards x 8 B) "
                                    f"> --max-memory-mb {args.max_memory_mb:g}")
                    log(f"[{method}] states={n_states} skipped: {cell.skipped}")
                    continue
                cal = cals[method]
                est = predicted_vi_seconds(method, world, g_max, args.abbeel_iters, cal)
                if est > args.budget_s:
                    cell.skipped = (f"too slow: predicted {est:.0f} s per run "
                                    f"({'calibrated' if cal.measured else 'assumed'} "
                                    f"{cal.ns_per_update:.1f} ns per state-reward backup) "
                                    f"> --budget-s {args.budget_s:g}")
                    log(f"[{method}] states={n_states} skipped: {cell.skipped}")
                    continue
            extra_pids: list[int] = []
            if method == "bnirl-rtdp-parallel" and planner_pool is None:
                t0 = time.perf_counter()
                if args.scheduler:
                    dp = DaskPlanner(args.scheduler)
                    dp.warm_up(spec)
                    planner_pool = dp
                else:
                    planner_pool = LocalPlanner(args.workers, spec)
                cell.extra["setup_s"] = time.perf_counter() - t0
                cell.extra["workers"] = planner_pool.n_workers
                cell.extra["engine"] = "dask.distributed" if args.scheduler else "local processes"
            if method == "bnirl-rtdp-parallel" and isinstance(planner_pool, LocalPlanner):
                extra_pids = planner_pool.worker_pids()
            identical: list[bool] = []
            for r, demo in enumerate(demos):
                pids = [os.getpid(), *extra_pids]
                _pids_rss_reset(pids)
                t0 = time.perf_counter()
                loss, n_cand, subgoals = _run_one(method, world, demo, args, size_index, r,
                                                  planner_pool)
                dt = time.perf_counter() - t0
                cell.seconds.append(dt)
                cell.losses.append(loss)
                cell.peaks_mb.append(_pids_peak_mb(pids))
                cell.candidates.append(n_cand)
                cell.observations.append(demo.n_observations)
                if method == "bnirl-rtdp" and subgoals is not None:
                    serial_subgoals[r] = subgoals
                if (method == "bnirl-rtdp-parallel" and r in serial_subgoals
                        and subgoals is not None):
                    identical.append(bool(np.array_equal(serial_subgoals[r], subgoals)))
                log(f"[{method}] states={n_states} repeat {r + 1}/{args.repeats}: "
                    f"{dt:.3f} s, loss {loss:.3f}, {n_cand} candidates, "
                    f"{demo.n_observations} observations (elapsed "
                    f"{time.perf_counter() - t_begin:.1f} s)")
                if dt > args.budget_s and r + 1 < len(demos):
                    cell.skipped = (f"stopped after {r + 1} repeat(s): {dt:.0f} s per run "
                                    f"> --budget-s {args.budget_s:g}")
                    log(f"[{method}] states={n_states}: {cell.skipped}")
                    break
            if identical:
                cell.extra["identical_to_serial"] = all(identical)
            if method in VI_METHODS and cell.seconds:
                _calibrate(cals[method], method, world, cell.candidates, args.abbeel_iters,
                           cell.seconds)
        if planner_pool is not None:
            planner_pool.close()
    return cells


def _calibrate(cal: Calibration, method: str, world: GridWorld, n_cands: list[int], iters: int,
               seconds: list[float]) -> None:
    """Throughput from the median run at the latest (largest) size, where the sweeps dominate."""
    unit = Calibration(ns_per_update=1.0)
    per_ns = [predicted_vi_seconds(method, world, n, iters, unit) for n in n_cands]
    rates = [s / p for s, p in zip(seconds, per_ns, strict=True) if p > 0]
    if rates:
        cal.ns_per_update = float(statistics.median(rates))
        cal.measured = True


def _run_one(method: str, world: GridWorld, demo: Demonstration, args: argparse.Namespace,
             size_index: int, repeat: int, pool: CandidatePlanner | None
             ) -> tuple[float, int, np.ndarray | None]:
    """One learning run: ``(policy loss, candidates, per-observation subgoals or None)``."""
    rng = np.random.default_rng([args.seed, size_index, repeat, 1])
    if method.startswith("bnirl"):
        planner = "vi" if method == "bnirl-vi" else "rtdp"
        res = learn_bnirl(world, demo, rng, planner=planner, alpha=args.alpha, eta=args.eta,
                          sweeps=args.sweeps,
                          executor=pool if method == "bnirl-rtdp-parallel" else None)
        return res.policy_loss, int(res.candidates.size), res.subgoal_of_observation
    planner = "vi" if method == "abbeel-vi" else "rtdp"
    ab = learn_abbeel(world, demo, planner=planner, max_iter=args.abbeel_iters)
    return ab.policy_loss, int(ab.features.size), None


# ----------------------------------------------------------------------------- output


def format_table(cells: list[Cell]) -> str:
    """Human-readable results table."""
    lines = [f"{'method':<22}{'states':>10}{'repeats':>8}{'seconds':>11}{'loss':>8}{'peak MB':>9}"]
    for c in cells:
        j = c.as_json()
        if j.get("skipped"):
            lines.append(f"{c.method:<22}{c.states:>10}   skipped: {j['reason']}")
        else:
            lines.append(f"{c.method:<22}{c.states:>10}{j['repeats']:>8}{j['seconds']:>11.3f}"
                         f"{j['policy_loss']:>8.3f}{j['peak_mb']:>9.0f}")
    return "\n".join(lines)


def write_plot(cells: list[Cell], path: str, repeats: int) -> None:
    """Fig. 3a (time) and 3b (0-1 loss) versus states, log-log, written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_l) = plt.subplots(1, 2, figsize=(11, 4.2))
    markers = dict(zip(METHODS, ("o", "s", "^", "v", "D"), strict=True))
    styles = dict(zip(METHODS, ("-", "-", "--", "--", ":"), strict=True))
    sizes = dict(zip(METHODS, (9, 9, 7, 7, 5), strict=True))  # overlapping lines stay visible
    for method in METHODS:
        pts = [c for c in cells if c.method == method and c.seconds]
        if not pts:
            continue
        x = [c.states for c in pts]
        kw = dict(marker=markers[method], linestyle=styles[method], markersize=sizes[method],
                  label=LABELS[method])
        ax_t.plot(x, [statistics.median(c.seconds) for c in pts], **kw)
        ax_l.plot(x, [max(float(np.mean(c.losses)), 1e-3) for c in pts], **kw)
    for ax, title, ylab in ((ax_t, "(a) CPU time per demonstration", "seconds (median)"),
                            (ax_l, "(b) 0-1 policy loss", "loss (mean; floored at 1e-3)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("number of states")
        ax.set_ylabel(ylab)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=8)
    fig.suptitle(f"Grid World, {repeats} random demonstrations per size")
    fig.tight_layout()
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".fig3-", suffix=".png", dir=directory)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a figure is for sharing
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)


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
        cells = run_benchmark(args, log)
        if args.plot:
            write_plot(cells, args.plot, args.repeats)
            log(f"wrote {args.plot}")
    except (OSError, RuntimeError, ValueError, TimeoutError) as exc:
        print(f"gcs bench gridworld: error: {exc}", file=sys.stderr)
        return 1
    config = {
        "sizes": args.size_list, "methods": args.method_list, "repeats": args.repeats,
        "seed": args.seed, "subgoals": args.subgoals, "demo_length": args.demo_length,
        "alpha": args.alpha, "eta": args.eta, "sweeps": args.sweeps,
        "abbeel_iters": args.abbeel_iters, "scheduler": args.scheduler,
        "budget_s": args.budget_s, "max_memory_mb": args.max_memory_mb,
        "cpu_count": os.cpu_count(),
    }
    if args.json:
        print(json.dumps({"results": [c.as_json() for c in cells], "config": config}))
    else:
        print(format_table(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
