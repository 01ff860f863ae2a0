"""The paper's RTDP (Michini, Cutler & How, ICRA 2013, section III-A), for one state reward.

Given a reward ``R(s)`` (``w_j`` at a few states, 0 elsewhere) and the
demonstration's states ``s_0 .. s_T`` (*starts*):

1. **Seed.** The sample set ``S~`` is the demonstration's states and every
   state reachable from them in one transition (the nine outcomes of any
   action). It is the same for every reward of a demonstration, so
   :func:`rtdp_subgoal_q` admits it once for all candidates.
2. **Solve the seed set** by value iteration on ``S~`` only, to within ``tol``
   of its fixed point (Gauss-Seidel sweeps in order of king-move distance to
   the rewarded states, extrapolating the slow mode a subgoal creates:
   :func:`bnirl.gridworld.planners.sample_set.accelerated_gauss_seidel`). In
   :func:`rtdp_subgoal_q` the candidates share ``S~``, so by default they are
   solved together, a block of candidates neighbouring on the demonstration at
   a time (``seed_solve="batched"``,
   :func:`~bnirl.gridworld.planners.rtdp_kernels.batched_seed_solve`); the same
   fixed points, each column within ``tol``.
3. **Trial.** Pick a demonstration state uniformly at random (the list
   ``s_0 .. s_T`` as recorded, so a state visited twice is twice as likely) and
   simulate the greedy policy on the current values from it, transitions
   **sampled from the 0.7 / 0.3 slip model** (RTDP's trials, Barto, Bradtke &
   Singh 1995). The greedy action is ``argmax_a V(intended cell of a)`` (slip
   noise); exact ties go to "stay", then the lowest action index. A trial ends
   when the greedy action is "stay" or after ``max_sim_steps`` steps. Every
   visited state and its one-step successors join ``S~``.
4. **Update** (``updates``). ``"trial"`` (default, Barto's RTDP): back up only
   the states that joined and the trial's states, from its end to its start,
   ``trial_passes`` times (two backward passes carry the values found at the
   trial's end back to its start). ``"full"`` (the earlier reading, kept for
   comparison): solve the whole ``S~`` to ``tol`` again.
5. **Stop** when a trial adds no state (the paper's rule as far as its text
   goes: the first greedy trial that adds nothing, often a short one from a
   state near the subgoal, so ``S~`` is not converged in RTDP's sense);
   otherwise run another trial. With ``"trial"`` updates the final ``S~`` is
   then solved to ``tol`` once, so the returned values are within ``tol`` of its
   fixed point whichever updates ran.

What a state outside ``S~`` is worth (``boundary``; the paper does not say):

* ``"stay-put"`` (default): ``S~`` is an MDP of its own, a move that would
  leave it keeps the agent in place (like a wall). Trials run on that MDP too.
* ``"zero-outside"``: every outside state is worth 0 (:data:`OUTSIDE_VALUE`),
  a pessimistic stand-in for "not sampled" (Barto starts unvisited states at an
  optimistic heuristic instead). Trials run on the whole grid. A candidate's
  value then depends on how thick ``S~`` is around it, which moves the
  learned subgoals (``docs/gridworld.md`` has the measurements that chose the
  default).

Randomness comes only from the generator passed in (per reward:
``default_rng([seed, key])`` in :func:`rtdp_subgoal_q`), so runs are
reproducible and independent of how candidates are split over workers. The
growth is recorded: ``sizes[r]`` is the size of the sample set when trial ``r``
ran (the set of round ``r`` is the first ``sizes[r]`` states of
``RTDPResult.states``, which are kept in insertion order).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from bnirl.gridworld.planners import rtdp_kernels as kern
from bnirl.gridworld.planners.rtdp_kernels import OUTSIDE_VALUE
from bnirl.gridworld.planners.sample_set import (
    Inputs,
    RunStats,
    Workspace,
    checked_goal_inputs,
    checked_inputs,
    per_goal,
    release,
)

__all__ = [
    "BOUNDARIES",
    "OUTSIDE_VALUE",
    "SEED_SOLVES",
    "SOLVE_KERNELS",
    "UPDATES",
    "RTDPConfig",
    "RTDPResult",
    "rtdp",
    "rtdp_subgoal_q",
    "seed_blocks",
    "solve_sample_set",
]

BOUNDARIES = ("stay-put", "zero-outside")
"""Readings of the paper's sample-set boundary (module docstring); the first is the default."""
UPDATES = ("trial", "full")
"""Per-round updates: Barto's backups along the trial, or a full re-solve of the sample set."""
SEED_SOLVES = ("batched", "per-candidate")
"""How :func:`rtdp_subgoal_q` solves the shared seed set: all candidates of a block together, or
one candidate at a time (the earlier path, kept for comparison)."""
SOLVE_KERNELS = ("streamlined", "original")
"""Kernel of the per-candidate solves: the same sweeps with the closed form's denominators inverted
once per solve, or the earlier kernel (kept for comparison)."""
DEFAULT_SEED_BLOCK = 32
"""Candidates per block of the batched seed solve (neighbours along the demonstration)."""
DEFAULT_RTDP_TOL = 1e-5
"""Default bound on the distance of the values from the sample-set fixed point."""
DEFAULT_MAX_ROUNDS = 100_000
"""Rounds (simulations) after which RTDP stops unconverged."""
DEFAULT_MAX_SIM_STEPS = 10_000
"""Steps after which one simulation is cut off."""
DEFAULT_TRIAL_PASSES = 2
"""Backward passes over the new states and the trial after each trial (``updates="trial"``)."""


