"""The paper's RTDP (Michini, Cutler & How, ICRA 2013, section III-A), for one state reward.

Given a reward ``R(s)`` (``w_j`` at a few states, 0 elsewhere) and the
demonstration's states ``s_0 .. s_T`` (*starts*):

1. **Seed.** The sample set ``S~`` is the demonstration's states and every
   state reachable from them in one transition (the nine outcomes of any
   action).
2. **Solve.** Value iteration on ``S~`` only. A state outside ``S~`` is worth
   **0** (:data:`OUTSIDE_VALUE`): the paper's implicit choice, a stand-in for
   "not yet sampled", not an estimate of its true value (which is positive for
   a subgoal reward). Solved to within ``tol`` of the sample-set fixed point,
   warm-started from the previous round (new states start at 0), by
   Gauss-Seidel sweeps in order of king-move distance to the rewarded states
   with extrapolation of the slow mode a subgoal creates
   (:func:`bnirl.gridworld.planners.sample_set.accelerated_gauss_seidel`).
3. **Grow.** Pick a demonstration state uniformly at random (the list
   ``s_0 .. s_T`` as recorded, so a state visited twice is twice as likely) and
   simulate the greedy policy on the current values from it. Transitions are
   **sampled from the 0.7 / 0.3 slip model** (the chosen move with 0.7, each
   other outcome with 0.0375), as in RTDP's trials (Barto, Bradtke & Singh
   1995), not the chosen move deterministically. The greedy action is
   ``argmax_a Q(s, a)``, which for slip noise is ``argmax_a V(intended cell of
   a)``; exact ties go to "stay", then the lowest action index. A simulation
   ends when the greedy action is "stay" (the agent rests: at a subgoal, or
   where every successor is worth the same, e.g. all outside) or after
   ``max_sim_steps`` steps. Every visited state and its one-step successors
   join ``S~``.
4. **Stop** when a simulation adds no state; otherwise re-solve (step 2) and
   simulate again. One simulation per round.

Randomness comes only from the generator passed in (per reward:
``default_rng([seed, key])`` in :func:`rtdp_subgoal_q`), so runs are
reproducible and independent of how candidates are split over workers. The
growth is recorded: ``sizes[r]`` is the size of the sample set solved in round
``r`` (the set of round ``r`` is the first ``sizes[r]`` states of
``RTDPResult.states``, which are kept in insertion order).

Where this loses accuracy against exact value iteration: states near the edge
of ``S~`` see 0 beyond it, so their values are too low by an amount that grows
with the distance to the subgoal; a greedy action that leads along the middle
of the sample set beats the demonstrator's when the demonstrator's intended
cell lies at the edge (after a slip the demonstration runs off-centre). Growth
thickens ``S~`` only where simulations go. ``docs/gridworld.md`` reports the
measured gap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np

from bnirl.gridworld.mdp import STAY
from bnirl.gridworld.planners.sample_set import (
    RunStats,
    Workspace,
    accelerated_gauss_seidel,
    admit,
    checked_goal_inputs,
    checked_inputs,
    distance_order,
    load_rewards,
    local_problem,
    make_targets,
    per_goal,
    positive_states,
    q_from_successors,
    release,
)

DEFAULT_RTDP_TOL = 1e-5
"""Default bound on the distance of the values from the sample-set fixed point."""
DEFAULT_MAX_ROUNDS = 100_000
"""Rounds (simulations) after which RTDP stops unconverged."""
DEFAULT_MAX_SIM_STEPS = 10_000
"""Steps after which one simulation is cut off."""
OUTSIDE_VALUE = 0.0
"""Value of every state outside the sample set (see the module docstring)."""


@dataclass(frozen=True)
class RTDPConfig:
    """Options of the paper's RTDP."""

    tol: float = DEFAULT_RTDP_TOL
    """Value-iteration tolerance on the sample set (reward units)."""
    max_rounds: int = DEFAULT_MAX_ROUNDS
    max_sim_steps: int = DEFAULT_MAX_SIM_STEPS
    seed: int = 0
    """Base seed of the simulations (:func:`rtdp_subgoal_q` adds the goal state)."""

    def __post_init__(self) -> None:
        if self.tol <= 0:
            raise ValueError(f"tol must be positive, got {self.tol}")
        if self.max_rounds < 1 or self.max_sim_steps < 1:
            raise ValueError("max_rounds and max_sim_steps must be >= 1")

    def limits(self) -> Limits:
        """The kernel's view of these options."""
        return Limits(float(self.tol), int(self.max_rounds), int(self.max_sim_steps))


