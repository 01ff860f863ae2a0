"""Far-field RTDP: our planner beyond the paper, RTDP with an open-grid value estimate outside.

The paper's RTDP (:mod:`bnirl.gridworld.planners.rtdp`) values every state
outside the sample set at 0. This planner replaces that by a near-exact value
and by deterministic simulations from every demonstration state, which keeps
the sample set thin and the Q-values at the demonstration close to V*'s. For
one state reward (``R(s) = w_j`` at a few states, 0 elsewhere) and the
demonstration's states (*starts*):

1. **Seed.** ``S~`` = the reward states, the start states and their one-step
   successors, and every cell within ``seed_radius`` king moves of a
   positive-reward state (walls near a subgoal).
2. **Solve.** Value iteration on ``S~`` with the values of states outside
   ``S~`` fixed by the outside rule below.
3. **Grow.** From every start state, simulate the greedy policy along the most
   likely outcome of each action (the intended move); every visited state and
   its successors join ``S~``. A simulation ends where the greedy action keeps
   the state in place (the subgoal, where staying is optimal), at a state
   already visited this round (simulations are deterministic, so the rest of
   its path is known) or after ``max_sim_steps``. Actions within ``sim_tie``
   of the best count as ties (see :func:`_sim_action`).
4. Repeat 2-3 until a round adds no state (with a looser ``round_tol`` for the
   intermediate rounds, value iteration is then run once more to ``tol`` and
   the simulations are checked again).

Values outside ``S~`` (``FarFieldConfig.outside``):

* ``"estimate"`` (default): the open-grid value estimate of
  :mod:`bnirl.gridworld.planners.farfield` times the subgoal's wall factor, for
  the best positive-reward state ``g`` (``max_j w_j kappa_j V_open(s - g_j)``):
  exact near the subgoal in the open, the exact asymptotics far from it, within
  about 1 % of V* for a subgoal reward. With several positive-reward states
  (Abbeel's linear rewards) a cluster of them is worth more than any one, so
  an outside state is worth ``V_open(s - g) / V_open(0)`` times the *current*
  value of its best rewarded state ``g`` on the sample set; value iteration
  solves that coupled system directly (the factor is below 1, so the update
  stays a gamma-contraction). An accurate outside rule is needed far from the
  subgoal: the values in a thin sample set are set by its boundary, and any
  bound loose by a factor growing with distance makes the greedy action wrong.
* ``"bound"``: the admissible heuristic of :func:`heuristic_params`
  (``h >= V*``; textbook RTDP). The values on ``S~`` are then upper bounds of V*;
  optimism makes the simulations explore much more of the grid.

``bounds=True`` additionally runs value iteration on the final ``S~`` with the
admissible heuristic outside (upper bound) and with ``min(0, min_j w_j) / (1 -
gamma)`` outside (lower bound): ``lower <= V* <= upper`` on ``S~``, and states
where they agree to within ``tol`` are certified solved (bounded RTDP).

The estimate needs the far-field table of the noise model
(:func:`bnirl.gridworld.planners.farfield.far_field`, built once per process,
about 2 s); a fresh run pays it, and the benchmark counts it
(``FarField.build_seconds``). Value iteration on ``S~`` is the Gauss-Seidel
solve of :mod:`bnirl.gridworld.planners.sample_set`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from bnirl.gridworld.planners.farfield import FarField, far_field
from bnirl.gridworld.planners.rtdp import RTDPResult
from bnirl.gridworld.planners.sample_set import (
    Model,
    RunStats,
    Targets,
    Workspace,
    checked_goal_inputs,
    checked_inputs,
    distance_order,
    gauss_seidel,
    load_rewards,
    make_targets,
    nearest_target,
    per_goal,
    positive_states,
    q_from_successors,
    release,
)
from bnirl.gridworld.planners.targets import BRUTE_MAX, best_estimate, brute_best_estimate

DEFAULT_FARFIELD_TOL = 1e-5
"""Default bound on the distance of the values from the sample-set fixed point."""
DEFAULT_ROUND_TOL = None
"""Tolerance of the intermediate value iterations; None = ``tol`` (one tolerance throughout).