@dataclass(frozen=True)
class RTDPConfig:
    """Options of the paper's RTDP."""

    tol: float = DEFAULT_RTDP_TOL
    """Value-iteration tolerance on the sample set (reward units)."""
    max_rounds: int = DEFAULT_MAX_ROUNDS
    max_sim_steps: int = DEFAULT_MAX_SIM_STEPS
    seed: int = 0
    """Base seed of the simulations (:func:`rtdp_subgoal_q` adds the goal state)."""
    boundary: str = BOUNDARIES[0]
    """What a state outside the sample set is worth: ``"stay-put"`` or ``"zero-outside"``."""
    updates: str = UPDATES[0]
    """``"trial"`` (Barto's backups along each trial) or ``"full"`` (re-solve every round)."""
    trial_passes: int = DEFAULT_TRIAL_PASSES
    seed_solve: str = SEED_SOLVES[0]
    """:func:`rtdp_subgoal_q`'s seed solve: ``"batched"`` (blocks of candidates together) or
    ``"per-candidate"``; the same fixed points, each within ``tol``."""
    seed_block: int = DEFAULT_SEED_BLOCK
    """Candidates per block of the batched seed solve."""
    solve_kernel: str = SOLVE_KERNELS[0]
    """Kernel of the per-candidate solves (final, every round with ``"full"``, the seed with
    ``seed_solve="per-candidate"``): ``"streamlined"`` (denominators inverted once per solve) or
    ``"original"`` (the earlier kernel)."""

    def __post_init__(self) -> None:
        if self.tol <= 0:
            raise ValueError(f"tol must be positive, got {self.tol}")
        if self.max_rounds < 1 or self.max_sim_steps < 1 or self.trial_passes < 1:
            raise ValueError("max_rounds, max_sim_steps and trial_passes must be >= 1")
        if self.boundary not in BOUNDARIES:
            raise ValueError(f"boundary must be one of {BOUNDARIES}, got {self.boundary!r}")
        if self.updates not in UPDATES:
            raise ValueError(f"updates must be one of {UPDATES}, got {self.updates!r}")
        if self.seed_solve not in SEED_SOLVES:
            raise ValueError(f"seed_solve must be one of {SEED_SOLVES}, got {self.seed_solve!r}")
        if self.solve_kernel not in SOLVE_KERNELS:
            raise ValueError(f"solve_kernel must be one of {SOLVE_KERNELS}, got {self.solve_kernel!r}")
        if self.seed_block < 1:
            raise ValueError(f"seed_block must be >= 1, got {self.seed_block}")

    def limits(self) -> Limits:
        """The kernel's view of these options."""
        return Limits(
            float(self.tol),
            int(self.max_rounds),
            int(self.max_sim_steps),
            self.boundary == "stay-put",
            self.updates == "full",
            int(self.trial_passes),
            self.solve_kernel == "streamlined",
        )


