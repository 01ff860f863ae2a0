"""Per-candidate planning in parallel: serial, local worker processes, or a Dask cluster.

BNIRL's candidate subgoals are known before sampling (the observed states), so
the Q-values of every candidate can be computed independently and in any
order (the paper's 25-core result). The work is split into contiguous chunks
of candidates; each chunk is planned by :func:`plan_chunk` wherever it runs and
the chunks are put back together in order. Every candidate's computation is
deterministic (the paper RTDP's simulations draw from a generator seeded by the
run's seed and the candidate's state), so serial, local-process and Dask runs
give identical arrays.

* :class:`SerialPlanner` -- in this process.
* :class:`LocalPlanner` -- a ``concurrent.futures.ProcessPoolExecutor`` (spawned
  workers, each building the world once in its initializer).
* :class:`DaskPlanner` -- a ``dask.distributed`` cluster given its scheduler
  address (``tcp://host:port``): users with a cluster use a real engine.

Workers receive only the world's parameters and rebuild its neighbour table
(cached per process), never the 36 MB table itself.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.planners.rtdp import RTDPConfig, rtdp_subgoal_q, seed_blocks
from bnirl.gridworld.planners.rtdp_farfield import FarFieldConfig, farfield_subgoal_q
from bnirl.gridworld.planners.sample_set import Workspace
from bnirl.gridworld.planners.value_iteration import DEFAULT_CHUNK_MB, DEFAULT_TOL, subgoal_q_streamed

PLANNERS = ("vi", "rtdp", "rtdp-farfield")
"""Exact value iteration, the paper's RTDP, and far-field RTDP (ours)."""


@dataclass(frozen=True)
class WorldSpec:
    """Parameters that rebuild a :class:`GridWorld` in any process."""

    width: int
    height: int
    p_success: float = 0.7
    gamma: float = 0.99

    @classmethod
    def of(cls, world: GridWorld) -> WorldSpec:
        """The spec of an existing world."""
        return cls(world.width, world.height, world.p_success, world.gamma)


@dataclass(frozen=True)
class PlanOptions:
    """How each candidate's subgoal reward is planned (one record per planner)."""

    planner: str = "rtdp"
    c: float = 1.0
    """Subgoal reward (eq. 4)."""
    vi_tol: float = DEFAULT_TOL
    """Exact value iteration: proven bound on max |V - V*|."""
    vi_chunk_mb: float = DEFAULT_CHUNK_MB
    """Exact value iteration: working-set budget of one chunk of reward columns."""
    rtdp: RTDPConfig = field(default_factory=RTDPConfig)
    """The paper's RTDP (its ``seed`` makes the simulations reproducible)."""
    farfield: FarFieldConfig = field(default_factory=FarFieldConfig)
    """Far-field RTDP."""

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")


@dataclass(frozen=True)
class PlanTask:
    """One chunk of candidates to plan."""

    spec: WorldSpec
    options: PlanOptions
    goals: np.ndarray
    starts: np.ndarray
    query: np.ndarray


@dataclass(frozen=True)
class PlanResult:
    """Q-values of a chunk at the query states and per-candidate planner statistics."""

    q: np.ndarray
    """(g, n_query, A)."""
    stats: np.ndarray
    """(g, 3): sample-set size, rounds, sweeps (VI: S, 1, sweeps)."""


@functools.lru_cache(maxsize=2)
def world_for(spec: WorldSpec) -> GridWorld:
    """The world of a spec, built once per process."""
    return GridWorld(spec.width, spec.height, spec.p_success, spec.gamma)


@functools.lru_cache(maxsize=2)
def _workspace(spec: WorldSpec) -> Workspace:
    return Workspace(spec.width * spec.height)


