"""Value iteration on a sample set of states: the inner solve shared by both RTDP planners.

A *sample set* ``S~`` is a list of states ``arrays.states[:n]`` (insertion
order) with values ``arrays.values[:n]``; ``arrays.loc[s]`` is the slot of state
``s`` in that list, -1 for a state outside. The arrays span all states and live
in a per-process :class:`Workspace`, allocated once and left clean (``loc == -1``,
``reward == 0``, ``cache`` NaN) after every run, so a run costs what its sample
set costs and never touches all ``S`` states.

The local problem of ``S~`` (:func:`local_problem`) maps each successor to its
slot, or marks it as outside (``-1``, a fixed outside value ``outv``) or as
*linked* (``-2 - j``: ``outv`` times the current value of slot ``j``; the
far-field planner's rule for several rewarded states). :func:`gauss_seidel`
solves it in place in a given order, each state's self-transitions in closed
form (:func:`backup`); the update is a gamma-contraction, so stopping at
``max |V_{k+1} - V_k| < tol (1 - gamma) / gamma`` leaves the values within
``tol`` of the sample-set fixed point. :func:`accelerated_gauss_seidel` meets
the same rule in fewer sweeps by extrapolating the slow mode a subgoal's
neighbourhood creates.

Kernels assume the slip outcome model of :mod:`bnirl.gridworld.mdp` (the chosen
outcome with ``p``, each other one with ``q``) and are single-threaded.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike

from bnirl.gridworld.planners.targets import BRUTE_MAX, brute_nearest, build_index, nearest
from bnirl.gridworld.planners.value_iteration import is_slip_matrix


class Model(NamedTuple):
    """The grid MDP as the kernels see it (slip noise, state rewards, discount)."""

    next_state: np.ndarray
    """(S, K) int32 successor of each outcome."""
    p: float
    """Probability of the chosen outcome."""
    q: float
    """Probability of each other outcome."""
    gamma: float
    width: int
    """Cells per row (states are ``y * width + x``)."""


class SampleArrays(NamedTuple):
    """Scratch arrays over all ``S`` states (see the module docstring)."""

    loc: np.ndarray
    """(S,) int32 slot of each state in the sample set, -1 outside."""
    states: np.ndarray
    """(S,) int64 the sample set in insertion order (first ``n`` entries used)."""
    values: np.ndarray
    """(S,) float64 value of each slot."""
    reward: np.ndarray
    """(S,) float64 the loaded reward ``R(s)`` (0 elsewhere)."""
    stamp: np.ndarray
    """(S,) int64 per slot: round of the last simulation visit (far-field planner)."""
    core: np.ndarray
    """(S,) bool per slot: on the demonstration or a simulated path (far-field planner)."""
    cache: np.ndarray
    """(S,) float64 cached outside value of each state, NaN when not computed."""
    delta: np.ndarray
    """(S,) float64 per slot: the last sweep's change (:func:`accelerated_gauss_seidel`)."""


class Targets(NamedTuple):
    """Positive-reward states, their outside weights and a bucket index over them."""

    pos: np.ndarray
    """(m,) int64 states with positive net reward."""
    posw: np.ndarray
    """(m,) float64 weight of each in the outside rule (far-field planner; else the reward)."""
    w_max: float
    """Bound on ``posw * estimate(a, b) / estimate(a, 0)`` (the far-field index's pruning)."""
    ptr: np.ndarray
    order: np.ndarray
    n_bx: int
    n_by: int


class Workspace:
    """Per-process scratch arrays over all states (reset after every run, never reallocated)."""

    def __init__(self, n_states: int) -> None:
        self.arrays = SampleArrays(
            loc=np.full(n_states, -1, dtype=np.int32),
            states=np.empty(n_states, dtype=np.int64),
            values=np.empty(n_states),
            reward=np.zeros(n_states),
            stamp=np.zeros(n_states, dtype=np.int64),
            core=np.zeros(n_states, dtype=np.bool_),
            cache=np.full(n_states, np.nan),
            delta=np.zeros(n_states),
        )

    @property
    def n_states(self) -> int:
        """Number of states S the arrays span."""
        return int(self.arrays.loc.shape[0])

    def is_clean(self) -> bool:
        """True when no run left state behind (tests)."""
        a = self.arrays
        return bool(np.all(a.loc == -1) and not a.reward.any() and np.all(np.isnan(a.cache)))