class Limits(NamedTuple):
    """Kernel mirror of :class:`RTDPConfig` (numba takes named tuples, not dataclasses)."""

    tol: float
    max_rounds: int
    max_sim_steps: int
    stay_put: bool
    full_solve: bool
    passes: int
    streamlined: bool


@dataclass(frozen=True)
class RTDPResult:
    """The sample set, its values, the Q-values asked for and how the sample set grew."""

    states: np.ndarray
    """(n,) the final sample set, in the order states joined it."""
    values: np.ndarray
    """(n,) values on it (within tol of the sample-set fixed point)."""
    q: np.ndarray
    """(len(query), A) Q-values at the query states."""
    rounds: int
    """Rounds run (trials; each followed by its update unless it added nothing)."""
    sweeps: int
    """Gauss-Seidel sweeps of the solves (seed, final, and every round with ``"full"``)."""
    converged: bool
    """True when a trial added nothing (False: ``max_rounds`` stopped it)."""
    sizes: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    """(rounds,) sample-set size when each round's trial ran."""
    backups: int = 0
    """Single-state backups along the trials (``updates="trial"``)."""


def rtdp(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    reward_states: ArrayLike,
    reward_values: ArrayLike,
    starts: np.ndarray,
    query: np.ndarray | None = None,
    *,
    config: RTDPConfig = RTDPConfig(),
    rng: np.random.Generator | None = None,
    workspace: Workspace | None = None,
) -> RTDPResult:
    """Run the paper's RTDP for one state reward from the demonstration ``starts``.

    Q-values at ``query`` (default: the starts); ``rng`` defaults to
    ``default_rng(config.seed)``.
    """
    inp = checked_inputs(next_state, outcome_prob, gamma, width, reward_states, reward_values, starts, query, workspace)
    gen = rng if rng is not None else np.random.default_rng(config.seed)
    with _seeded(inp) as n0:
        out = kern.run(
            inp.model,
            inp.workspace.arrays,
            n0,
            inp.reward_states,
            inp.reward_values,
            inp.starts,
            inp.query,
            gen,
            config.limits(),
        )
    return RTDPResult(
        states=out.states,
        values=out.values,
        q=out.q,
        rounds=int(out.rounds),
        sweeps=int(out.sweeps),
        converged=bool(out.converged),
        sizes=out.sizes,
        backups=int(out.backups),
    )


