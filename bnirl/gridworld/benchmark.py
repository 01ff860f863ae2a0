"""Fig. 3 runs: every method on the same demonstrations, timed the way a user pays for them.

Protocol (the paper's "averaged over 30 samples"): per size, ``repeats``
random demonstrations (seeded by size and repeat), the same for every method.
A run is one learning problem: planning, likelihood and Gibbs sampling for
BNIRL, the whole projection loop for Abbeel & Ng.

Timing. Before anything is timed every numba kernel is loaded or compiled by
running every method on a tiny world (:mod:`bnirl.gridworld.warmup`); that
cost is paid once per process and reported once (``jit_warmup_seconds``).
What a fresh run of one method pays on top is its *set-up*
(``setup_seconds``): the far-field table for the far-field methods
(``FarField.build_seconds``), the start of the worker pool for the parallel
method (spawn, kernel loading and world building in every worker), nothing
for the others. ``seconds`` and its statistics are per demonstration and
*include* the set-up (``run_seconds`` is the mean without it). Building the
Grid World itself (the problem, the same for every method) is reported per
size (``world_seconds``), not charged to any method.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from bnirl.gridworld.abbeel import AbbeelOptions, learn_abbeel
from bnirl.gridworld.cells import Cell, RunRecord
from bnirl.gridworld.demos import GridDemonstration, random_demonstration
from bnirl.gridworld.evaluation import bnirl_paper_loss, linear_paper_loss, target_agreement
from bnirl.gridworld.learn import learn_bnirl
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.memory import peak_mb, process_tree, reset_peak
from bnirl.gridworld.methods import METHODS, Method
from bnirl.gridworld.metrics import DEFAULT_TIE_TOL
from bnirl.gridworld.parallel import CandidatePlanner, DaskPlanner, LocalPlanner, WorldSpec, world_for
from bnirl.gridworld.planners.rtdp import RTDPConfig
from bnirl.gridworld.planners.value_iteration import ARRAYS_PER_COLUMN, DEFAULT_CHUNK_MB, chunk_columns
from bnirl.gridworld.warmup import compile_kernels, far_field_setup

__all__ = ["METHODS", "BenchConfig", "SweepOutcome", "demonstration_for", "run_benchmark"]

VI_NS_PER_UPDATE = 4.0
"""Assumed cost of one state x reward backup before any run has calibrated it."""


@dataclass(frozen=True)
class BenchConfig:
    """Everything a sweep needs (built from the command line by :mod:`bnirl.gridworld.fig3`)."""

    shapes: list[tuple[int, int]]
    """``(width, height)`` of each size, in order."""
    methods: list[str]
    repeats: int = 30
    first_repeat: int = 0
    """Index of the first demonstration: a sweep runs demonstrations ``first_repeat`` ...
    ``first_repeat + repeats - 1`` of each size, so a long cell can be run in parts."""
    seed: int = 0
    subgoals: int = 1
    demo_length: int | None = None
    alpha: float = 10.0
    eta: float = 0.1
    sweeps: int = 200
    abbeel_iters: int = 20
    scheduler: str | None = None
    workers: int | None = None
    budget_s: float = 120.0
    cell_budget_s: float | None = None
    """Stop a method at a size after the repeat that takes its summed run time past this
    (the repeats done are reported, with a note); None: run every repeat."""
    max_memory_mb: float = 2000.0
    vi_chunk_mb: float = DEFAULT_CHUNK_MB
    tie_tol: float = DEFAULT_TIE_TOL


@dataclass
class Calibration:
    """Measured VI throughput, used to predict whether bigger runs fit the budget."""

    ns_per_update: float = VI_NS_PER_UPDATE
    measured: bool = False


@dataclass(frozen=True)
class SweepOutcome:
    """Cells of a sweep and the one-off costs measured on the way."""

    cells: list[Cell]
    jit_warmup_seconds: float
    farfield_table_seconds: float | None
    world_seconds: dict[int, float]
    wall_seconds: float


# ----------------------------------------------------------------------------- runs


def demonstration_for(
    world: GridWorld, seed: int, repeat: int, subgoals: int, distance: int | None
) -> GridDemonstration:
    """The demonstration every method sees for this size and repeat.

    Seeded by the number of states (not the size's position on the command line),
    so sizes run in separate invocations see the same demonstrations.
    """
    rng = np.random.default_rng([seed, world.n_states, repeat, 0])
    return random_demonstration(world, rng, n_subgoals=subgoals, distance=distance)


def predicted_vi_seconds(method: Method, world: GridWorld, n_candidates: int, iters: int, cal: Calibration) -> float:
    """Rough run time of a value-iteration method.

    Sweeps to the default tolerance grow with the grid's side (measured: 232 for
    100 x 100, 575 for 316 x 316, 1499 for 1000 x 1000): ``100 + 1.4 max(W, H)``.
    """
    sweeps = 100.0 + 1.4 * max(world.width, world.height)
    columns = n_candidates if method.learner == "bnirl" else iters
    return sweeps * world.n_states * columns * cal.ns_per_update * 1e-9


def vi_memory_mb(method: Method, world: GridWorld, n_candidates: int, chunk_mb: float) -> float:
    """Peak memory of the value tables of a value-iteration method, plus the neighbour table.

    BNIRL streams its reward columns in chunks (:func:`chunk_columns`); Abbeel
    solves one reward per iteration.
    """
    columns = min(n_candidates, chunk_columns(world.n_states, chunk_mb))
    if method.learner == "abbeel":
        columns = 1
    tables = ARRAYS_PER_COLUMN * world.n_states * columns * 8
    return (tables + world.next_state.nbytes) / 2**20


def vi_skip_reason(method: Method, world: GridWorld, g_max: int, cfg: BenchConfig, cal: Calibration) -> str | None:
    """Why a value-iteration method cannot run at this size (memory or predicted time), or None."""
    need_mb = vi_memory_mb(method, world, g_max, cfg.vi_chunk_mb)
    if need_mb > cfg.max_memory_mb:
        return (
            f"too large: value tables and neighbour table need {need_mb:.3g} MB > --max-memory-mb {cfg.max_memory_mb:g}"
        )
    est = predicted_vi_seconds(method, world, g_max, cfg.abbeel_iters, cal)
    if est > cfg.budget_s:
        return (
            f"too slow: predicted {est:.0f} s per run "
            f"({'calibrated' if cal.measured else 'assumed'} {cal.ns_per_update:.1f} ns per "
            f"state-reward backup) > --budget-s {cfg.budget_s:g}"
        )
    return None


def run_once(
    method: Method,
    world: GridWorld,
    demo: GridDemonstration,
    cfg: BenchConfig,
    repeat: int,
    pool: CandidatePlanner | None,
) -> RunRecord:
    """One learning run of ``method`` on ``demo``, timed and with its peak memory, then scored
    with the paper's loss (exact Q*, timed apart as ``eval_seconds``)."""
    pids = process_tree()
    reset_peak(pids)
    rtdp = RTDPConfig(boundary=method.boundary)
    t0 = time.perf_counter()
    if method.learner == "bnirl":
        rng = np.random.default_rng([cfg.seed, world.n_states, repeat, 1])
        res = learn_bnirl(
            world,
            demo,
            rng,
            planner=method.planner,
            alpha=cfg.alpha,
            eta=cfg.eta,
            sweeps=cfg.sweeps,
            executor=pool if method.parallel else None,
            tie_tol=cfg.tie_tol,
            rtdp=rtdp,
        )
        seconds = time.perf_counter() - t0
        mem = peak_mb(pids)
        subgoals = res.subgoal_of_observation
        paper = bnirl_paper_loss(world, demo, subgoals, tie_tol=cfg.tie_tol)
        extra: dict[str, Any] = {
            "planner_loss": res.policy_loss,
            "planner_loss_count": float(res.policy_loss_count),
            "partitions": float(res.posterior.n_partitions),
            "candidates": int(res.candidates.size),
            **_planner_fields(method, res.planner_stats),
        }
    else:
        sim_seed = int(np.random.SeedSequence([cfg.seed, world.n_states, repeat, 2]).generate_state(1)[0])
        ab = learn_abbeel(
            world,
            demo,
            options=AbbeelOptions(
                planner=method.planner,
                max_iter=cfg.abbeel_iters,
                tie_tol=cfg.tie_tol,
                rtdp=RTDPConfig(seed=sim_seed, boundary=method.boundary),
            ),
        )
        seconds = time.perf_counter() - t0
        mem = peak_mb(pids)
        subgoals = np.full(demo.n_observations, ab.output_subgoal, dtype=np.int64)
        paper = linear_paper_loss(world, demo, ab.features, ab.output_weights, tie_tol=cfg.tie_tol)
        extra = {
            "planner_loss": ab.policy_loss,
            "planner_loss_count": float(ab.policy_loss_count),
            "loss_mixture": ab.policy_loss_mixture,
            "loss_count_mixture": ab.policy_loss_count_mixture,
            "candidates": int(ab.features.size),
            **_planner_fields(method, ab.planner_stats),
        }
    agree, dist = target_agreement(world, demo, subgoals)
    return RunRecord(
        seconds=seconds,
        loss=paper.fraction,
        loss_count=float(paper.count),
        observations=demo.n_observations,
        peak_mb=mem,
        eval_seconds=paper.seconds,
        target_agreement=agree,
        target_distance=dist,
        subgoals=subgoals,
        load_1min=os.getloadavg()[0],
        **extra,
    )