def slip_model(next_state: np.ndarray, outcome_prob: np.ndarray, gamma: float, width: int) -> Model:
    """The kernels' view of a grid MDP; raises if the outcome model is not slip noise."""
    slip = is_slip_matrix(outcome_prob)
    if slip is None:
        raise ValueError("RTDP kernels need the slip outcome model (p on the diagonal, q elsewhere)")
    nxt = np.ascontiguousarray(next_state, dtype=np.int32)
    if nxt.shape[0] % width:
        raise ValueError(f"{nxt.shape[0]} states do not form rows of width {width}")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must be in (0, 1), got {gamma}")
    return Model(nxt, float(slip[0]), float(slip[1]), float(gamma), int(width))


def check_states(arr: ArrayLike, n: int, name: str) -> np.ndarray:
    """``arr`` as contiguous int64 states, raising unless every entry is in ``[0, n)``."""
    out = np.ascontiguousarray(arr, dtype=np.int64).ravel()
    if out.size and (out.min() < 0 or out.max() >= n):
        raise ValueError(f"{name} must be in [0, {n})")
    return out


class Inputs(NamedTuple):
    """Checked inputs of one planner call (one reward, or one subgoal reward per goal)."""

    model: Model
    reward_states: np.ndarray
    """int64 states carrying reward (the goals, for per-goal calls)."""
    reward_values: np.ndarray
    starts: np.ndarray
    query: np.ndarray
    workspace: Workspace


def checked_inputs(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    reward_states: ArrayLike,
    reward_values: ArrayLike,
    starts: np.ndarray,
    query: np.ndarray | None,
    workspace: Workspace | None,
) -> Inputs:
    """Validate a planner call: slip model, states in range, at least one start (query: starts)."""
    model = slip_model(next_state, outcome_prob, gamma, width)
    s_count = model.next_state.shape[0]
    rs = check_states(reward_states, s_count, "reward states")
    rv = np.ascontiguousarray(reward_values, dtype=np.float64).ravel()
    if rs.shape != rv.shape:
        raise ValueError("reward_states and reward_values must have the same length")
    st = check_states(starts, s_count, "start states")
    if st.size == 0:
        raise ValueError("RTDP needs at least one start state")
    qs = st if query is None else check_states(query, s_count, "query states")
    work = workspace if workspace is not None else Workspace(s_count)
    return Inputs(model, rs, rv, st, qs, work)


def checked_goal_inputs(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    width: int,
    goals: np.ndarray,
    c: float,
    starts: np.ndarray,
    query: np.ndarray,
    workspace: Workspace | None,
) -> Inputs:
    """:func:`checked_inputs` for per-goal calls: one eq.-4 reward ``c`` per goal state."""
    goals = np.asarray(goals).ravel()
    return checked_inputs(
        next_state, outcome_prob, gamma, width, goals, np.full(goals.shape, float(c)), starts, query, workspace
    )


class RunStats(NamedTuple):
    """What :func:`per_goal` needs from one planner run."""

    states: np.ndarray
    q: np.ndarray
    rounds: int
    sweeps: int


def per_goal(inputs: Inputs, run: Callable[[int], RunStats]) -> tuple[np.ndarray, np.ndarray]:
    """(G, n_query, A) Q-values and (G, 3) statistics (sample-set size, rounds, sweeps) of
    ``run(i)`` for each goal ``inputs.reward_states[i]``."""
    g_count = inputs.reward_states.shape[0]
    qout = np.empty((g_count, inputs.query.shape[0], inputs.model.next_state.shape[1]))
    stats = np.empty((g_count, 3), dtype=np.int64)
    for i in range(g_count):
        out = run(i)
        qout[i] = out.q
        stats[i] = (out.states.shape[0], out.rounds, out.sweeps)
    return qout, stats


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def load_rewards(arrays, rs, rv):
    """Add the reward entries ``rv`` at states ``rs`` into ``arrays.reward`` (net per state)."""
    for j in range(rs.shape[0]):
        arrays.reward[rs[j]] += rv[j]


@numba.njit(cache=True)
def release(arrays, n, rs):
    """Leave the workspace clean: forget the sample set's slots and the loaded reward."""
    for i in range(n):
        arrays.loc[arrays.states[i]] = -1
    for j in range(rs.shape[0]):
        arrays.reward[rs[j]] = 0.0


@numba.njit(cache=True)
def positive_states(arrays, rs):
    """Unique states of ``rs`` whose net loaded reward is positive, and those rewards."""
    pos = np.empty(rs.shape[0], dtype=np.int64)
    w = np.empty(rs.shape[0])
    m = 0
    for j in range(rs.shape[0]):
        s = rs[j]
        if arrays.reward[s] <= 0:
            continue
        dup = False
        for r in range(m):
            if pos[r] == s:
                dup = True
        if not dup:
            pos[m] = s
            w[m] = arrays.reward[s]
            m += 1
    return pos[:m], w[:m]


