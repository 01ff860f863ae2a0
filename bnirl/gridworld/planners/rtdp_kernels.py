"""Compiled kernels of the paper's RTDP (:mod:`bnirl.gridworld.planners.rtdp` says what and why).

A run works on a :class:`~bnirl.gridworld.planners.sample_set.Workspace` whose
first ``n0`` slots already hold the seed set (:func:`seed_set`, admitted once
for every reward of a demonstration); a run grows the set beyond ``n0`` and
gives those slots back (:func:`release_growth`), so the next reward starts
from the same seed. ``limits`` is :class:`~bnirl.gridworld.planners.rtdp.Limits`.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from bnirl.gridworld.mdp import STAY
from bnirl.gridworld.planners.sample_set import (
    EXTRAPOLATE_PROGRESS,
    EXTRAPOLATE_STABLE,
    accelerated_gauss_seidel,
    admit,
    backup_slot,
    distance_order,
    load_rewards,
    local_problem,
    make_targets,
    positive_states,
    q_from_successors,
)

OUTSIDE_VALUE = 0.0
"""Value of a state outside the sample set under the zero-outside boundary."""


class RunOutput(NamedTuple):
    """What one kernel run returns (see :class:`~bnirl.gridworld.planners.rtdp.RTDPResult`)."""

    states: np.ndarray
    values: np.ndarray
    q: np.ndarray
    sizes: np.ndarray
    rounds: int
    sweeps: int
    converged: bool
    backups: int


@numba.njit(cache=True, inline="always")
def successor_value(loc, values, t, here, stay_put):
    """Value of successor ``t`` seen from slot ``here``: its own, else 0 or (stay-put) ``here``'s."""
    j = loc[t]
    if j >= 0:
        return values[j]
    if stay_put and here >= 0:
        return values[here]
    return OUTSIDE_VALUE


@numba.njit(cache=True, inline="always")
def greedy_action(nxt, loc, values, s, stay_put):
    """``argmax_a V(intended cell of a)`` on the current values; ties to stay, then lowest index."""
    here = loc[s]
    best = STAY
    best_v = successor_value(loc, values, nxt[s, STAY], here, stay_put)
    for a in range(nxt.shape[1]):
        if a == STAY:
            continue
        v = successor_value(loc, values, nxt[s, a], here, stay_put)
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
def seed_set(model, arrays, starts):
    """Admit the start states and their one-step successors (value 0); the set's size."""
    nxt = model.next_state
    n = 0
    for j in range(starts.shape[0]):
        s = starts[j]
        n = admit(s, n, arrays, OUTSIDE_VALUE)
        for k in range(nxt.shape[1]):
            n = admit(nxt[s, k], n, arrays, OUTSIDE_VALUE)
    return n


@numba.njit(cache=True)
def solve(model, arrays, n, targets, tol, stay_put, streamlined=False):
    """Value iteration on the first ``n`` slots to ``tol`` under the boundary rule; the sweeps.

    ``streamlined``: :func:`streamlined_gauss_seidel` (the same sweeps with each slot's closed-form
    denominators inverted once per solve and no outside-value table), else
    :func:`~bnirl.gridworld.planners.sample_set.accelerated_gauss_seidel` (the earlier kernel).
    """
    if streamlined:
        succ, n_self = seed_problem(model, arrays, n, stay_put)
        rew = np.empty(n)
        for i in range(n):
            rew[i] = arrays.reward[arrays.states[i]]
        order = distance_order(arrays, n, targets, model.width)
        return streamlined_gauss_seidel(order, succ, n_self, arrays.values, rew, model, tol, arrays.delta)
    succ, outv, rew = local_problem(model, arrays, n, stay_put)
    order = distance_order(arrays, n, targets, model.width)
    return accelerated_gauss_seidel(order, succ, outv, arrays.values, rew, model, tol, arrays.delta)


@numba.njit(cache=True)
def inverse_denominators(n_self, gamma, a_coef, q):
    """Per slot, ``1 / (1 - g (p - q) - g q K)`` (stay-like) and ``1 / (1 - g q K)`` (best move) of
    :func:`~bnirl.gridworld.planners.sample_set.closed_form`, ``K`` its self-transitions."""
    n = n_self.shape[0]
    inv_stay = np.empty(n)
    inv_move = np.empty(n)
    for i in range(n):
        inv_stay[i] = 1.0 / (1.0 - gamma * a_coef - gamma * q * n_self[i])
        inv_move[i] = 1.0 / (1.0 - gamma * q * n_self[i])
    return inv_stay, inv_move