def _planner_fields(method: Method, stats: np.ndarray) -> dict[str, float]:
    """Rounds, sample-set size and growth of an RTDP method's planner runs."""
    if not method.uses_rtdp:
        return {}
    return {
        "rounds": float(np.mean(stats[:, 1])),
        "sample_states": float(np.mean(stats[:, 0])),
        "grew": float(np.mean(stats[:, 1] > 1)),
    }


def start_pool(cfg: BenchConfig, spec: WorldSpec) -> tuple[CandidatePlanner, dict[str, object]]:
    """The parallel method's planner pool, warmed up for ``spec``; with its description."""
    if cfg.scheduler:
        dp = DaskPlanner(cfg.scheduler)
        dp.warm_up(spec)
        return dp, {"workers": dp.n_workers, "engine": "dask.distributed"}
    pool = LocalPlanner(cfg.workers, spec)
    return pool, {"workers": pool.n_workers, "engine": "local processes"}


Checkpoint = Callable[[], None]
"""Called after every repeat (e.g. to write the results so far to a file)."""


def _no_checkpoint() -> None:
    return None


def run_cell(
    cell: Cell,
    world: GridWorld,
    demos: list[GridDemonstration],
    cfg: BenchConfig,
    pool: CandidatePlanner | None,
    log: Callable[[str], None],
    checkpoint: Checkpoint = _no_checkpoint,
) -> None:
    """Run ``cell``'s method on every demonstration (stopping early past the time budget)."""
    for r, demo in enumerate(demos):
        rec = run_once(cell.method, world, demo, cfg, cfg.first_repeat + r, pool)
        cell.runs.append(rec)
        checkpoint()
        log(
            f"[{cell.method.name}] states={cell.states} repeat {r + 1}/{len(demos)} "
            f"(demonstration {cfg.first_repeat + r}): "
            f"{rec.seconds:.3f} s, loss {rec.loss:.3f} ({rec.loss_count:g} of "
            f"{rec.observations}), {rec.candidates} candidates"
        )
        if r + 1 < len(demos) and (note := _stop_note(cell, cfg, r + 1)):
            cell.skipped = note
            log(f"[{cell.method.name}] states={cell.states}: {cell.skipped}")
            return