def rtdp_subgoal_q(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    goals: np.ndarray,
    starts: np.ndarray,
    query: np.ndarray,
    *,
    c: float = 1.0,
    config: RTDPConfig = RTDPConfig(),
    workspace: Workspace | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(G, len(query), A) Q-values of each goal's eq.-4 reward, and (G, 3) statistics.

    Statistics per goal: final sample-set size, rounds, sweeps. The seed set is
    admitted once for all goals. Goal ``g``'s simulations draw from
    ``default_rng([config.seed, g])``, so any split of ``goals`` over workers
    gives identical results.

    With ``config.seed_solve == "batched"`` the seed set is solved for blocks of
    candidates at once (:func:`seed_blocks`, :func:`~bnirl.gridworld.planners.rtdp_kernels.batched_seed_solve`).
    The blocks are cut from *all* the demonstration's candidates (its unique
    states, from ``starts``), not from ``goals``, and a block is solved whole
    wherever one of its goals is asked for, so a goal's seed values (and hence
    its run) do not depend on how the goals are split over workers.
    """
    inp = checked_goal_inputs(next_state, outcome_prob, gamma, width, goals, c, starts, query, workspace)
    limits = config.limits()
    with _seeded(inp) as n0:
        seed_values, seed_sweeps = _batched_seed(inp, n0, config) if config.seed_solve == "batched" else (None, None)

        def one(i: int) -> RunStats:
            g = inp.reward_states[i : i + 1]
            rng = np.random.default_rng([config.seed, int(g[0])])
            args = (
                inp.model,
                inp.workspace.arrays,
                n0,
                g,
                inp.reward_values[i : i + 1],
                inp.starts,
                inp.query,
                rng,
                limits,
            )
            if seed_values is None or seed_sweeps is None:
                out = kern.run(*args)
            else:
                out = kern.run_seeded(*args, seed_values[:, i], int(seed_sweeps[i]))
            return RunStats(out.states, out.q, out.rounds, out.sweeps)

        return per_goal(inp, one)


def seed_blocks(starts: np.ndarray, block: int) -> list[np.ndarray]:
    """The demonstration's candidates (unique states of ``starts``) in blocks of ``block``, in the
    order of their first visit: neighbours along the demonstration share a block."""
    states, first = np.unique(np.asarray(starts, dtype=np.int64), return_index=True)
    by_visit = states[np.argsort(first, kind="stable")]
    return [by_visit[i : i + block] for i in range(0, by_visit.size, block)]


def _goal_blocks(inp: Inputs, block: int) -> tuple[list[np.ndarray], dict[int, list[int]]]:
    """The blocks (:func:`seed_blocks`, plus a block of its own for a goal that is not a
    demonstration state) holding at least one of the call's goals, and each goal's indices."""
    todo: dict[int, list[int]] = {}
    for i, g in enumerate(inp.reward_states):
        todo.setdefault(int(g), []).append(i)
    blocks = seed_blocks(inp.starts, block)
    candidates = {int(g) for blk in blocks for g in blk}
    blocks += [np.array([g], dtype=np.int64) for g in todo if g not in candidates]
    return [blk for blk in blocks if any(int(g) in todo for g in blk)], todo


def _block_seed(inp: Inputs, n0: int, config: RTDPConfig, problem: tuple, blk: np.ndarray) -> tuple:
    """(n0, b) seed-set values of a block's goals (each with the call's reward ``c``) and their sweeps."""
    succ, n_self = problem
    c = float(inp.reward_values[0])
    rv = np.full(blk.size, c)
    v = np.zeros((n0, blk.size))
    sw = kern.batched_seed_solve(
        inp.model, inp.workspace.arrays, n0, succ, n_self, np.ascontiguousarray(blk), rv, float(config.tol), v
    )
    return v, sw, rv


def _batched_seed(inp: Inputs, n0: int, config: RTDPConfig) -> tuple[np.ndarray, np.ndarray]:
    """(n0, G) seed-set values of every goal and (G,) their sweeps, block by block (the blocks
    holding at least one goal, each solved whole)."""
    problem = kern.seed_problem(inp.model, inp.workspace.arrays, n0, config.boundary == "stay-put")
    values = np.empty((n0, inp.reward_states.size), order="F")  # a goal's column is contiguous
    sweeps = np.zeros(inp.reward_states.size, dtype=np.int64)
    blocks, todo = _goal_blocks(inp, config.seed_block)
    for blk in blocks:
        v, sw, _ = _block_seed(inp, n0, config, problem, blk)
        for col, g in enumerate(blk):
            for i in todo.get(int(g), ()):
                values[:, i] = v[:, col]
                sweeps[i] = sw[col]
    return values, sweeps


class _seeded:
    """The demonstration's seed set admitted to the workspace for the ``with`` block (its size),
    and the workspace left clean afterwards."""

    def __init__(self, inp: Inputs) -> None:
        self._inp = inp
        self._n0 = 0

    def __enter__(self) -> int:
        self._n0 = int(kern.seed_set(self._inp.model, self._inp.workspace.arrays, self._inp.starts))
        return self._n0

    def __exit__(self, *exc: object) -> None:
        release(self._inp.workspace.arrays, self._n0, np.empty(0, dtype=np.int64))


def solve_sample_set(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    reward_states: ArrayLike,
    reward_values: ArrayLike,
    states: np.ndarray,
    *,
    tol: float = DEFAULT_RTDP_TOL,
    boundary: str = BOUNDARIES[0],
    workspace: Workspace | None = None,
) -> np.ndarray:
    """Values of the solve step on a given sample set under ``boundary``, in the order of ``states``.

    Re-solves a round recorded by :attr:`RTDPResult.sizes` (Fig. 1), or the
    whole grid (where it is exact value iteration under either boundary).
    """
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary must be one of {BOUNDARIES}, got {boundary!r}")
    inp = checked_inputs(next_state, outcome_prob, gamma, width, reward_states, reward_values, states, None, workspace)
    st = np.unique(inp.starts)
    vals = kern.solve_given(
        inp.model, inp.workspace.arrays, inp.reward_states, inp.reward_values, st, tol, boundary == "stay-put"
    )
    return vals[np.searchsorted(st, inp.starts)]