@numba.njit(cache=True)
def streamlined_gauss_seidel(order, succ, n_self, val, rew, model, tol, delta):
    """:func:`~bnirl.gridworld.planners.sample_set.accelerated_gauss_seidel` for the paper RTDP's
    local problem (a successor is a slot, itself, or -1: outside, worth OUTSIDE_VALUE): the same
    sweeps, extrapolation rules and stopping rule, the closed form's denominators inverted once
    per solve. Returns the number of sweeps."""
    gamma = model.gamma
    a_coef = model.p - model.q
    gq = gamma * model.q
    ga = gamma * a_coef
    threshold = tol * (1.0 - gamma) / gamma
    inv_stay, inv_move = inverse_denominators(n_self, gamma, a_coef, model.q)
    n = order.shape[0]
    k_count = succ.shape[1]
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
            s_o = 0.0
            m_o = -np.inf
            for k in range(k_count):
                j = succ[i, k]
                if j == i:
                    continue
                x = val[j] if j >= 0 else OUTSIDE_VALUE
                s_o += x
                m_o = max(m_o, x)
            nv = (rew[i] + gq * s_o) * inv_stay[i]
            if m_o != -np.inf:
                nv = max(nv, (rew[i] + ga * m_o + gq * s_o) * inv_move[i])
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
def simulate(model, arrays, start, rng, max_steps, path, stay_put):
    """One greedy trial from ``start`` with sampled outcomes; visited states into ``path``, count.

    Zero-outside: the trial moves on the whole grid. Stay-put: on the sample
    set's own MDP, so an outcome that would leave the set keeps the agent in place.
    """
    nxt = model.next_state
    loc, values = arrays.loc, arrays.values
    s = start
    path[0] = s
    m = 1
    for _ in range(max_steps):
        a = greedy_action(nxt, loc, values, s, stay_put)
        if a == STAY:
            break
        t = nxt[s, sample_outcome(a, rng.random(), model.p, model.q, nxt.shape[1])]
        if stay_put and loc[t] < 0:
            t = s
        s = t
        path[m] = s
        m += 1
    return m


@numba.njit(cache=True)
def admit_path(model, arrays, n, path, m):
    """Add the visited states and their one-step successors (value 0); the new size.

    Membership is tested here, before :func:`admit` is called: a call passes the
    workspace tuple, and numba reference-counts every array in it per call.
    """
    nxt = model.next_state
    loc = arrays.loc
    for r in range(m):
        s = path[r]
        if loc[s] < 0:
            n = admit(s, n, arrays, OUTSIDE_VALUE)
        for k in range(nxt.shape[1]):
            if loc[nxt[s, k]] < 0:
                n = admit(nxt[s, k], n, arrays, OUTSIDE_VALUE)
    return n


@numba.njit(cache=True)
def trial_backups(model, arrays, n_old, n, path, m, passes, stay_put):
    """Barto's per-trial backups: the new slots ``n_old..n-1``, then the trial's states from its end
    back to its start, ``passes`` times (values flow back from where the trial stopped); the count."""
    loc, states, values, reward = arrays.loc, arrays.states, arrays.values, arrays.reward
    count = 0
    for _ in range(passes):
        for i in range(n - 1, n_old - 1, -1):
            values[i] = backup_slot(model, loc, states, values, reward, i, stay_put)
        for r in range(m - 1, -1, -1):
            i = loc[path[r]]
            values[i] = backup_slot(model, loc, states, values, reward, i, stay_put)
        count += (n - n_old) + m
    return count


@numba.njit(cache=True)
def query_q(model, arrays, query, stay_put):
    """(len(query), A) Q-values at the query states from the current values."""
    nxt = model.next_state
    k_count = nxt.shape[1]
    loc, values = arrays.loc, arrays.values
    qv = np.empty((query.shape[0], k_count))
    xs = np.empty(k_count)
    for r in range(query.shape[0]):
        s = query[r]
        here = loc[s]
        for k in range(k_count):
            xs[k] = successor_value(loc, values, nxt[s, k], here, stay_put)
        q_from_successors(arrays.reward[s], xs, model, qv[r])
    return qv


