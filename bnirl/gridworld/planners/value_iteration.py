"""Exact value iteration on a neighbour-table MDP, many reward functions at once.

Values are stored as ``V[s, g]`` (S, G): one column per reward function (one per
candidate subgoal in BNIRL), so a sweep gathers the nine successor *rows* of a
state and updates all G columns with contiguous, SIMD-friendly loops.

Bellman backup for state rewards (see :mod:`bnirl.gridworld.mdp`)::

    Q(s, a) = R(s) + gamma * sum_k outcome_prob[a, k] * V(next_state[s, k])
    V(s)    = max_a Q(s, a)

For the grid world's slip noise (chosen outcome ``p``, every other ``q``) the
backup collapses to ``R(s) + gamma * ((p - q) max_k V(n_k) + q sum_k V(n_k))``,
18 operations per state and reward instead of 81; other outcome matrices use
the general kernel.

Stopping rule (stated and tested): synchronous sweeps until a proven bound on
``max |V - V*|`` is ``<= tol`` (see :func:`value_iteration`: MacQueen's bounds
by default, the classical ``max |T V - V| (gamma/(1-gamma))`` on request). The
Q-values computed from the result are then within ``gamma * tol`` of Q*.

Kernels are single-threaded on purpose: the benchmark compares serial methods
with the explicitly parallel one (:mod:`bnirl.gridworld.parallel`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from bnirl.gridworld.planners.rewards import SparseRewards, subgoal_rewards

DEFAULT_TOL = 1e-6
"""Default bound on max |V - V*| (in reward units)."""
DEFAULT_CHUNK_MB = 512.0
"""Working-set budget of :func:`subgoal_q_streamed` (value tables of one chunk of rewards)."""
ARRAYS_PER_COLUMN = 5
"""(S,) float64 arrays :func:`value_iteration` holds per reward column at its peak
(result, two sweep buffers, and the compacted pair when some columns stop)."""


@dataclass(frozen=True)
class VIResult:
    """Values of G reward functions with the sweep count and the final residual."""

    values: np.ndarray
    """(S, G) value of every state under every reward."""
    sweeps: int
    residual: float
    """max |V_k - V_{k-1}| of the last sweep."""
    converged: bool
    """True when the stopping rule was met (so max |V - V*| <= tol)."""
    tol: float
    error_bound: float
    """Proven bound on max |V - V*| at return (the worst column)."""
    column_sweeps: np.ndarray | None = None
    """(G,) sweeps each column needed (columns stop independently)."""


def is_slip_matrix(outcome_prob: np.ndarray) -> tuple[float, float] | None:
    """``(p, q)`` if ``outcome_prob`` is ``p`` on the diagonal and ``q`` elsewhere, else None."""
    m = np.asarray(outcome_prob, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] < 2:
        return None
    p = float(m[0, 0])
    q = float(m[0, 1])
    expect = np.full(m.shape, q)
    np.fill_diagonal(expect, p)
    return (p, q) if np.array_equal(m, expect) else None


def value_iteration(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    rewards: SparseRewards,
    *,
    tol: float = DEFAULT_TOL,
    max_sweeps: int = 100_000,
    extrapolate: bool = True,
) -> VIResult:
    """Solve ``G`` state-reward MDPs that share the transitions, to within ``tol`` of V*.

    Synchronous (Jacobi) sweeps from ``V = 0``. With ``extrapolate`` (default)
    the stopping rule uses MacQueen's bounds, per reward column::

        T V + gamma/(1-gamma) min(T V - V) <= V* <= T V + gamma/(1-gamma) max(T V - V)

    stopping when half the gap is ``<= tol`` and returning the midpoint. The
    slowest error mode of discounted VI is (nearly) constant over the states, so
    the span ``max - min`` shrinks long before ``max |T V - V|`` does. Without
    ``extrapolate`` it is the classical rule ``max |T V - V| < tol (1-gamma)/gamma``
    returning ``T V``. Either way ``max |V - V*| <= tol`` on return. Each column
    stops as soon as its own bound holds, so a reward's values do not depend on
    which other rewards are solved with it (chunked parallel runs are exact).
    """
    nxt, m = _checked_mdp(next_state, outcome_prob, gamma, rewards, tol)
    slip = is_slip_matrix(m)
    factor = gamma / (1.0 - gamma)
    cols = _Columns(rewards)
    v = np.zeros((nxt.shape[0], rewards.n_rewards))
    w = np.empty_like(v)
    sweeps = 0
    while cols.active.size and sweeps < max_sweeps:
        dmin = np.empty(cols.active.size)
        dmax = np.empty(cols.active.size)
        if slip is not None:
            _sweep_slip(v, w, nxt, cols.ptr, cols.col, cols.val, gamma, slip[0] - slip[1], slip[1], dmin, dmax)
        else:
            _sweep_general(v, w, nxt, m, cols.ptr, cols.col, cols.val, gamma, dmin, dmax)
        sweeps += 1
        resid = np.maximum(dmax, -dmin)
        bound = factor * (dmax - dmin) / 2.0 if extrapolate else factor * resid
        done = cols.record(sweeps, resid, bound, tol)
        if np.any(done):
            shift = factor * (dmin[done] + dmax[done]) / 2.0 if extrapolate else 0.0
            v, w = cols.retire(done, w, shift)
        else:
            v, w = w, v
    return cols.result(v, tol)


def value_iteration_single(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    rewards: SparseRewards,
    *,
    tol: float = DEFAULT_TOL,
    max_sweeps: int = 100_000,
) -> VIResult:
    """:func:`value_iteration` of one reward under slip noise, the whole loop compiled.

    The same sweeps, arithmetic (in the same order), MacQueen stopping rule and
    midpoint as :func:`value_iteration` with ``extrapolate=True``, so its values
    are bit-identical to it; it saves the per-sweep Python bookkeeping and the
    column loops, which dominate for a single reward (the far-field table's
    solves, :mod:`bnirl.gridworld.planners.farfield`).
    """
    nxt, m = _checked_mdp(next_state, outcome_prob, gamma, rewards, tol)
    slip = is_slip_matrix(m)
    if slip is None or rewards.n_rewards != 1:
        raise ValueError("value_iteration_single needs slip noise and exactly one reward")
    factor = gamma / (1.0 - gamma)
    values, sweeps, resid, bound = _solve_slip_single(
        nxt, rewards.ptr, rewards.val, gamma, slip[0] - slip[1], slip[1], factor, tol, max_sweeps
    )
    return VIResult(
        values=values[:, None],
        sweeps=sweeps,
        residual=resid,
        converged=bool(bound <= tol),
        tol=tol,
        error_bound=bound,
        column_sweeps=np.array([sweeps], dtype=np.int64),
    )


@numba.njit(cache=True)
def _solve_slip_single(nxt, ptr, val, gamma, a_coef, b_coef, factor, tol, max_sweeps):
    """Sweeps of :func:`_sweep_slip` for one column until MacQueen's bound holds."""
    s_count, k_count = nxt.shape
    v = np.zeros(s_count)
    w = np.empty(s_count)
    resid = np.inf
    bound = np.inf
    for sweeps in range(1, max_sweeps + 1):
        dmin = np.inf
        dmax = -np.inf
        for s in range(s_count):
            x = v[nxt[s, 0]]
            mx = x
            sm = x
            for k in range(1, k_count):
                x = v[nxt[s, k]]
                mx = max(mx, x)
                sm += x
            mx = gamma * (a_coef * mx + b_coef * sm)
            for j in range(ptr[s], ptr[s + 1]):
                mx += val[j]
            d = mx - v[s]
            dmin = min(dmin, d)
            dmax = max(dmax, d)
            w[s] = mx
        resid = max(dmax, -dmin)
        bound = factor * (dmax - dmin) / 2.0
        if bound <= tol:
            shift = factor * (dmin + dmax) / 2.0
            for s in range(s_count):
                w[s] = w[s] + shift
            return w, sweeps, resid, bound
        v, w = w, v
    return v, max_sweeps, resid, bound