class Limits(NamedTuple):
    """Kernel mirror of :class:`RTDPConfig` (numba takes named tuples, not dataclasses)."""

    tol: float
    max_rounds: int
    max_sim_steps: int


class RunOutput(NamedTuple):
    """What one kernel run returns (see :class:`RTDPResult`)."""

    states: np.ndarray
    values: np.ndarray
    q: np.ndarray
    sizes: np.ndarray
    rounds: int
    sweeps: int
    converged: bool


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
    """Rounds run (value-iteration solves, each followed by one simulation)."""
    sweeps: int
    converged: bool
    """True when a simulation added nothing (False: ``max_rounds`` stopped it)."""
    sizes: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    """(rounds,) sample-set size solved in each round."""


def rtdp(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    reward_states: np.ndarray,
    reward_values: np.ndarray,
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
    inp = checked_inputs(next_state, outcome_prob, gamma, width, reward_states, reward_values,
                         starts, query, workspace)
    gen = rng if rng is not None else np.random.default_rng(config.seed)
    out = _run(inp.model, inp.workspace.arrays, inp.reward_states, inp.reward_values, inp.starts,
               inp.query, gen, config.limits())
    return RTDPResult(states=out.states, values=out.values, q=out.q, rounds=int(out.rounds),
                      sweeps=int(out.sweeps), converged=bool(out.converged), sizes=out.sizes)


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

    Statistics per goal: final sample-set size, rounds, sweeps. Goal ``g``'s
    simulations draw from ``default_rng([config.seed, g])``, so any split of
    ``goals`` over workers gives identical results.
    """
    inp = checked_goal_inputs(next_state, outcome_prob, gamma, width, goals, c, starts, query,
                              workspace)
    limits = config.limits()

    def run(i: int) -> RunStats:
        g = inp.reward_states[i:i + 1]
        rng = np.random.default_rng([config.seed, int(g[0])])
        out = _run(inp.model, inp.workspace.arrays, g, inp.reward_values[i:i + 1], inp.starts,
                   inp.query, rng, limits)
        return RunStats(out.states, out.q, out.rounds, out.sweeps)

    return per_goal(inp, run)


def solve_sample_set(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    reward_states: np.ndarray,
    reward_values: np.ndarray,
    states: np.ndarray,
    *,
    tol: float = DEFAULT_RTDP_TOL,
    workspace: Workspace | None = None,
) -> np.ndarray:
    """Values of the solve step on a given sample set (outside worth 0), in the order of ``states``.

    Re-solves a round recorded by :attr:`RTDPResult.sizes` (Fig. 1), or the
    whole grid (where it is exact value iteration).
    """
    inp = checked_inputs(next_state, outcome_prob, gamma, width, reward_states, reward_values,
                         states, None, workspace)
    st = np.unique(inp.starts)
    vals = _solve_given(inp.model, inp.workspace.arrays, inp.reward_states, inp.reward_values, st,
                        tol)
    return vals[np.searchsorted(st, inp.starts)]


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True, inline="always")
def _value(loc, values, t):
    """Current value of state ``t``: its slot's value, or ``OUTSIDE_VALUE`` (0) outside the set."""
    j = loc[t]
    return values[j] if j >= 0 else OUTSIDE_VALUE


@numba.njit(cache=True)
def greedy_action(model, arrays, s):
    """``argmax_a V(intended cell of a)`` on the current values; ties to stay, then lowest index."""
    nxt = model.next_state
    loc, values = arrays.loc, arrays.values  # arrays, not the tuple, per call: numba counts references
    best = STAY
    best_v = _value(loc, values, nxt[s, STAY])
    for a in range(nxt.shape[1]):
        if a == STAY:
            continue
        v = _value(loc, values, nxt[s, a])
        if v > best_v:
            best = a
            best_v = v
    return best


@numba.njit(cache=True)
def sample_outcome(a, u, p, q, k_count):
    """Outcome of action ``a`` for a uniform draw ``u``: ``a`` below ``p``, else one of the others."""
    if u < p or q == 0.0:
        return a
    k = min(int((u - p) / q), k_count - 2)
    return k if k < a else k + 1


@numba.njit(cache=True)
def _seed(model, arrays, starts):
    """Sample set of the start states and their one-step successors (value 0); its size."""
    nxt = model.next_state
    n = 0
    for j in range(starts.shape[0]):
        s = starts[j]
        n = admit(s, n, arrays, OUTSIDE_VALUE)
        for k in range(nxt.shape[1]):
            n = admit(nxt[s, k], n, arrays, OUTSIDE_VALUE)
    return n


@numba.njit(cache=True)
def _solve(model, arrays, n, targets, tol):
    """Value iteration on the first ``n`` slots, outside worth 0; returns the sweeps."""
    succ, outv, rew = local_problem(model, arrays, n)
    order = distance_order(arrays, n, targets, model.width)
    return accelerated_gauss_seidel(order, succ, outv, arrays.values, rew, model, tol, arrays.delta)


@numba.njit(cache=True)
def _simulate(model, arrays, start, rng, max_steps, path):
    """Greedy simulation from ``start`` with sampled outcomes; visited states into ``path``, count."""
    nxt = model.next_state
    s = start
    path[0] = s
    m = 1
    for _ in range(max_steps):
        a = greedy_action(model, arrays, s)
        if a == STAY:
            break
        s = nxt[s, sample_outcome(a, rng.random(), model.p, model.q, nxt.shape[1])]
        path[m] = s
        m += 1
    return m


@numba.njit(cache=True)
def _admit_path(model, arrays, n, path, m):
    """Add the visited states and their one-step successors (value 0); new size."""
    nxt = model.next_state
    for r in range(m):
        s = path[r]
        n = admit(s, n, arrays, OUTSIDE_VALUE)
        for k in range(nxt.shape[1]):
            n = admit(nxt[s, k], n, arrays, OUTSIDE_VALUE)
    return n


@numba.njit(cache=True)
def _query(model, arrays, query):
    """(len(query), A) Q-values at the query states from the current values."""
    nxt = model.next_state
    k_count = nxt.shape[1]
    qv = np.empty((query.shape[0], k_count))
    xs = np.empty(k_count)
    for r in range(query.shape[0]):
        s = query[r]
        for k in range(k_count):
            xs[k] = _value(arrays.loc, arrays.values, nxt[s, k])
        q_from_successors(arrays.reward[s], xs, model, qv[r])
    return qv


@numba.njit(cache=True)
def _targets(model, arrays, rs):
    """Positive-reward states of the loaded reward (they order the sweeps)."""
    pos, w = positive_states(arrays, rs)
    return make_targets(pos, w, 0.0, model.width, model.next_state.shape[0] // model.width)


@numba.njit(cache=True)
def _run(model, arrays, rs, rv, starts, query, rng, limits):
    """Seed, then solve / simulate / grow until a simulation adds nothing; query; clean up."""
    load_rewards(arrays, rs, rv)
    targets = _targets(model, arrays, rs)
    n = _seed(model, arrays, starts)
    sizes = np.empty(16, dtype=np.int64)
    path = np.empty(limits.max_sim_steps + 1, dtype=np.int64)
    rounds = 0
    sweeps = 0
    converged = False
    while rounds < limits.max_rounds:
        sweeps += _solve(model, arrays, n, targets, limits.tol)
        if rounds == sizes.shape[0]:
            bigger = np.empty(2 * rounds, dtype=np.int64)
            bigger[:rounds] = sizes
            sizes = bigger
        sizes[rounds] = n
        rounds += 1
        start = starts[rng.integers(0, starts.shape[0])]
        m = _simulate(model, arrays, start, rng, limits.max_sim_steps, path)
        n_before = n
        n = _admit_path(model, arrays, n, path, m)
        if n == n_before:
            converged = True
            break
    if not converged:  # the last simulation's states still need their values
        sweeps += _solve(model, arrays, n, targets, limits.tol)
    qv = _query(model, arrays, query)
    out = RunOutput(arrays.states[:n].copy(), arrays.values[:n].copy(), qv,
                    sizes[:rounds].copy(), rounds, sweeps, converged)
    release(arrays, n, rs)
    return out


@numba.njit(cache=True)
def _solve_given(model, arrays, rs, rv, states, tol):
    """Values of the solve step on exactly ``states`` (sorted, unique), in that order."""
    load_rewards(arrays, rs, rv)
    targets = _targets(model, arrays, rs)
    n = 0
    for j in range(states.shape[0]):
        n = admit(states[j], n, arrays, OUTSIDE_VALUE)
    _solve(model, arrays, n, targets, tol)
    vals = arrays.values[:n].copy()
    release(arrays, n, rs)
    return vals