def _stop_note(cell: Cell, cfg: BenchConfig, done: int) -> str | None:
    """Why ``cell`` stops after ``done`` repeats (a run past ``budget_s``, or the cell past
    ``cell_budget_s``), or None to go on."""
    last_s = cell.runs[-1].seconds
    if last_s > cfg.budget_s:
        return f"stopped after {done} repeat(s): {last_s:.0f} s per run > --budget-s {cfg.budget_s:g}"
    total_s = sum(r.seconds for r in cell.runs)
    if cfg.cell_budget_s is not None and total_s > cfg.cell_budget_s:
        return (
            f"stopped after {done} of {cfg.repeats} repeats: {total_s:.0f} s of runs "
            f"> --cell-budget-s {cfg.cell_budget_s:g}"
        )
    return None


def run_size(
    shape: tuple[int, int],
    cfg: BenchConfig,
    cals: dict[str, Calibration],
    farfield_s: float | None,
    log: Callable[[str], None],
    cells: list[Cell] | None = None,
    checkpoint: Checkpoint = _no_checkpoint,
) -> tuple[list[Cell], float]:
    """Every method at one size, appended to ``cells``; returns them and the world's build time."""
    width, height = shape
    t0 = time.perf_counter()
    spec = WorldSpec(width, height)
    world = world_for(spec)
    world_s = time.perf_counter() - t0
    demos = [
        demonstration_for(world, cfg.seed, r, cfg.subgoals, cfg.demo_length)
        for r in range(cfg.first_repeat, cfg.first_repeat + cfg.repeats)
    ]
    g_max = max(int(np.unique(d.states).size) for d in demos)
    log(f"{width} x {height} grid ({world.n_states} states, built in {world_s:.2f} s)")
    cells = [] if cells is None else cells
    for name in cfg.methods:
        method = METHODS[name]
        cell = Cell(method, world.n_states, f"{width}x{height}", first_repeat=cfg.first_repeat)
        cells.append(cell)
        if method.planner == "vi":
            cell.skipped = vi_skip_reason(method, world, g_max, cfg, cals[name])
            if cell.skipped:
                log(f"[{name}] states={world.n_states} skipped: {cell.skipped}")
                continue
        if method.planner == "rtdp-farfield":
            cell.setup_seconds = float(farfield_s or 0.0)
        _run_method(cell, world, demos, cfg, spec, log, checkpoint)
        if method.planner == "vi" and cell.runs:
            _calibrate(cals[name], method, world, cell, cfg.abbeel_iters)
    return cells, world_s


