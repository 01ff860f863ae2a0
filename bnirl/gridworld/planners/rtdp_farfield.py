"""RTDP for BNIRL (ICRA 2013, III-A): value iteration on a sample set grown from the demonstration.

For one state-reward function (``R(s) = w_j`` at a few states, 0 elsewhere) and
a set of *start* states (the demonstration's states):

1. ``S~`` = the reward states, the start states and their one-step successors.
2. Value iteration on ``S~`` with the values of states outside ``S~`` fixed by
   the outside rule below.
3. From every start state, simulate the greedy policy along the most likely
   outcome of each action (the intended move); every visited state and its
   successors join ``S~``. A simulation ends where the greedy action keeps the
   state in place (the subgoal, where staying is optimal), at a state already
   visited this round (simulations are deterministic, so the rest of its path
   is known) or after ``max_sim_steps``.
4. Repeat 2-3 until a round adds no state (with a looser ``round_tol`` for the
   intermediate rounds, value iteration is then run once more to ``tol`` and
   the simulations are checked again).

Values outside ``S~`` (the documented rule, ``outside=``):

* ``"estimate"`` (default): the open-grid value estimate of
  :mod:`bnirl.gridworld.planners.farfield` times the subgoal's wall factor, for the best
  positive-reward state ``g`` (``max_j w_j kappa_j V_open(s - g_j)``): exact
  near the subgoal in the open, the exact asymptotics far from it, within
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

Value iteration on ``S~`` is Gauss-Seidel in order of increasing king-move
distance to the reward, each state's self-transitions solved in closed form
(:func:`_backup`). That update is a gamma-contraction, so stopping at
``max |V_{k+1} - V_k| < tol (1 - gamma) / gamma`` leaves the values within
``tol`` of the sample-set fixed point. The kernels assume the slip outcome
model of :mod:`bnirl.gridworld.mdp` and are single-threaded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from bnirl.gridworld.planners.farfield import far_field
from bnirl.gridworld.planners.targets import (
    BRUTE_MAX,
    best_estimate,
    brute_best_estimate,
    brute_nearest,
    build_index,
    nearest,
)
from bnirl.gridworld.planners.value_iteration import is_slip_matrix

DEFAULT_RTDP_TOL = 1e-5
"""Default bound on the distance of RTDP's values from the sample-set fixed point."""
DEFAULT_ROUND_TOL = None
"""Tolerance of the intermediate value iterations; None = ``tol`` (one tolerance throughout).

A looser one saves sweeps but costs an extra round (value iteration to ``tol`` and
another check of the simulations); the values start close to their fixed point, so
sweeps are cheap and rounds are not."""
DEFAULT_SIM_TIE = 2e-2
"""Relative value difference below which simulation actions count as ties.

About twice the worst error of the outside estimate (~1 %, :mod:`bnirl.gridworld.planners.farfield`):
a simulation leaves the sample set only where the outside looks better by more than the
estimate can be wrong. With 1e-2 the simulations chase estimate error and the sample set
grows two- to threefold on long diagonal demonstrations (10-50 ms instead of ~3 ms per
candidate at 10^6 states) without changing a greedy action (checked against exact value
iteration on such a demonstration)."""
DEFAULT_SEED_RADIUS = 8
"""Cells within this king-move distance of a subgoal start in S~ (BNIRL's candidates)."""
DEFAULT_MAX_ROUNDS = 10_000
MAX_RELINK = 20
RELINK_RTOL = 1e-4
DEFAULT_MAX_SIM_STEPS = 1_000_000
OUTSIDE_MODES = ("estimate", "bound")


@dataclass(frozen=True)
class RTDPResult:
    """The sample set, its values and how the run went."""

    states: np.ndarray
    """(n,) the sample set S~."""
    values: np.ndarray
    """(n,) values on S~ (within tol of the sample-set fixed point)."""
    q: np.ndarray
    """(len(query), A) Q-values at the query states."""
    rounds: int
    sweeps: int
    converged: bool
    """False if ``max_rounds`` or ``max_states`` stopped it early."""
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
            raise ValueError("run rtdp(..., bounds=True) to certify solved states")
        return self.states[self.upper - self.lower <= tol]