def _checked_mdp(
    next_state: np.ndarray, outcome_prob: np.ndarray, gamma: float, rewards: SparseRewards, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous ``(next_state, outcome_prob)``, raising on inconsistent shapes or parameters."""
    nxt = np.ascontiguousarray(next_state, dtype=np.int32)
    s_count, k_count = nxt.shape
    m = np.ascontiguousarray(outcome_prob, dtype=np.float64)
    if m.shape[1] != k_count:
        raise ValueError(f"outcome_prob has {m.shape[1]} outcomes, next_state {k_count}")
    if rewards.n_states != s_count:
        raise ValueError(f"rewards are for {rewards.n_states} states, MDP has {s_count}")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must be in (0, 1), got {gamma}")
    if tol <= 0:
        raise ValueError(f"tol must be positive, got {tol}")
    return nxt, m


class _Columns:
    """Reward columns still being swept, and the results of those that stopped.

    Every column stops on its own, so a column's result does not depend on the others.
    """

    def __init__(self, rewards: SparseRewards) -> None:
        g_count = rewards.n_rewards
        self.rewards = rewards
        self.out = np.zeros((rewards.n_states, g_count))
        self.sweeps = np.zeros(g_count, dtype=np.int64)
        self.bound = np.full(g_count, math.inf)
        self.resid = np.full(g_count, math.inf)
        self.active = np.arange(g_count)
        self.ptr, self.col, self.val = rewards.ptr, rewards.col, rewards.val

    def record(self, sweeps: int, resid: np.ndarray, bound: np.ndarray, tol: float) -> np.ndarray:
        """Note a sweep of the active columns; which of them now meet the stopping rule."""
        self.sweeps[self.active] = sweeps
        self.bound[self.active] = bound
        self.resid[self.active] = resid
        return bound <= tol

    def retire(self, done: np.ndarray, w: np.ndarray, shift: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Store the finished columns (``w`` plus ``shift``); sweep buffers for the rest."""
        self.out[:, self.active[done]] = w[:, done] + shift
        keep = ~done
        self.active = self.active[keep]
        if not self.active.size:
            return w, w
        v = np.ascontiguousarray(w[:, keep])
        # column indices of the remaining rewards, renumbered 0..len(active)-1
        self.ptr, self.col, self.val = _reward_subset(self.rewards, self.active)
        return v, np.empty_like(v)

    def result(self, v: np.ndarray, tol: float) -> VIResult:
        """The values (unfinished columns as they stand) and the stopping record."""
        if self.active.size:
            self.out[:, self.active] = v
        return VIResult(
            values=self.out,
            sweeps=int(self.sweeps.max(initial=0)),
            residual=float(self.resid.max(initial=0.0)),
            converged=bool(np.all(self.bound <= tol)),
            tol=tol,
            error_bound=float(self.bound.max(initial=0.0)),
            column_sweeps=self.sweeps,
        )


def chunk_columns(n_states: int, chunk_mb: float = DEFAULT_CHUNK_MB) -> int:
    """Reward columns per chunk so that one chunk's value tables fit ``chunk_mb``."""
    per_column = ARRAYS_PER_COLUMN * n_states * 8
    return max(1, int(chunk_mb * 2**20 // per_column))


def subgoal_q_streamed(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    goals: np.ndarray,
    query: np.ndarray,
    *,
    c: float = 1.0,
    tol: float = DEFAULT_TOL,
    chunk_mb: float = DEFAULT_CHUNK_MB,
) -> tuple[np.ndarray, np.ndarray]:
    """(G, n, A) Q-values at ``query`` of each goal's eq.-4 reward by exact VI, and (G,) sweeps.

    Streams the rewards: solves :func:`chunk_columns` of them at a time, keeps
    only their Q-values at the query states (what the likelihood needs) and
    drops their value tables, so memory stays within ``chunk_mb`` plus the
    neighbour table whatever the number of candidates (10^6 states x 600
    candidates would be 4.8 GB per value table). Each column stops on its own
    (:func:`value_iteration`), so the result does not depend on the chunking.
    """
    goals = np.asarray(goals, dtype=np.int64).ravel()
    query = np.asarray(query, dtype=np.int64).ravel()
    s_count, k_count = np.asarray(next_state).shape
    cols = chunk_columns(s_count, chunk_mb)
    q = np.empty((goals.size, query.size, k_count))
    sweeps = np.zeros(goals.size, dtype=np.int64)
    for lo in range(0, goals.size, cols):
        hi = min(goals.size, lo + cols)
        rewards = subgoal_rewards(goals[lo:hi], s_count, c)
        vi = value_iteration(next_state, outcome_prob, gamma, rewards, tol=tol)
        if not vi.converged:
            raise RuntimeError("value iteration did not converge")
        q[lo:hi] = q_values(next_state, outcome_prob, gamma, rewards, vi.values, query)
        assert vi.column_sweeps is not None  # value_iteration always counts them
        sweeps[lo:hi] = vi.column_sweeps
        del vi  # the chunk's value tables go before the next chunk's are made
    return q, sweeps


def _reward_subset(rewards: SparseRewards, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-state CSR of the rewards in ``keep``, columns renumbered in that order."""
    sub = SparseRewards(rewards.states[keep], rewards.values[keep], rewards.n_states)
    return sub.ptr, sub.col, sub.val


def q_values(
    next_state: np.ndarray,
    outcome_prob: np.ndarray,
    gamma: float,
    rewards: SparseRewards,
    values: np.ndarray,
    states: np.ndarray,
) -> np.ndarray:
    """(G, n, A) Q-values at ``states`` from values ``V[s, g]`` (one Bellman backup)."""
    states = np.asarray(states, dtype=np.int64)
    succ = np.asarray(next_state)[states]  # (n, K)
    vn = values[succ]  # (n, K, G)
    q = gamma * np.einsum("ak,nkg->gna", np.asarray(outcome_prob), vn)
    q += rewards.at(states).T[:, :, None]
    return q


def greedy_policy(
    next_state: np.ndarray, outcome_prob: np.ndarray, gamma: float, rewards: SparseRewards, values: np.ndarray
) -> np.ndarray:
    """(S, G) greedy action (lowest index among ties) of every state for every reward."""
    s_count = np.asarray(next_state).shape[0]
    out = np.empty((s_count, values.shape[1]), dtype=np.int64)
    step = 65536
    for lo in range(0, s_count, step):
        idx = np.arange(lo, min(lo + step, s_count))
        out[idx] = np.argmax(q_values(next_state, outcome_prob, gamma, rewards, values, idx), axis=2).T
    return out


@numba.njit(cache=True)
def _sweep_slip(v, w, nxt, ptr, col, val, gamma, a_coef, b_coef, dmin, dmax):
    """One synchronous slip-noise backup ``w = T v``; per-column min/max of ``w - v``."""
    s_count, g_count = v.shape
    k_count = nxt.shape[1]
    mx = np.empty(g_count)
    sm = np.empty(g_count)
    for g in range(g_count):
        dmin[g] = np.inf
        dmax[g] = -np.inf
    for s in range(s_count):
        t = nxt[s, 0]
        for g in range(g_count):
            x = v[t, g]
            mx[g] = x
            sm[g] = x
        for k in range(1, k_count):
            t = nxt[s, k]
            for g in range(g_count):
                x = v[t, g]
                mx[g] = max(mx[g], x)
                sm[g] += x
        for g in range(g_count):
            mx[g] = gamma * (a_coef * mx[g] + b_coef * sm[g])
        for j in range(ptr[s], ptr[s + 1]):
            mx[col[j]] += val[j]
        for g in range(g_count):
            d = mx[g] - v[s, g]
            dmin[g] = min(dmin[g], d)
            dmax[g] = max(dmax[g], d)
            w[s, g] = mx[g]


@numba.njit(cache=True)
def _sweep_general(v, w, nxt, m, ptr, col, val, gamma, dmin, dmax):
    """One synchronous general backup ``w = max_a sum_k m[a, k] v(n_k)``."""
    s_count, g_count = v.shape
    a_count, k_count = m.shape
    vn = np.empty((k_count, g_count))
    best = np.empty(g_count)
    for g in range(g_count):
        dmin[g] = np.inf
        dmax[g] = -np.inf
    for s in range(s_count):
        for k in range(k_count):
            t = nxt[s, k]
            for g in range(g_count):
                vn[k, g] = v[t, g]
        for g in range(g_count):
            best[g] = -np.inf
        for a in range(a_count):
            for g in range(g_count):
                acc = 0.0
                for k in range(k_count):
                    acc += m[a, k] * vn[k, g]
                best[g] = max(best[g], acc)
        for g in range(g_count):
            best[g] *= gamma
        for j in range(ptr[s], ptr[s + 1]):
            best[col[j]] += val[j]
        for g in range(g_count):
            d = best[g] - v[s, g]
            dmin[g] = min(dmin[g], d)
            dmax[g] = max(dmax[g], d)
            w[s, g] = best[g]


def dense_value_iteration(
    transitions: np.ndarray,
    reward: np.ndarray,
    gamma: float,
    *,
    tol: float = DEFAULT_TOL,
    max_sweeps: int = 1_000_000,
    stop: str = "bound",
) -> tuple[np.ndarray, np.ndarray, int]:
    """Reference VI on a dense MDP: ``transitions`` (A, S, S), ``reward`` (S,) or (S, A).

    ``stop="bound"``: the same MacQueen rule and midpoint as :func:`value_iteration`
    (``max |V - V*| <= tol``). ``stop="span"``: pymdptoolbox's rule (Puterman
    6.6), stop when ``span(V_k - V_{k-1}) < tol (1 - gamma) / gamma`` and return
    ``V_k`` itself. Returns ``(V, greedy policy, sweeps)``.
    """
    if stop not in ("bound", "span"):
        raise ValueError(f"stop must be 'bound' or 'span', got {stop!r}")
    p = np.asarray(transitions, dtype=np.float64)
    a_count, s_count, _ = p.shape
    r = np.asarray(reward, dtype=np.float64)
    r_sa = np.repeat(r[:, None], a_count, axis=1) if r.ndim == 1 else r
    factor = gamma / (1.0 - gamma)
    v = np.zeros(s_count)
    sweep = 0
    for sweep in range(1, max_sweeps + 1):  # noqa: B007 - the count of sweeps run is returned
        nv = (r_sa + gamma * np.einsum("ast,t->sa", p, v)).max(axis=1)
        d = nv - v
        v = nv
        if stop == "span" and d.max() - d.min() < tol / factor:
            break
        if stop == "bound" and factor * (d.max() - d.min()) / 2.0 <= tol:
            v = v + factor * (d.max() + d.min()) / 2.0
            break
    q = r_sa + gamma * np.einsum("ast,t->sa", p, v)
    return v, np.argmax(q, axis=1), sweep


def dense_policy_values(transitions: np.ndarray, reward: np.ndarray, gamma: float, policy: np.ndarray) -> np.ndarray:
    """Exact values of a fixed policy: solve ``(I - gamma P_pi) V = R_pi``."""
    p = np.asarray(transitions, dtype=np.float64)
    s_count = p.shape[1]
    pol = np.asarray(policy, dtype=np.int64)
    p_pi = p[pol, np.arange(s_count), :]
    r = np.asarray(reward, dtype=np.float64)
    r_pi = r if r.ndim == 1 else r[np.arange(s_count), pol]
    return np.linalg.solve(np.eye(s_count) - gamma * p_pi, r_pi)