def _run_method(
    cell: Cell,
    world: GridWorld,
    demos: list[GridDemonstration],
    cfg: BenchConfig,
    spec: WorldSpec,
    log: Callable[[str], None],
    checkpoint: Checkpoint,
) -> None:
    """Run a cell, starting (and timing) the parallel method's pool as its set-up."""
    if not cell.method.parallel:
        run_cell(cell, world, demos, cfg, None, log, checkpoint)
        return
    t0 = time.perf_counter()
    pool, info = start_pool(cfg, spec)
    cell.setup_seconds = time.perf_counter() - t0
    cell.extra.update(info)
    try:
        run_cell(cell, world, demos, cfg, pool, log, checkpoint)
    finally:
        pool.close()


def _calibrate(cal: Calibration, method: Method, world: GridWorld, cell: Cell, iters: int) -> None:
    """Throughput from the runs at the latest (largest) size, where the sweeps dominate."""
    unit = Calibration(ns_per_update=1.0)
    rates = [
        r.seconds / p for r in cell.runs if (p := predicted_vi_seconds(method, world, r.candidates, iters, unit)) > 0
    ]
    if rates:
        cal.ns_per_update = float(np.median(rates))
        cal.measured = True


def run_benchmark(
    cfg: BenchConfig, log: Callable[[str], None], progress: Callable[[SweepOutcome], None] | None = None
) -> SweepOutcome:
    """Warm up, then every method at every size (module docstring).

    ``progress``, if given, receives the outcome so far after every repeat (the
    cell in progress holds the repeats done), so a long sweep can be saved as
    it goes.
    """
    t_begin = time.perf_counter()
    farfield = any(METHODS[m].planner == "rtdp-farfield" for m in cfg.methods)
    jit_s = compile_kernels(farfield=farfield)
    farfield_s = far_field_setup().build_seconds if farfield else None
    log(f"kernels ready in {jit_s:.2f} s" + (f"; far-field table {farfield_s:.2f} s" if farfield_s is not None else ""))
    cals = {m: Calibration() for m in cfg.methods if METHODS[m].planner == "vi"}
    cells: list[Cell] = []
    world_s: dict[int, float] = {}

    def outcome() -> SweepOutcome:
        return SweepOutcome(list(cells), jit_s, farfield_s, dict(world_s), time.perf_counter() - t_begin)

    def checkpoint() -> None:
        if progress is not None:
            progress(outcome())

    for shape in cfg.shapes:
        _, seconds = run_size(shape, cfg, cals, farfield_s, log, cells, checkpoint)
        world_s[shape[0] * shape[1]] = seconds
    return outcome()
