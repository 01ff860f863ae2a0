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
def solve(model, arrays, n, targets, tol, stay_put):
    """Value iteration on the first ``n`` slots to ``tol`` under the boundary rule; the sweeps."""
    succ, outv, rew = local_problem(model, arrays, n, stay_put)
    order = distance_order(arrays, n, targets, model.width)
    return accelerated_gauss_seidel(order, succ, outv, arrays.values, rew, model, tol, arrays.delta)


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
    n = n0
    sweeps = solve(model, arrays, n, targets, limits.tol, limits.stay_put)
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
            sweeps += solve(model, arrays, n, targets, limits.tol, limits.stay_put)
        else:
            backups += trial_backups(model, arrays, n_old, n, path, m, limits.passes, limits.stay_put)
            solved = False
    if not solved:  # Barto's updates: one solve of the final set to tol
        sweeps += solve(model, arrays, n, targets, limits.tol, limits.stay_put)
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