A looser one saves sweeps but costs an extra round (value iteration to ``tol`` and
another check of the simulations); the values start close to their fixed point, so
sweeps are cheap and rounds are not."""
DEFAULT_SIM_TIE = 2e-2
"""Relative value difference below which simulation actions count as ties.

About twice the worst error of the outside estimate (~1 %,
:mod:`bnirl.gridworld.planners.farfield`): a simulation leaves the sample set only where
the outside looks better by more than the estimate can be wrong. With 1e-2 the
simulations chase estimate error and the sample set grows two- to threefold on long
diagonal demonstrations (10-50 ms instead of ~3 ms per candidate at 10^6 states) without
changing a greedy action (checked against exact value iteration on such a
demonstration)."""
DEFAULT_SEED_RADIUS = 8
"""Cells within this king-move distance of a subgoal start in S~ (BNIRL's candidates)."""
DEFAULT_MAX_ROUNDS = 10_000
DEFAULT_MAX_SIM_STEPS = 1_000_000
MAX_RELINK = 20
"""Passes re-choosing the linked outside values (several rewarded states)."""
RELINK_RTOL = 1e-4
"""Relative change of the link weights below which the linked system counts as settled."""
OUTSIDE_MODES = ("estimate", "bound")


@dataclass(frozen=True)
class FarFieldConfig:
    """Options of the far-field RTDP planner."""

    outside: str = "estimate"
    """Outside rule: ``"estimate"`` (open-grid estimate) or ``"bound"`` (admissible)."""
    tol: float = DEFAULT_FARFIELD_TOL
    round_tol: float | None = DEFAULT_ROUND_TOL
    sim_tie: float = DEFAULT_SIM_TIE
    max_rounds: int = DEFAULT_MAX_ROUNDS
    max_states: int | None = None
    """Stop (unconverged) once the sample set is larger; None = no limit."""
    max_sim_steps: int = DEFAULT_MAX_SIM_STEPS
    seed_radius: int = DEFAULT_SEED_RADIUS
    bounds: bool = False
    """Also certify lower and upper bounds of V* on the final sample set."""

    def __post_init__(self) -> None:
        if self.outside not in OUTSIDE_MODES:
            raise ValueError(f"outside must be one of {OUTSIDE_MODES}, got {self.outside!r}")
        if self.seed_radius < 0:
            raise ValueError(f"seed_radius must be >= 0, got {self.seed_radius}")
        if self.tol <= 0:
            raise ValueError(f"tol must be positive, got {self.tol}")

    def limits(self, n_states: int) -> Limits:
        """The kernel's view of these options for a world of ``n_states``."""
        round_tol = self.tol if self.round_tol is None else max(self.tol, self.round_tol)
        return Limits(
            float(self.tol),
            float(round_tol),
            float(self.sim_tie),
            int(self.max_rounds),
            n_states if self.max_states is None else int(self.max_states),
            int(self.max_sim_steps),
            int(self.seed_radius),
            bool(self.bounds),
        )


class Limits(NamedTuple):
    """Kernel mirror of :class:`FarFieldConfig`."""

    tol: float
    round_tol: float
    sim_tie: float
    max_rounds: int
    max_states: int
    max_sim_steps: int
    seed_radius: int
    bounds: bool


class Outside(NamedTuple):
    """The outside rule as the kernels see it."""

    mode: int
    """0: far-field estimate, 1: admissible bound."""
    table: np.ndarray
    """``FarField.ratio_table``."""
    window: np.ndarray
    """``FarField.window``."""
    prefactor: np.ndarray
    """``FarField.prefactor``."""
    hscale: float
    """Admissible bound ``hscale * beta ** d`` (:func:`heuristic_params`)."""
    beta: float
    width: int


class RewardSpec(NamedTuple):
    """One reward for the kernel: its states, values and per-state wall factors."""

    states: np.ndarray
    values: np.ndarray
    wall_factor: np.ndarray
    """(m,) the far-field wall factor of each reward state (1 in the open)."""
    excess: float
    """``FarField.axis_excess``."""


class FarFieldOutput(NamedTuple):
    """What one kernel run returns (see :class:`FarFieldResult`)."""

    states: np.ndarray
    values: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    q: np.ndarray
    rounds: int
    sweeps: int
    converged: bool
    pos: np.ndarray
    posw: np.ndarray


@dataclass(frozen=True)
class FarFieldResult(RTDPResult):
    """The paper RTDP's result plus certified bounds and the outside rule it ended with."""

    upper: np.ndarray | None = None
    """(n,) certified upper bound of V* on S~ (``bounds=True``)."""
    lower: np.ndarray | None = None
    """(n,) certified lower bound of V* on S~ (``bounds=True``)."""
    outside_states: np.ndarray | None = None
    """Positive-reward states that define the outside values."""
    outside_weights: np.ndarray | None = None
    """Their weights in the outside rule (``"estimate"``: value multiples of the open grid)."""

    def solved(self, tol: float) -> np.ndarray:
        """States of S~ whose certified bounds agree to within ``tol`` (needs ``bounds=True``)."""
        if self.upper is None or self.lower is None:
            raise ValueError("run farfield_rtdp with FarFieldConfig(bounds=True) to certify states")
        return self.states[self.upper - self.lower <= tol]


def farfield_rtdp(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    reward_states: np.ndarray,
    reward_values: np.ndarray,
    starts: np.ndarray,
    query: np.ndarray | None = None,
    *,
    config: FarFieldConfig = FarFieldConfig(seed_radius=1),
    workspace: Workspace | None = None,
) -> FarFieldResult:
    """Run far-field RTDP for one reward from the given start states; Q at ``query`` (default: starts)."""
    inp = checked_inputs(next_state, outcome_prob, gamma, width, reward_states, reward_values, starts, query, workspace)
    model, rs, rv = inp.model, inp.reward_states, inp.reward_values
    ff = far_field(model.p, gamma)
    out = _run(
        model,
        inp.workspace.arrays,
        _reward_spec(ff, model, rs, rv),
        inp.starts,
        inp.query,
        _outside_rule(ff, model, config.outside, rs, rv),
        config.limits(model.next_state.shape[0]),
    )
    bounded = config.bounds and bool(out.converged)
    return FarFieldResult(
        states=out.states,
        values=out.values,
        q=out.q,
        rounds=int(out.rounds),
        sweeps=int(out.sweeps),
        converged=bool(out.converged),
        upper=out.upper if bounded else None,
        lower=out.lower if bounded else None,
        outside_states=out.pos,
        outside_weights=out.posw,
    )


def farfield_subgoal_q(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    goals: np.ndarray,
    starts: np.ndarray,
    query: np.ndarray,
    *,
    c: float = 1.0,
    config: FarFieldConfig = FarFieldConfig(),
    workspace: Workspace | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(G, len(query), A) Q-values of each goal's eq.-4 reward by far-field RTDP, and (G, 3) stats.

    Stats per goal: sample-set size, rounds, sweeps. Candidates are independent,
    so chunks of ``goals`` can run on different workers with identical results.
    """
    inp = checked_goal_inputs(next_state, outcome_prob, gamma, width, goals, c, starts, query, workspace)
    model = inp.model
    ff = far_field(model.p, gamma)
    limits = config.limits(model.next_state.shape[0])

    def run(i: int) -> RunStats:
        rs, rv = inp.reward_states[i : i + 1], inp.reward_values[i : i + 1]
        out = _run(
            model,
            inp.workspace.arrays,
            _reward_spec(ff, model, rs, rv),
            inp.starts,
            inp.query,
            _outside_rule(ff, model, config.outside, rs, rv),
            limits,
        )
        if not out.converged:
            raise RuntimeError(f"far-field RTDP did not converge for goal state {int(rs[0])}")
        return RunStats(out.states, out.q, out.rounds, out.sweeps)

    return per_goal(inp, run)


def _reward_spec(ff: FarField, model: Model, rs: np.ndarray, rv: np.ndarray) -> RewardSpec:
    height = model.next_state.shape[0] // model.width
    return RewardSpec(rs, rv, ff.wall_factors(rs, model.width, height), float(ff.axis_excess))


def _outside_rule(ff: FarField, model: Model, outside: str, rs: np.ndarray, rv: np.ndarray) -> Outside:
    hscale, beta = heuristic_params(model.next_state, model.p, model.q, model.gamma, rs, rv)
    return Outside(
        OUTSIDE_MODES.index(outside), ff.ratio_table, ff.window, ff.prefactor, float(hscale), float(beta), model.width
    )


def heuristic_params(
    next_state: np.ndarray, p: float, q: float, gamma: float, reward_states: np.ndarray, reward_values: np.ndarray
) -> tuple[float, float]:
    """``(scale, beta)`` of the admissible heuristic ``h(s) = scale * beta^d(s)``.

    ``d(s)`` is the king-move distance to the nearest positive-reward state.
    One positive-reward state ``g`` with reward ``w``: a king move lowers the
    distance to ``g`` by at most one and at most three of the nine outcomes
    do, so ``P(d' = d - 1) <= alpha = p + 2q``; in ``g`` the agent stays with
    probability at most ``sigma = p + q * (blocked outcomes of g)``. The value
    of the optimistic chain on ``d`` (advance with ``alpha``, never retreat;
    stay in ``g`` with ``sigma``, else step to ``d = 1``)::

        beta = gamma alpha / (1 - gamma (1 - alpha))
        U(0) = w / (1 - gamma sigma - gamma (1 - sigma) beta),   U(d) = U(0) beta^d

    satisfies ``T U <= U``, hence ``V* <= U``. Several positive states: the
    plain bound ``w_max gamma^d / (1 - gamma)`` (alpha = sigma = 1).
    """
    rs = np.asarray(reward_states, dtype=np.int64).ravel()
    rv = np.asarray(reward_values, dtype=np.float64).ravel()
    positive = np.unique(rs[rv > 0])
    if positive.size == 0:
        return 0.0, gamma
    if positive.size > 1:
        return float(rv.max()) / (1.0 - gamma), gamma
    g = int(positive[0])
    w = float(rv[rs == g].sum())
    if w <= 0:
        return 0.0, gamma
    blocked = int(np.sum(np.asarray(next_state)[g] == g)) - 1  # outcomes other than "stay"
    alpha = min(1.0, p + 2.0 * q if p >= q else 3.0 * q)
    sigma = min(1.0, max(p, q) + q * blocked)
    beta = gamma * alpha / (1.0 - gamma * (1.0 - alpha))
    return w / (1.0 - gamma * sigma - gamma * (1.0 - sigma) * beta), beta


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _best(t, targets, outside):
    """``(value, j)`` of the best positive-reward state's open-grid estimate at ``t``."""
    if targets.pos.shape[0] <= BRUTE_MAX:
        return brute_best_estimate(
            t, targets.pos, targets.posw, outside.width, outside.table, outside.window, outside.prefactor
        )
    return best_estimate(
        t,
        targets.pos,
        targets.posw,
        targets.w_max,
        outside.width,
        targets.ptr,
        targets.order,
        targets.n_bx,
        targets.n_by,
        outside.table,
        outside.window,
        outside.prefactor,
    )


@numba.njit(cache=True)
def _outside(t, targets, outside):
    """Value of a state outside the sample set under the outside rule (module docstring)."""
    if targets.pos.shape[0] == 0:
        return 0.0
    if outside.mode == 0:
        return _best(t, targets, outside)[0]
    return outside.hscale * math.pow(outside.beta, nearest_target(t, targets, outside.width)[0])


@numba.njit(cache=True)
def _outside_cached(t, arrays, targets, outside):
    """:func:`_outside`, computed once per state and run (the cache is reset afterwards)."""
    v = arrays.cache[t]
    if np.isnan(v):
        v = _outside(t, targets, outside)
        arrays.cache[t] = v
    return v


@numba.njit(cache=True)
def _admit_new(t, n, arrays, targets, outside):
    """Add state ``t``, which is not in the sample set, at slot ``n`` with its outside value; new size.

    Callers test ``arrays.loc[t] < 0`` first: a call passes three tuples of arrays, and numba
    reference-counts every array in them per call (about 0.15 us, most of the planner's time when
    the call was made for every successor, in or out)."""
    arrays.loc[t] = n
    arrays.states[n] = t
    arrays.values[n] = _outside_cached(t, arrays, targets, outside)
    return n + 1


@numba.njit(cache=True)
def _reset_cache(arrays, n, query, nxt):
    """Forget the cached outside values of the sample set, the queries and their successors."""
    for i in range(n):
        s = arrays.states[i]
        arrays.cache[s] = np.nan
        for k in range(nxt.shape[1]):
            arrays.cache[nxt[s, k]] = np.nan
    for r in range(query.shape[0]):
        s = query[r]
        arrays.cache[s] = np.nan
        for k in range(nxt.shape[1]):
            arrays.cache[nxt[s, k]] = np.nan


@numba.njit(cache=True)
def _targets(model, arrays, reward, mode):
    """Positive-reward states with their outside weights (wall factor under the estimate)."""
    pos, net = positive_states(arrays, reward.states)
    posw = net.copy()
    if mode == 0:
        for r in range(pos.shape[0]):
            for j in range(reward.states.shape[0]):
                if reward.states[j] == pos[r]:
                    posw[r] = net[r] * reward.wall_factor[j]
                    break
    w_max = 0.0
    for r in range(pos.shape[0]):
        w_max = max(w_max, posw[r] * reward.excess)
    return make_targets(pos, posw, w_max, model.width, model.next_state.shape[0] // model.width)


@numba.njit(cache=True)
def _local_problem(model, arrays, n, targets, outside):
    """Successor table, outside values (or links), rewards and sweep order of the sample set."""
    nxt = model.next_state
    k_count = nxt.shape[1]
    succ = np.empty((n, k_count), dtype=np.int32)
    outv = np.zeros((n, k_count))
    rew = np.empty(n)
    linked = outside.mode == 0 and targets.pos.shape[0] > 1
    rad = (outside.window.shape[0] - 1) // 2
    v_open0 = outside.window[rad, rad]
    for i in range(n):
        s = arrays.states[i]
        rew[i] = arrays.reward[s]
        for k in range(k_count):
            t = nxt[s, k]
            j = arrays.loc[t]
            succ[i, k] = j
            if j >= 0:
                continue
            if linked:
                v, jt = _best(t, targets, outside)
                g_slot = arrays.loc[targets.pos[jt]] if jt >= 0 else -1
                if jt >= 0 and targets.posw[jt] > 0 and g_slot >= 0:
                    succ[i, k] = -2 - g_slot
                    outv[i, k] = v / (targets.posw[jt] * v_open0)
                    continue
            v = arrays.cache[t]  # tested here, not in a helper: see _admit_new
            outv[i, k] = v if not np.isnan(v) else _outside_cached(t, arrays, targets, outside)
    return succ, outv, rew, distance_order(arrays, n, targets, model.width)


@numba.njit(cache=True)
def _seed(model, arrays, reward, starts, targets, outside, seed_radius):
    """Reward states, starts and their successors, and boxes around the positive rewards; size."""
    nxt = model.next_state
    n = 0
    for j in range(reward.states.shape[0]):
        if arrays.loc[reward.states[j]] < 0:
            n = _admit_new(reward.states[j], n, arrays, targets, outside)
    for j in range(starts.shape[0]):
        s = starts[j]
        if arrays.loc[s] < 0:
            n = _admit_new(s, n, arrays, targets, outside)
        arrays.core[arrays.loc[s]] = True
        for k in range(nxt.shape[1]):
            if arrays.loc[nxt[s, k]] < 0:
                n = _admit_new(nxt[s, k], n, arrays, targets, outside)
    width = model.width
    height = nxt.shape[0] // width
    for j in range(targets.pos.shape[0]):
        gx = targets.pos[j] % width
        gy = targets.pos[j] // width
        for y in range(max(0, gy - seed_radius), min(height, gy + seed_radius + 1)):
            for x in range(max(0, gx - seed_radius), min(width, gx + seed_radius + 1)):
                if arrays.loc[y * width + x] < 0:
                    n = _admit_new(y * width + x, n, arrays, targets, outside)
    return n


@numba.njit(cache=True)
def _relink(arrays, targets, v_open0, excess):
    """Re-weight the outside links by the rewarded states' current values; (targets, change)."""
    change = 0.0
    w_max = 0.0
    for j in range(targets.pos.shape[0]):
        nw = max(arrays.values[arrays.loc[targets.pos[j]]], 0.0) / v_open0
        change = max(change, abs(nw - targets.posw[j]) / max(nw, 1e-300))
        targets.posw[j] = nw
        w_max = max(w_max, nw * excess)
    new = Targets(targets.pos, targets.posw, w_max, targets.ptr, targets.order, targets.n_bx, targets.n_by)
    return new, change


@numba.njit(cache=True)
def _solve(model, arrays, n, targets, outside, tol, query, excess):
    """Value iteration on the sample set (relinking several rewarded states); (sweeps, targets)."""
    succ, outv, rew, order = _local_problem(model, arrays, n, targets, outside)
    sweeps = gauss_seidel(order, succ, outv, arrays.values, rew, model, tol)
    if outside.mode != 0 or targets.pos.shape[0] <= 1:
        return sweeps, targets
    # several rewarded states: each outside state is linked to its best rewarded state's current
    # value; re-choose the links with the new values until the weights settle (two or three passes)
    rad = (outside.window.shape[0] - 1) // 2
    v_open0 = outside.window[rad, rad]
    for _ in range(MAX_RELINK):
        targets, change = _relink(arrays, targets, v_open0, excess)
        _reset_cache(arrays, n, query, model.next_state)
        if change < RELINK_RTOL:
            break
        succ, outv, rew, order = _local_problem(model, arrays, n, targets, outside)
        sweeps += gauss_seidel(order, succ, outv, arrays.values, rew, model, tol)
    return sweeps, targets


@numba.njit(cache=True)
def _sim_action(s, model, arrays, targets, tie):
    """Greedy action of a simulation: argmax_a V(intended cell of a) (slip noise).

    Actions within ``tie * |max|`` of the best count as equally good; among
    them the simulation prefers a cell on the demonstration or on an earlier
    simulated path (``core``), then the cell nearest a positive-reward state
    (king moves, then Euclidean), then the lowest index. King-move geometry has
    many equally short paths; without this the simulations from every
    demonstration state would fan out over all of them.
    """
    nxt = model.next_state
    best_v = -np.inf
    for a in range(nxt.shape[1]):
        best_v = max(best_v, arrays.values[arrays.loc[nxt[s, a]]])
    cut = best_v - tie * abs(best_v)
    best_a = -1
    best_key = (0, 0, 0)
    for a in range(nxt.shape[1]):
        t = nxt[s, a]
        i = arrays.loc[t]
        if arrays.values[i] < cut:
            continue
        c, e = (0, 0)
        if targets.pos.shape[0] > 0:
            c, e = nearest_target(t, targets, model.width)
        key = (0 if arrays.core[i] else 1, c, e)
        if best_a < 0 or key < best_key:
            best_a = a
            best_key = key
    return best_a


@numba.njit(cache=True)
def _simulate(model, arrays, n, starts, round_no, targets, outside, limits):
    """Deterministic greedy simulations from every start, admitting what they touch; new size."""
    nxt = model.next_state
    for j in range(starts.shape[0]):
        s = starts[j]
        for _ in range(limits.max_sim_steps):
            i = arrays.loc[s]
            if arrays.stamp[i] == round_no:
                break  # visited this round: the rest of the path is known
            arrays.stamp[i] = round_no
            arrays.core[i] = True
            for k in range(nxt.shape[1]):
                if arrays.loc[nxt[s, k]] < 0:
                    n = _admit_new(nxt[s, k], n, arrays, targets, outside)
            t = nxt[s, _sim_action(s, model, arrays, targets, limits.sim_tie)]
            if t == s:
                break
            s = t
    return n


@numba.njit(cache=True)
def _query(model, arrays, query, targets, outside):
    """(len(query), A) Q-values at the query states (sample-set values, else the outside rule)."""
    nxt = model.next_state
    k_count = nxt.shape[1]
    qv = np.empty((query.shape[0], k_count))
    xs = np.empty(k_count)
    for r in range(query.shape[0]):
        s = query[r]
        for k in range(k_count):
            t = nxt[s, k]
            j = arrays.loc[t]  # tested here, not in a helper: see _admit_new
            xs[k] = arrays.values[j] if j >= 0 else _outside_cached(t, arrays, targets, outside)
        q_from_successors(arrays.reward[s], xs, model, qv[r])
    return qv


@numba.njit(cache=True)
def _certify(model, arrays, n, reward, targets, outside, tol, query):
    """Certified ``(upper, lower)`` bounds of V* on the sample set (bounded RTDP)."""
    bound = Outside(1, outside.table, outside.window, outside.prefactor, outside.hscale, outside.beta, outside.width)
    succ, outv, rew, order = _local_problem(model, arrays, n, targets, bound)
    _reset_cache(arrays, n, query, model.next_state)
    low_out = 0.0
    for j in range(reward.states.shape[0]):
        low_out = min(low_out, arrays.reward[reward.states[j]])
    low_out = low_out / (1.0 - model.gamma)
    upper = np.empty(n)
    for i in range(n):
        upper[i] = _outside(arrays.states[i], targets, bound)
    gauss_seidel(order, succ, outv, upper, rew, model, tol)
    for i in range(n):
        for k in range(succ.shape[1]):
            if succ[i, k] < 0:
                outv[i, k] = low_out
    lower = np.full(n, low_out)
    gauss_seidel(order, succ, outv, lower, rew, model, tol)
    # values within tol of each fixed point: widen by tol to keep the bounds certified
    return upper + tol, lower - tol


@numba.njit(cache=True)
def _rounds(model, arrays, n, starts, query, targets, outside, limits, excess):
    """Solve and grow until a round adds nothing; ``(n, rounds, sweeps, converged, targets)``."""
    rounds = 0
    sweeps = 0
    final = False
    while rounds < limits.max_rounds and n <= limits.max_states:
        rounds += 1
        this_tol = limits.tol if final else limits.round_tol
        done, targets = _solve(model, arrays, n, targets, outside, this_tol, query, excess)
        sweeps += done
        n_before = n
        n = _simulate(model, arrays, n, starts, rounds, targets, outside, limits)
        if n == n_before:
            if final or this_tol <= limits.tol:
                return n, rounds, sweeps, True, targets
            final = True
        else:
            final = False
    return n, rounds, sweeps, False, targets


@numba.njit(cache=True)
def _run(model, arrays, reward, starts, query, outside, limits):
    """Seed, rounds, query (and bounds); leaves the workspace clean."""
    load_rewards(arrays, reward.states, reward.values)
    targets = _targets(model, arrays, reward, outside.mode)
    n = _seed(model, arrays, reward, starts, targets, outside, limits.seed_radius)
    n, rounds, sweeps, converged, targets = _rounds(
        model, arrays, n, starts, query, targets, outside, limits, reward.excess
    )
    qv = _query(model, arrays, query, targets, outside)
    _reset_cache(arrays, n, query, model.next_state)
    upper = np.empty(0)
    lower = np.empty(0)
    if limits.bounds and converged:
        upper, lower = _certify(model, arrays, n, reward, targets, outside, limits.tol, query)
    out = FarFieldOutput(
        arrays.states[:n].copy(),
        arrays.values[:n].copy(),
        upper,
        lower,
        qv,
        rounds,
        sweeps,
        converged,
        targets.pos,
        targets.posw.copy(),
    )
    for i in range(n):
        arrays.core[i] = False
        arrays.stamp[i] = 0
    release(arrays, n, reward.states)
    return out