def plan_chunk(task: PlanTask) -> PlanResult:
    """Plan every goal of a chunk: Q at the query states under each goal's eq.-4 reward."""
    world = world_for(task.spec)
    opt = task.options
    goals = np.asarray(task.goals, dtype=np.int64)
    stats = np.zeros((goals.size, 3), dtype=np.int64)
    if goals.size == 0:
        return PlanResult(np.empty((0, task.query.shape[0], 9)), stats)
    if opt.planner == "vi":
        q, sweeps = subgoal_q_streamed(
            world.next_state,
            world.outcome_prob,
            world.gamma,
            goals,
            task.query,
            c=opt.c,
            tol=opt.vi_tol,
            chunk_mb=opt.vi_chunk_mb,
        )
        stats[:, 0] = world.n_states
        stats[:, 1] = 1
        stats[:, 2] = sweeps
        return PlanResult(q, stats)
    args = (world.next_state, world.outcome_prob, world.gamma, world.width, goals, task.starts, task.query)
    workspace = _workspace(task.spec)
    if opt.planner == "rtdp":  # one call per planner, so each gets its own config type
        q, stats = rtdp_subgoal_q(*args, c=opt.c, config=opt.rtdp, workspace=workspace)
    else:
        q, stats = farfield_subgoal_q(*args, c=opt.c, config=opt.farfield, workspace=workspace)
    return PlanResult(q, stats)


def split_tasks(
    spec: WorldSpec, options: PlanOptions, goals: np.ndarray, starts: np.ndarray, query: np.ndarray, n_chunks: int
) -> list[PlanTask]:
    """Contiguous, near-equal chunks of the candidate list."""
    goals = np.asarray(goals, dtype=np.int64)
    n_chunks = max(1, min(n_chunks, goals.size))
    bounds = np.linspace(0, goals.size, n_chunks + 1).round().astype(int)
    return [
        PlanTask(spec, options, goals[lo:hi], starts, query) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)
    ]


def ordered_tasks(
    spec: WorldSpec, options: PlanOptions, goals: np.ndarray, starts: np.ndarray, query: np.ndarray, n_chunks: int
) -> tuple[list[PlanTask], np.ndarray]:
    """Chunks of the candidate list for workers, and the order of the goals they hold (``perm``: the
    chunks' goals, concatenated, are ``goals[perm]``).

    With the paper's RTDP and its batched seed solve, the goals go in blocks
    (:func:`~bnirl.gridworld.planners.rtdp.seed_blocks`) and chunks are cut at
    block boundaries, so no block is solved by two workers; otherwise
    :func:`split_tasks` (contiguous chunks, ``perm`` the identity).
    """
    goals = np.asarray(goals, dtype=np.int64)
    if options.planner != "rtdp" or options.rtdp.seed_solve != "batched" or goals.size == 0:
        return split_tasks(spec, options, goals, starts, query, n_chunks), np.arange(goals.size)
    blocks = seed_blocks(starts, options.rtdp.seed_block)
    where = {int(g): (b, i) for b, blk in enumerate(blocks) for i, g in enumerate(blk)}
    key = [where.get(int(g), (len(blocks), 0)) for g in goals]
    perm = np.array(sorted(range(goals.size), key=lambda i: (key[i], i)), dtype=np.int64)
    block_of = np.array([key[i][0] for i in perm])
    cuts = np.flatnonzero(np.diff(block_of)) + 1  # where a new block starts
    n_chunks = max(1, min(n_chunks, goals.size))
    bounds = [0]
    for ideal in np.linspace(0, goals.size, n_chunks + 1)[1:-1]:
        if cuts.size:
            cut = int(cuts[np.argmin(np.abs(cuts - ideal))])
            if cut > bounds[-1]:
                bounds.append(cut)
    bounds.append(goals.size)
    ordered = goals[perm]
    tasks = [
        PlanTask(spec, options, ordered[lo:hi], starts, query) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)
    ]
    return tasks, perm


def restore_order(result: PlanResult, perm: np.ndarray) -> PlanResult:
    """The joined result of :func:`ordered_tasks`' chunks back in the order of the goals given."""
    q = np.empty_like(result.q)
    stats = np.empty_like(result.stats)
    q[perm] = result.q
    stats[perm] = result.stats
    return PlanResult(q, stats)


def join_results(results: Sequence[PlanResult]) -> PlanResult:
    """Concatenate chunk results in order."""
    return PlanResult(np.concatenate([r.q for r in results]), np.concatenate([r.stats for r in results]))