@numba.njit(cache=True)
def make_targets(pos, posw, w_max, width, height):
    """:class:`Targets` over ``pos`` with a fresh bucket index."""
    ptr, order, n_bx, n_by = build_index(pos, width, height)
    return Targets(pos, posw, w_max, ptr, order, n_bx, n_by)


@numba.njit(cache=True)
def nearest_target(t, targets, width):
    """``(chebyshev, squared euclidean)`` distance from ``t`` to the nearest target."""
    if targets.pos.shape[0] <= BRUTE_MAX:
        return brute_nearest(t, targets.pos, width)
    return nearest(t, targets.pos, width, targets.ptr, targets.order, targets.n_bx, targets.n_by)


@numba.njit(cache=True)
def distance_order(arrays, n, targets, width):
    """Slots ``0..n-1`` by increasing king-move distance to the nearest target (stable)."""
    dist = np.zeros(n, dtype=np.int64)
    pos = targets.pos
    if 0 < pos.shape[0] <= BRUTE_MAX:  # the arrays, not the tuple, per call (numba counts references)
        for i in range(n):
            dist[i] = brute_nearest(arrays.states[i], pos, width)[0]
    elif pos.shape[0] > 0:
        for i in range(n):
            dist[i] = nearest(arrays.states[i], pos, width, targets.ptr, targets.order, targets.n_bx, targets.n_by)[0]
    return np.argsort(dist, kind="mergesort")


@numba.njit(cache=True)
def admit(t, n, arrays, value):
    """Add state ``t`` to the sample set at slot ``n`` with ``value`` unless it is in; new size."""
    if arrays.loc[t] < 0:
        arrays.loc[t] = n
        arrays.states[n] = t
        arrays.values[n] = value
        n += 1
    return n


@numba.njit(cache=True)
def local_problem(model, arrays, n, stay_put=False):
    """Successor slots, zero outside values and rewards of the sample set.

    A successor outside the set is ``-1`` (worth 0, the zero-outside rule) or,
    with ``stay_put``, the state's own slot (the sample set as its own MDP: a
    move that would leave it keeps the agent in place).
    """
    nxt = model.next_state
    k_count = nxt.shape[1]
    succ = np.empty((n, k_count), dtype=np.int32)
    rew = np.empty(n)
    for i in range(n):
        s = arrays.states[i]
        rew[i] = arrays.reward[s]
        for k in range(k_count):
            j = arrays.loc[nxt[s, k]]
            succ[i, k] = i if (j < 0 and stay_put) else j
    return succ, np.zeros((n, k_count)), rew


@numba.njit(cache=True, inline="always")
def closed_form(rew_i, s_o, m_o, n_self, gamma, a_coef, q):
    """A state's backed-up value with its ``n_self`` self-transitions solved in closed form.

    ``S_o`` the sum and ``M_o`` the max of the other successors' values (``-inf``
    when every outcome stays): a stay-like action gives ``(R + g q S_o) / (1 - g
    (p - q) - g q K)``, the best move ``(R + g (p - q) M_o + g q S_o) / (1 - g q
    K)``; the value is the larger.
    """
    stay = (rew_i + gamma * q * s_o) / (1.0 - gamma * a_coef - gamma * q * n_self)
    if m_o == -np.inf:
        return stay
    move = (rew_i + gamma * a_coef * m_o + gamma * q * s_o) / (1.0 - gamma * q * n_self)
    return max(stay, move)


@numba.njit(cache=True, inline="always")
def backup_slot(model, loc, states, values, reward, i, stay_put):
    """:func:`backup` of slot ``i`` read straight from the sample set (no local problem built).

    Outside successors are worth 0, or with ``stay_put`` keep the agent in slot ``i``.
    """
    nxt = model.next_state
    s = states[i]
    n_self = 0
    s_o = 0.0
    m_o = -np.inf
    for k in range(nxt.shape[1]):
        j = loc[nxt[s, k]]
        if j == i or (j < 0 and stay_put):
            n_self += 1
            continue
        x = values[j] if j >= 0 else 0.0
        s_o += x
        m_o = max(m_o, x)
    return closed_form(reward[s], s_o, m_o, n_self, model.gamma, model.p - model.q, model.q)