@numba.njit(cache=True)
def reward_targets(model, arrays, rs):
    """Positive-reward states of the loaded reward (they order the sweeps)."""
    pos, w = positive_states(arrays, rs)
    return make_targets(pos, w, 0.0, model.width, model.next_state.shape[0] // model.width)


@numba.njit(cache=True)
def release_growth(arrays, n0, n, rs):
    """Forget slots ``n0..n-1`` (the run's growth) and unload the reward; the seed set stays."""
    for i in range(n0, n):
        arrays.loc[arrays.states[i]] = -1
    for j in range(rs.shape[0]):
        arrays.reward[rs[j]] = 0.0


@numba.njit(cache=True)
def _record(sizes, rounds, n):
    """``sizes`` with ``sizes[rounds] = n`` (doubled when full)."""
    if rounds == sizes.shape[0]:
        bigger = np.empty(2 * rounds, dtype=np.int64)
        bigger[:rounds] = sizes
        sizes = bigger
    sizes[rounds] = n
    return sizes


@numba.njit(cache=True)
def run(model, arrays, n0, rs, rv, starts, query, rng, limits):
    """One reward from the seed set: seed solve, trials and growth until a trial adds nothing,
    the final solve; Q at ``query``. Leaves the seed set in place (values undefined)."""
    load_rewards(arrays, rs, rv)
    targets = reward_targets(model, arrays, rs)
    for i in range(n0):
        arrays.values[i] = OUTSIDE_VALUE
    sweeps = solve(model, arrays, n0, targets, limits.tol, limits.stay_put, limits.streamlined)
    return grow(model, arrays, n0, rs, starts, query, rng, limits, targets, sweeps)


@numba.njit(cache=True)
def run_seeded(model, arrays, n0, rs, rv, starts, query, rng, limits, seed_values, seed_sweeps):
    """:func:`run` from seed-set values solved already (``seed_values``, ``(n0,)``, e.g. one column
    of :func:`batched_seed_solve`): trials, growth and the final solve."""
    load_rewards(arrays, rs, rv)
    targets = reward_targets(model, arrays, rs)
    for i in range(n0):
        arrays.values[i] = seed_values[i]
    return grow(model, arrays, n0, rs, starts, query, rng, limits, targets, seed_sweeps)


@numba.njit(cache=True)
def grow(model, arrays, n0, rs, starts, query, rng, limits, targets, sweeps):
    """Steps 3-5 of a run whose seed set is solved (``sweeps`` so far): trials and their updates
    until a trial adds nothing, the final solve, Q at ``query``; gives the growth back."""
    n = n0
    sizes = np.empty(16, dtype=np.int64)
    path = np.empty(limits.max_sim_steps + 1, dtype=np.int64)
    rounds = 0
    backups = 0
    solved = True  # the values are within tol of the current set's fixed point
    converged = False
    while rounds < limits.max_rounds:
        sizes = _record(sizes, rounds, n)
        rounds += 1
        start = starts[rng.integers(0, starts.shape[0])]
        m = simulate(model, arrays, start, rng, limits.max_sim_steps, path, limits.stay_put)
        n_old = n
        n = admit_path(model, arrays, n, path, m)
        if n == n_old:
            converged = True
            break
        if limits.full_solve:
            sweeps += solve(model, arrays, n, targets, limits.tol, limits.stay_put, limits.streamlined)
        else:
            backups += trial_backups(model, arrays, n_old, n, path, m, limits.passes, limits.stay_put)
            solved = False
    if not solved:  # Barto's updates: one solve of the final set to tol
        sweeps += solve(model, arrays, n, targets, limits.tol, limits.stay_put, limits.streamlined)
    qv = query_q(model, arrays, query, limits.stay_put)
    out = RunOutput(
        arrays.states[:n].copy(),
        arrays.values[:n].copy(),
        qv,
        sizes[:rounds].copy(),
        rounds,
        sweeps,
        converged,
        backups,
    )
    release_growth(arrays, n0, n, rs)
    return out


@numba.njit(cache=True)
def seed_problem(model, arrays, n0, stay_put):
    """The seed set's successor slots (:func:`local_problem`) and each slot's self-transitions."""
    succ, _, _ = local_problem(model, arrays, n0, stay_put)
    n_self = np.zeros(n0, dtype=np.int64)
    for i in range(n0):
        for k in range(succ.shape[1]):
            if succ[i, k] == i:
                n_self[i] += 1
    return succ, n_self


@numba.njit(cache=True)
def batched_seed_solve(model, arrays, n0, succ, n_self, goals, rv, tol, values):
    """Solve the seed set for several subgoal rewards at once: ``values`` ``(n0, B)`` (in/out, start
    values), column ``c`` for reward ``rv[c]`` at state ``goals[c]`` (in the seed set); the sweeps
    each column took to meet its stopping rule.

    The same sweeps as :func:`streamlined_gauss_seidel` for each column (Gauss-Seidel,
    self-transitions in closed form with the denominators inverted once, Lyusternik's extrapolation of the slow mode, :func:`accelerated_gauss_seidel`'s rules
    column by column), in one shared order: king-move distance to the nearest of the ``B`` goals
    (a block of candidates next to each other on the demonstration, so that order is close to
    each one's own). The successor loop is shared and the inner loop runs over the columns. A
    column stops extrapolating once its plain sweep moves no value by more than
    ``tol (1 - gamma) / gamma``; it is swept on (a contraction: it stays within ``tol`` of its
    fixed point) until every column has met the rule.
    """
    gamma = model.gamma
    a_coef = model.p - model.q
    gq = gamma * model.q
    ga = gamma * a_coef
    threshold = tol * (1.0 - gamma) / gamma
    inv_stay, inv_move = inverse_denominators(n_self, gamma, a_coef, model.q)
    b = goals.shape[0]
    k_count = succ.shape[1]
    targets = make_targets(goals, np.ones(b), 0.0, model.width, model.next_state.shape[0] // model.width)
    order = distance_order(arrays, n0, targets, model.width)
    goal_slot = np.empty(b, dtype=np.int64)
    for c in range(b):
        goal_slot[c] = arrays.loc[goals[c]]
    delta = np.empty((n0, b))
    diff = np.empty(b)
    lo = np.empty(b)
    hi = np.empty(b)
    s_o = np.empty(b)
    m_o = np.empty(b)
    active = np.ones(b, dtype=np.bool_)
    sweeps = np.zeros(b, dtype=np.int64)
    prev_m = np.zeros(b)
    prev_r = np.full(b, -1.0)
    streak = np.zeros(b, dtype=np.int64)
    last_extrapolated = np.full(b, np.inf)
    remaining = b
    while remaining > 0:
        diff[:] = 0.0
        lo[:] = np.inf
        hi[:] = -np.inf
        for idx in range(n0):
            i = order[idx]
            s_o[:] = 0.0
            m_o[:] = -np.inf
            for k in range(k_count):
                j = succ[i, k]
                if j == i:
                    continue
                if j >= 0:
                    for c in range(b):
                        x = values[j, c]
                        s_o[c] += x
                        m_o[c] = max(m_o[c], x)
                else:  # zero-outside: an outside successor is worth OUTSIDE_VALUE
                    for c in range(b):
                        s_o[c] += OUTSIDE_VALUE
                        m_o[c] = max(m_o[c], OUTSIDE_VALUE)
            i_stay = inv_stay[i]
            i_move = inv_move[i]
            for c in range(b):
                r_ic = rv[c] if goal_slot[c] == i else 0.0
                nv = (r_ic + gq * s_o[c]) * i_stay
                if m_o[c] != -np.inf:
                    nv = max(nv, (r_ic + ga * m_o[c] + gq * s_o[c]) * i_move)
                d = nv - values[i, c]
                delta[i, c] = d
                diff[c] = max(diff[c], abs(d))
                lo[c] = min(lo[c], d)
                hi[c] = max(hi[c], d)
                values[i, c] = nv
        for c in range(b):
            if not active[c]:
                continue
            sweeps[c] += 1
            if diff[c] < threshold:
                active[c] = False
                remaining -= 1
                continue
            m = hi[c] if lo[c] >= 0.0 else (lo[c] if hi[c] <= 0.0 else 0.0)
            r = m / prev_m[c] if prev_m[c] != 0.0 else -1.0
            stable = 0.0 < r < 1.0 and abs(r - prev_r[c]) < EXTRAPOLATE_STABLE * (1.0 - r)
            streak[c] = streak[c] + 1 if stable else 0
            if streak[c] >= 2 and diff[c] < EXTRAPOLATE_PROGRESS * last_extrapolated[c]:
                f = r / (1.0 - r)
                for i in range(n0):
                    values[i, c] += delta[i, c] * f
                streak[c] = 0
                m = 0.0
                last_extrapolated[c] = diff[c]
            prev_m[c] = m
            prev_r[c] = r
    return sweeps


@numba.njit(cache=True)
def solve_given(model, arrays, rs, rv, states, tol, stay_put):
    """Values of the solve step on exactly ``states`` (sorted, unique), in that order."""
    load_rewards(arrays, rs, rv)
    targets = reward_targets(model, arrays, rs)
    n = 0
    for j in range(states.shape[0]):
        n = admit(states[j], n, arrays, OUTSIDE_VALUE)
    solve(model, arrays, n, targets, tol, stay_put)
    vals = arrays.values[:n].copy()
    release_growth(arrays, 0, n, rs)
    return vals