class CandidatePlanner(Protocol):
    """Something that plans all candidates and returns them in order."""

    n_workers: int

    def plan(
        self, spec: WorldSpec, options: PlanOptions, goals: np.ndarray, starts: np.ndarray, query: np.ndarray
    ) -> PlanResult: ...

    def close(self) -> None: ...


class SerialPlanner:
    """All candidates in this process, one after another."""

    n_workers = 1

    def plan(
        self, spec: WorldSpec, options: PlanOptions, goals: np.ndarray, starts: np.ndarray, query: np.ndarray
    ) -> PlanResult:
        """Plan every candidate here."""
        return plan_chunk(PlanTask(spec, options, np.asarray(goals, dtype=np.int64), starts, query))

    def close(self) -> None:
        """Nothing to release."""


def _init_worker(spec: WorldSpec | None, planner: str) -> None:
    """Build the world and load or compile the kernels before the first task arrives."""
    if spec is not None:
        warm_up(spec, planner)


def warm_up(spec: WorldSpec, planner: str = "rtdp") -> None:
    """Build the world (and the far-field table if the planner needs it); load the kernels."""
    world = world_for(spec)
    s = np.array([0], dtype=np.int64)
    goal = np.array([min(1, world.n_states - 1)], dtype=np.int64)
    plan_chunk(PlanTask(spec, PlanOptions(planner), goal, s, s))


class LocalPlanner:
    """A pool of local worker processes (spawned), the embedded default for parallel BNIRL.

    Given ``spec``, every worker starts now and warms up for ``planner``
    (world, kernels, tables), so the pool's construction time is its whole
    set-up cost.
    """

    def __init__(
        self,
        n_workers: int | None = None,
        spec: WorldSpec | None = None,
        chunks_per_worker: int = 4,
        planner: str = "rtdp",
    ) -> None:
        self.n_workers = max(1, n_workers or os.cpu_count() or 1)
        self.chunks_per_worker = chunks_per_worker
        self._pool = ProcessPoolExecutor(
            max_workers=self.n_workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(spec, planner),
        )
        if spec is not None:  # make every worker start (and warm up) now
            list(self._pool.map(_noop, range(self.n_workers)))

    def plan(
        self, spec: WorldSpec, options: PlanOptions, goals: np.ndarray, starts: np.ndarray, query: np.ndarray
    ) -> PlanResult:
        """Plan the candidates in chunks across the worker processes."""
        tasks, perm = ordered_tasks(spec, options, goals, starts, query, self.n_workers * self.chunks_per_worker)
        return restore_order(join_results(list(self._pool.map(plan_chunk, tasks))), perm)

    def close(self) -> None:
        """Stop the worker processes."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> LocalPlanner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _noop(i: int) -> int:
    return i


class DaskPlanner:
    """Candidates planned on a ``dask.distributed`` cluster at ``address``."""

    def __init__(self, address: str, chunks_per_worker: int = 4, timeout_s: float = 30.0) -> None:
        from distributed import Client

        self._client = Client(address, timeout=timeout_s, set_as_default=False)
        workers = self._client.scheduler_info().get("workers", {})
        threads = sum(int(w.get("nthreads", 1)) for w in workers.values())
        self.n_workers = max(1, threads)
        self.chunks_per_worker = chunks_per_worker

    def warm_up(self, spec: WorldSpec, planner: str = "rtdp") -> None:
        """Build the world and load the kernels (and tables) on every worker."""
        self._client.run(warm_up, spec, planner)

    def plan(
        self, spec: WorldSpec, options: PlanOptions, goals: np.ndarray, starts: np.ndarray, query: np.ndarray
    ) -> PlanResult:
        """Plan the candidates in chunks on the cluster."""
        tasks, perm = ordered_tasks(spec, options, goals, starts, query, self.n_workers * self.chunks_per_worker)
        futures = self._client.map(plan_chunk, tasks, pure=False)
        return restore_order(join_results(self._client.gather(futures)), perm)

    def close(self) -> None:
        """Disconnect from the scheduler (the cluster keeps running)."""
        self._client.close()

    def __enter__(self) -> DaskPlanner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