class Workspace:
    """Per-process scratch arrays over all states (reset after every run, never reallocated)."""

    def __init__(self, n_states: int) -> None:
        self.loc = np.full(n_states, -1, dtype=np.int32)
        self.reward = np.zeros(n_states)
        self.cache = np.full(n_states, np.nan)


def _check_slip(outcome_prob: np.ndarray) -> tuple[float, float]:
    slip = is_slip_matrix(outcome_prob)
    if slip is None:
        raise ValueError("RTDP kernels need the slip outcome model "
                         "(p on the diagonal, q elsewhere)")
    return slip


def _check_states(arr: np.ndarray, n: int, name: str) -> None:
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        raise ValueError(f"{name} must be in [0, {n})")


def _mode(outside: str) -> int:
    if outside not in OUTSIDE_MODES:
        raise ValueError(f"outside must be one of {OUTSIDE_MODES}, got {outside!r}")
    return OUTSIDE_MODES.index(outside)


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
    outside: str = "estimate",
    tol: float = DEFAULT_RTDP_TOL,
    round_tol: float | None = DEFAULT_ROUND_TOL,
    sim_tie: float = DEFAULT_SIM_TIE,
    max_rounds: int = DEFAULT_MAX_ROUNDS,
    max_states: int | None = None,
    max_sim_steps: int = DEFAULT_MAX_SIM_STEPS,
    bounds: bool = False,
    seed_radius: int = 1,
    workspace: Workspace | None = None,
) -> RTDPResult:
    """Run RTDP for one reward from the given start states; Q at ``query`` (default: starts)."""
    p, q = _check_slip(outcome_prob)
    nxt = np.ascontiguousarray(next_state, dtype=np.int32)
    s_count = nxt.shape[0]
    if seed_radius < 0:
        raise ValueError(f"seed_radius must be >= 0, got {seed_radius}")
    if s_count % width:
        raise ValueError(f"{s_count} states do not form rows of width {width}")
    rs = np.ascontiguousarray(reward_states, dtype=np.int64).ravel()
    rv = np.ascontiguousarray(reward_values, dtype=np.float64).ravel()
    if rs.shape != rv.shape:
        raise ValueError("reward_states and reward_values must have the same length")
    st = np.ascontiguousarray(starts, dtype=np.int64).ravel()
    qs = st if query is None else np.ascontiguousarray(query, dtype=np.int64).ravel()
    _check_states(rs, s_count, "reward states")
    _check_states(st, s_count, "start states")
    _check_states(qs, s_count, "query states")
    work = workspace if workspace is not None else Workspace(s_count)
    ff = far_field(p, gamma)
    hscale, beta = heuristic_params(nxt, p, q, gamma, rs, rv)
    out = _rtdp_one(
        nxt, p, q, gamma, width, rs, rv, ff.wall_factors(rs, width, s_count // width),
            ff.axis_excess, st, qs,
        work.loc, work.reward, work.cache,
        _mode(outside), ff.ratio_table, ff.window, ff.prefactor, hscale, beta,
        tol, tol if round_tol is None else max(tol, round_tol), sim_tie, max_rounds,
        s_count if max_states is None else max_states, max_sim_steps, bounds, seed_radius,
    )
    states, values, upper, lower, qv, rounds, sweeps, ok, pos, posw = out
    return RTDPResult(states=states, values=values, q=qv, rounds=int(rounds), sweeps=int(sweeps),
                      converged=bool(ok), upper=upper if bounds else None,
                      lower=lower if bounds else None, outside_states=pos,
                      outside_weights=posw)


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
    outside: str = "estimate",
    tol: float = DEFAULT_RTDP_TOL,
    round_tol: float | None = DEFAULT_ROUND_TOL,
    seed_radius: int = DEFAULT_SEED_RADIUS,
    workspace: Workspace | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(G, len(query), A) Q-values of each goal's eq.-4 reward by RTDP, and (G, 3) stats.

    Stats per goal: sample-set size, rounds, sweeps. This is BNIRL's
    per-candidate work; candidates are independent, so chunks of ``goals`` can
    run on different workers with identical results.
    """
    p, q = _check_slip(outcome_prob)
    nxt = np.ascontiguousarray(next_state, dtype=np.int32)
    s_count = nxt.shape[0]
    goals = np.ascontiguousarray(goals, dtype=np.int64).ravel()
    st = np.ascontiguousarray(starts, dtype=np.int64).ravel()
    qs = np.ascontiguousarray(query, dtype=np.int64).ravel()
    for arr, name in ((goals, "goals"), (st, "start states"), (qs, "query states")):
        _check_states(arr, s_count, name)
    work = workspace if workspace is not None else Workspace(s_count)
    ff = far_field(p, gamma)
    mode = _mode(outside)
    qout = np.empty((goals.shape[0], qs.shape[0], nxt.shape[1]))
    stats = np.empty((goals.shape[0], 3), dtype=np.int64)
    rv = np.array([float(c)])
    for i in range(goals.shape[0]):
        rs = goals[i:i + 1]
        hscale, beta = heuristic_params(nxt, p, q, gamma, rs, rv)
        states, _, _, _, qv, rounds, sweeps, ok, _, _ = _rtdp_one(
            nxt, p, q, gamma, width, rs, rv, ff.wall_factors(rs, width, s_count // width),
            ff.axis_excess, st, qs,
            work.loc, work.reward, work.cache,
            mode, ff.ratio_table, ff.window, ff.prefactor, hscale, beta,
            tol, tol if round_tol is None else max(tol, round_tol), DEFAULT_SIM_TIE,
            DEFAULT_MAX_ROUNDS,
            s_count, DEFAULT_MAX_SIM_STEPS, False, seed_radius,
        )
        if not ok:
            raise RuntimeError(f"RTDP did not converge for goal state {int(goals[i])}")
        qout[i] = qv
        stats[i] = (states.shape[0], rounds, sweeps)
    return qout, stats


def heuristic_params(next_state: np.ndarray, p: float, q: float, gamma: float,
                     reward_states: np.ndarray, reward_values: np.ndarray) -> tuple[float, float]:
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


@numba.njit(cache=True, inline="always")
def _outside(t, tg, ov):
    """Value of a state outside the sample set (module docstring).

    ``ov = (mode, table, window, prefactor, hscale, beta, width)``: the outside rule
    (0 estimate, 1 admissible bound) and its tables.
    """
    mode, table, window, pref, hscale, beta, width = ov
    pos, posw, w_max, ptr, order, n_bx, n_by = tg
    if pos.shape[0] == 0:
        return 0.0
    if mode == 0:
        return _best(t, tg, ov)[0]
    return hscale * math.pow(beta, _nearest(t, tg, width)[0])


@numba.njit(cache=True)
def _best(t, tg, ov):
    """``(value, j)`` of the best positive-reward state's open-grid estimate at ``t``."""
    pos, posw, w_max, ptr, order, n_bx, n_by = tg
    mode, table, window, pref, hscale, beta, width = ov
    if pos.shape[0] <= BRUTE_MAX:
        return brute_best_estimate(t, pos, posw, width, table, window, pref)
    return best_estimate(t, pos, posw, w_max, width, ptr, order, n_bx, n_by, table, window, pref)


@numba.njit(cache=True)
def _outside_cached(t, cache, tg, ov):
    """:func:`_outside`, computed once per state and run (``cache`` is reset afterwards)."""
    v = cache[t]
    if np.isnan(v):
        v = _outside(t, tg, ov)
        cache[t] = v
    return v


@numba.njit(cache=True)
def _admit(t, n, loc, lst, val, cache, tg, ov):
    """Add state ``t`` to the sample set (slot ``n``) with its outside value, unless it is in; new size."""
    if loc[t] < 0:
        loc[t] = n
        lst[n] = t
        val[n] = _outside_cached(t, cache, tg, ov)
        n += 1
    return n


@numba.njit(cache=True)
def _reset_cache(cache, lst, n, query, nxt):
    """Forget the cached outside values of the sample set, the queries and their successors."""
    for i in range(n):
        s = lst[i]
        cache[s] = np.nan
        for k in range(nxt.shape[1]):
            cache[nxt[s, k]] = np.nan
    for r in range(query.shape[0]):
        s = query[r]
        cache[s] = np.nan
        for k in range(nxt.shape[1]):
            cache[nxt[s, k]] = np.nan


@numba.njit(cache=True)
def _nearest(t, tg, width):
    pos, posw, w_max, ptr, order, n_bx, n_by = tg
    if pos.shape[0] <= BRUTE_MAX:
        return brute_nearest(t, pos, width)
    return nearest(t, pos, width, ptr, order, n_bx, n_by)


@numba.njit(cache=True, inline="always")
def _backup(i, succ, outv, val, rew_i, gamma, a_coef, q):
    """Local update of state ``i`` with its self-transitions solved in closed form.

    ``succ[i, k]``: the successor's index in the sample set, -1 for an outside
    state of fixed value ``outv[i, k]``, or ``-2 - j`` for an outside state worth
    ``outv[i, k]`` times the value of sample-set state ``j`` (several rewarded states).

    With ``K`` outcomes staying in place, ``S_o`` the sum and ``M_o`` the max of
    the other successors' values: a stay-like action gives
    ``(R + g q S_o) / (1 - g (p - q) - g q K)``, the best move
    ``(R + g (p - q) M_o + g q S_o) / (1 - g q K)``; the state's value is the larger.
    """
    n_self = 0
    s_o = 0.0
    m_o = -np.inf
    for k in range(succ.shape[1]):
        j = succ[i, k]
        if j == i:
            n_self += 1
        else:
            if j >= 0:
                x = val[j]
            elif j == -1:
                x = outv[i, k]
            else:  # linked: a multiple of a rewarded state's current value
                x = outv[i, k] * val[-2 - j]
            s_o += x
            if x > m_o:
                m_o = x
    stay = (rew_i + gamma * q * s_o) / (1.0 - gamma * a_coef - gamma * q * n_self)
    if m_o == -np.inf:
        return stay
    move = (rew_i + gamma * a_coef * m_o + gamma * q * s_o) / (1.0 - gamma * q * n_self)
    return max(stay, move)


@numba.njit(cache=True)
def _gauss_seidel(order, succ, outv, val, rew, gamma, a_coef, q, threshold):
    sweeps = 0
    while True:
        diff = 0.0
        for idx in range(order.shape[0]):
            i = order[idx]
            nv = _backup(i, succ, outv, val, rew[i], gamma, a_coef, q)
            d = abs(nv - val[i])
            if d > diff:
                diff = d
            val[i] = nv
        sweeps += 1
        if diff < threshold:
            return sweeps


@numba.njit(cache=True)
def _sim_action(s, nxt, loc, val, core, tg, width, tie):
    """Greedy action of a simulation: argmax_a V(intended cell of a) (slip noise).

    Actions within ``tie * |max|`` of the best count as equally good; among
    them the simulation prefers a cell on the demonstration or on an earlier
    simulated path (``core``), then the cell nearest a positive-reward state
    (king moves, then Euclidean), then the lowest index. King-move geometry has
    many equally short paths; without this the simulations from every
    demonstration state would fan out over all of them.
    """
    k_count = nxt.shape[1]
    best_v = -np.inf
    for a in range(k_count):
        x = val[loc[nxt[s, a]]]
        if x > best_v:
            best_v = x
    cut = best_v - tie * abs(best_v)
    best_a = -1
    best_o = 0
    best_c = 0
    best_e = 0
    for a in range(k_count):
        t = nxt[s, a]
        i = loc[t]
        if val[i] < cut:
            continue
        o = 0 if core[i] else 1
        c = 0
        e = 0
        if tg[0].shape[0] > 0:
            c, e = _nearest(t, tg, width)
        if (best_a < 0 or o < best_o or (o == best_o and c < best_c)
                or (o == best_o and c == best_c and e < best_e)):
            best_a = a
            best_o = o
            best_c = c
            best_e = e
    return best_a


@numba.njit(cache=True)
def _grow(arr, need):
    if need <= arr.shape[0]:
        return arr
    cap = arr.shape[0]
    while cap < need:
        cap *= 2
    out = np.zeros(cap, dtype=arr.dtype)
    out[: arr.shape[0]] = arr
    return out


@numba.njit(cache=True)
def _local_problem(lst, n, nxt, loc, rglob, cache, tg, ov):
    """Successor table, outside values, rewards and distance order of the sample set."""
    k_count = nxt.shape[1]
    succ = np.empty((n, k_count), dtype=np.int32)
    outv = np.zeros((n, k_count))
    rew = np.empty(n)
    dist = np.empty(n, dtype=np.int64)
    width = ov[6]
    pos = tg[0]
    posw = tg[1]
    linked = ov[0] == 0 and pos.shape[0] > 1
    v_open0 = ov[2][(ov[2].shape[0] - 1) // 2, (ov[2].shape[0] - 1) // 2]
    for i in range(n):
        s = lst[i]
        rew[i] = rglob[s]
        dist[i] = _nearest(s, tg, width)[0] if pos.shape[0] > 0 else 0
        for k in range(k_count):
            t = nxt[s, k]
            j = loc[t]
            succ[i, k] = j
            if j >= 0:
                continue
            if linked:
                v, jt = _best(t, tg, ov)
                if jt >= 0 and posw[jt] > 0 and loc[pos[jt]] >= 0:
                    succ[i, k] = -2 - loc[pos[jt]]
                    outv[i, k] = v / (posw[jt] * v_open0)
                    continue
            outv[i, k] = _outside_cached(t, cache, tg, ov)
    return succ, outv, rew, np.argsort(dist, kind="mergesort")


@numba.njit(cache=True)
def _rtdp_one(nxt, p, q, gamma, width, rs, rv, rkappa, excess, starts, query, loc, rglob, cache,
              mode, table, window, pref, hscale, beta,
              tol, round_tol, tie, max_rounds, max_states, max_sim_steps, bounds, seed_radius):
    k_count = nxt.shape[1]
    a_coef = p - q
    for j in range(rs.shape[0]):
        rglob[rs[j]] += rv[j]
    # positive-reward states (net reward per state) steer the outside values
    n_pos = 0
    for j in range(rs.shape[0]):
        if rglob[rs[j]] > 0:
            n_pos += 1
    pos = np.empty(n_pos, dtype=np.int64)
    posw = np.empty(n_pos)
    n_pos = 0
    for j in range(rs.shape[0]):
        s = rs[j]
        if rglob[s] > 0:
            dup = False
            for r in range(n_pos):
                if pos[r] == s:
                    dup = True
            if not dup:
                pos[n_pos] = s
                posw[n_pos] = rglob[s] * (rkappa[j] if mode == 0 else 1.0)
                n_pos += 1
    pos = pos[:n_pos]
    posw = posw[:n_pos]
    w_max = 0.0
    for j in range(n_pos):
        w_max = max(w_max, posw[j] * excess)
    ptr, order_t, n_bx, n_by = build_index(pos, width, nxt.shape[0] // width)
    tg = (pos, posw, w_max, ptr, order_t, n_bx, n_by)
    ov = (mode, table, window, pref, hscale, beta, width)
    v_open0 = window[(window.shape[0] - 1) // 2, (window.shape[0] - 1) // 2]
    ov_bound = (1, table, window, pref, hscale, beta, width)
    low_out = 0.0
    for j in range(rs.shape[0]):
        low_out = min(low_out, rglob[rs[j]])
    low_out = low_out / (1.0 - gamma)

    cap = max(64, 16 * (starts.shape[0] + rs.shape[0]))
    lst = np.empty(cap, dtype=np.int64)
    val = np.empty(cap)
    stamp = np.zeros(cap, dtype=np.int64)
    core = np.zeros(cap, dtype=np.bool_)
    n = 0
    seeds = np.concatenate((rs, starts))
    for j in range(seeds.shape[0]):
        s = seeds[j]
        lst = _grow(lst, n + k_count + 1)
        val = _grow(val, n + k_count + 1)
        n = _admit(s, n, loc, lst, val, cache, tg, ov)
        if j >= rs.shape[0]:
            core = _grow(core, n + k_count + 1)
            core[loc[s]] = True
            for k in range(k_count):
                t = nxt[s, k]
                n = _admit(t, n, loc, lst, val, cache, tg, ov)
    # the neighbourhood of every positive-reward state (walls near a subgoal)
    height = nxt.shape[0] // width
    for j in range(pos.shape[0]):
        gx = pos[j] % width
        gy = pos[j] // width
        for y in range(max(0, gy - seed_radius), min(height, gy + seed_radius + 1)):
            lst = _grow(lst, n + 2 * seed_radius + 2)
            val = _grow(val, n + 2 * seed_radius + 2)
            for x in range(max(0, gx - seed_radius), min(width, gx + seed_radius + 1)):
                t = y * width + x
                n = _admit(t, n, loc, lst, val, cache, tg, ov)

    rounds = 0
    sweeps = 0
    converged = False
    final = False
    succ = np.empty((0, k_count), dtype=np.int32)
    outv = np.empty((0, k_count))
    rew = np.empty(0)
    order = np.empty(0, dtype=np.int64)
    while rounds < max_rounds and n <= max_states:
        rounds += 1
        succ, outv, rew, order = _local_problem(lst, n, nxt, loc, rglob, cache, tg, ov)
        this_tol = tol if final else round_tol
        sweeps += _gauss_seidel(order, succ, outv, val, rew, gamma, a_coef, q,
                                this_tol * (1.0 - gamma) / gamma)
        if mode == 0 and n_pos > 1:
            # several rewarded states: value iteration solved with each outside state linked to
            # its best rewarded state's current value; then the links are re-chosen with the new
            # values until the weights settle (usually two or three passes)
            for _ in range(MAX_RELINK):
                change = 0.0
                w_max = 0.0
                for j in range(n_pos):
                    nw = max(val[loc[pos[j]]], 0.0) / v_open0
                    change = max(change, abs(nw - posw[j]) / max(nw, 1e-300))
                    posw[j] = nw
                    w_max = max(w_max, nw * excess)
                tg = (pos, posw, w_max, ptr, order_t, n_bx, n_by)
                _reset_cache(cache, lst, n, query, nxt)
                if change < RELINK_RTOL:
                    break
                succ, outv, rew, order = _local_problem(lst, n, nxt, loc, rglob, cache, tg, ov)
                sweeps += _gauss_seidel(order, succ, outv, val, rew, gamma, a_coef, q,
                                        this_tol * (1.0 - gamma) / gamma)
        # greedy simulations from every start along the intended outcome
        n_before = n
        stamp = _grow(stamp, n)
        core = _grow(core, n)
        for j in range(starts.shape[0]):
            s = starts[j]
            steps = 0
            while steps < max_sim_steps:
                i = loc[s]
                if stamp[i] == rounds:
                    break
                stamp[i] = rounds
                core[i] = True
                lst = _grow(lst, n + k_count)
                val = _grow(val, n + k_count)
                for k in range(k_count):
                    t = nxt[s, k]
                    n = _admit(t, n, loc, lst, val, cache, tg, ov)
                stamp = _grow(stamp, n)
                core = _grow(core, n)
                t = nxt[s, _sim_action(s, nxt, loc, val, core, tg, width, tie)]
                if t == s:
                    break
                s = t
                steps += 1
        if n == n_before:
            if final or this_tol <= tol:
                converged = True
                break
            final = True
        else:
            final = False

    # Q at the query states
    qv = np.empty((query.shape[0], k_count))
    for r in range(query.shape[0]):
        s = query[r]
        base = 0.0
        for k in range(k_count):
            t = nxt[s, k]
            j = loc[t]
            base += val[j] if j >= 0 else _outside_cached(t, cache, tg, ov)
        for a in range(k_count):
            t = nxt[s, a]
            j = loc[t]
            x = val[j] if j >= 0 else _outside_cached(t, cache, tg, ov)
            qv[r, a] = rglob[s] + gamma * (a_coef * x + q * base)
    _reset_cache(cache, lst, n, query, nxt)
    # certified bounds on the final sample set
    upper = np.empty(0)
    lower = np.empty(0)
    if bounds and converged:
        succ, outv, rew, order = _local_problem(lst, n, nxt, loc, rglob, cache, tg, ov_bound)
        _reset_cache(cache, lst, n, query, nxt)
        upper = np.empty(n)
        for i in range(n):
            upper[i] = _outside(lst[i], tg, ov_bound)
        _gauss_seidel(order, succ, outv, upper, rew, gamma, a_coef, q, tol * (1.0 - gamma) / gamma)
        for i in range(n):
            for k in range(k_count):
                if succ[i, k] < 0:
                    outv[i, k] = low_out
        lower = np.full(n, low_out)
        _gauss_seidel(order, succ, outv, lower, rew, gamma, a_coef, q, tol * (1.0 - gamma) / gamma)
        # values within tol of each fixed point: widen by tol to keep the bounds certified
        for i in range(n):
            upper[i] += tol
            lower[i] -= tol
    states = lst[:n].copy()
    values = val[:n].copy()
    # reset the shared scratch arrays
    for i in range(n):
        loc[lst[i]] = -1
    for j in range(rs.shape[0]):
        rglob[rs[j]] = 0.0
    return states, values, upper, lower, qv, rounds, sweeps, converged, pos, posw