@numba.njit(cache=True, inline="always")
def backup(i, succ, outv, val, rew_i, gamma, a_coef, q):
    """Local update of slot ``i`` with its self-transitions solved in closed form.

    ``succ[i, k]``: the successor's slot, -1 for an outside state of fixed value
    ``outv[i, k]``, or ``-2 - j`` for an outside state worth ``outv[i, k]`` times
    the value of slot ``j``; the value is :func:`closed_form` of the others.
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
    return closed_form(rew_i, s_o, m_o, n_self, gamma, a_coef, q)


@numba.njit(cache=True)
def gauss_seidel(order, succ, outv, val, rew, model, tol):
    """Sweep the local problem in ``order`` until its values are within ``tol`` of the fixed point.

    Returns the number of sweeps.
    """
    gamma = model.gamma
    a_coef = model.p - model.q
    threshold = tol * (1.0 - gamma) / gamma
    sweeps = 0
    while True:
        diff = 0.0
        for idx in range(order.shape[0]):
            i = order[idx]
            nv = backup(i, succ, outv, val, rew[i], gamma, a_coef, model.q)
            d = abs(nv - val[i])
            if d > diff:
                diff = d
            val[i] = nv
        sweeps += 1
        if diff < threshold:
            return sweeps


EXTRAPOLATE_STABLE = 0.05
"""Ratio settling of :func:`accelerated_gauss_seidel`: successive ratios within this fraction of
``1 - r`` of each other, twice in a row, before an extrapolation."""
EXTRAPOLATE_PROGRESS = 0.5
"""An extrapolation waits until the sweep change is below this fraction of the change at the
previous one, so there are finitely many and the plain sweeps (a contraction) finish the solve."""


@numba.njit(cache=True)
def accelerated_gauss_seidel(order, succ, outv, val, rew, model, tol, delta):
    """:func:`gauss_seidel` with extrapolation of the slowest mode; same fixed point and stopping rule.

    Near a subgoal the greedy policy keeps the agent there, so the sample set's
    values converge like a nearly recurrent chain: one error mode of one sign,
    shrinking by a ratio ``r`` close to 1 per sweep (0.94 measured on a
    10^6-state demonstration). Once the per-sweep changes ``delta`` (``(n,)``
    scratch) all have one sign and the ratio of their largest magnitudes has
    settled, the remaining error of that mode is ``delta * r / (1 - r)`` and is
    added at once (Lyusternik's extrapolation). The stopping rule is the plain
    sweep's, ``max |V_{k+1} - V_k| < tol (1 - gamma) / gamma``, checked on
    sweeps only, so the ``tol`` bound holds whatever the extrapolations did.
    An extrapolation can overshoot (with rewards of both signs on a sample set
    that keeps the agent in, it did, and the solve never ended), so each waits
    until the change has halved since the last (:data:`EXTRAPOLATE_PROGRESS`):
    there are finitely many, and plain sweeps end the solve. Returns the number
    of sweeps.
    """
    gamma = model.gamma
    a_coef = model.p - model.q
    threshold = tol * (1.0 - gamma) / gamma
    n = order.shape[0]
    sweeps = 0
    prev_m = 0.0
    prev_r = -1.0
    streak = 0
    last_extrapolated = np.inf
    while True:
        diff = 0.0
        lo = np.inf
        hi = -np.inf
        for idx in range(n):
            i = order[idx]
            nv = backup(i, succ, outv, val, rew[i], gamma, a_coef, model.q)
            d = nv - val[i]
            delta[i] = d
            diff = max(diff, abs(d))
            lo = min(lo, d)
            hi = max(hi, d)
            val[i] = nv
        sweeps += 1
        if diff < threshold:
            return sweeps
        m = hi if lo >= 0.0 else (lo if hi <= 0.0 else 0.0)  # 0: changes of both signs
        r = m / prev_m if prev_m != 0.0 else -1.0
        streak = streak + 1 if 0.0 < r < 1.0 and abs(r - prev_r) < EXTRAPOLATE_STABLE * (1.0 - r) else 0
        if streak >= 2 and diff < EXTRAPOLATE_PROGRESS * last_extrapolated:
            f = r / (1.0 - r)
            for i in range(n):
                val[i] += delta[i] * f
            streak = 0
            m = 0.0
            last_extrapolated = diff
        prev_m = m
        prev_r = r


@numba.njit(cache=True)
def q_from_successors(reward_s, xs, model, out):
    """``out[a] = R(s) + gamma * (p - q) * xs[a] + gamma * q * sum(xs)`` (``xs``: successor values)."""
    base = 0.0
    for k in range(xs.shape[0]):
        base += xs[k]
    for a in range(xs.shape[0]):
        out[a] = reward_s + model.gamma * ((model.p - model.q) * xs[a] + model.q * base)
