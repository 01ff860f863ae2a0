"""Compiled (numba) moves of the BNIRL Gibbs sampler on its state arrays (see :mod:`bnirl.sampler`).

State of a chain, all plain arrays so the kernels stay in nopython mode:

* ``z[N]``: partition slot of each observation (-1 before it is first seated);
* ``counts[cap]``, ``sg[cap]``, ``sums[cap, G]``: per slot, number of members,
  subgoal (candidate index) and the sum of the members' log-likelihood rows;
* ``act[cap]``: the active slots in ``act[:meta[0]]``; ``free[cap]``: a stack
  of unused slots in ``free[:meta[1]]``.

The capacity ``cap`` doubles when a new partition finds no free slot
(:func:`take_slot`), so functions that may open a partition return the arrays.
The sum of an emptied slot is stale until the slot is reused (it is then
overwritten), which saves the row update when an observation leaves a
partition it was alone in.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def add_rows(sums: np.ndarray, labels: np.ndarray, L: np.ndarray) -> None:
    """``sums[labels[i]] += L[i]`` for every row in order: ``np.add.at(sums, labels, L)``, the same additions in
    the same order (so the same bits), without its per-element dispatch."""
    n, g = L.shape
    for i in range(n):
        row = labels[i]
        for k in range(g):
            sums[row, k] += L[i, k]


@numba.njit(cache=True)
def categorical_log(row: np.ndarray, lp: np.ndarray, u: float, scratch: np.ndarray) -> int:
    """Index drawn from unnormalised log weights ``row + lp`` with the uniform ``u``."""
    g = row.shape[0]
    m = -np.inf
    for k in range(g):
        v = row[k] + lp[k]
        scratch[k] = v
        if v > m:
            m = v
    total = 0.0
    for k in range(g):
        w = math.exp(scratch[k] - m)
        scratch[k] = w
        total += w
    target = u * total
    acc = 0.0
    for k in range(g):
        acc += scratch[k]
        if acc >= target:
            return k
    return g - 1


@numba.njit(cache=True)
def grow(counts, sg, sums, act, free, meta):
    """Double the partition capacity; the new slots go on the free stack."""
    cap = counts.shape[0]
    new_cap = 2 * cap
    counts2 = np.zeros(new_cap, dtype=np.int64)
    sg2 = np.zeros(new_cap, dtype=np.int64)
    sums2 = np.zeros((new_cap, sums.shape[1]), dtype=np.float64)
    act2 = np.zeros(new_cap, dtype=np.int64)
    free2 = np.zeros(new_cap, dtype=np.int64)
    counts2[:cap] = counts
    sg2[:cap] = sg
    sums2[:cap] = sums
    act2[:cap] = act
    n_free = meta[1]
    free2[:n_free] = free[:n_free]
    for s in range(new_cap - 1, cap - 1, -1):
        free2[n_free] = s
        n_free += 1
    meta[1] = n_free
    return counts2, sg2, sums2, act2, free2


@numba.njit(cache=True)
def take_slot(counts, sg, sums, act, free, meta):
    """Activate a free slot (growing the capacity if none is left); returns it with the arrays."""
    if meta[1] == 0:
        counts, sg, sums, act, free = grow(counts, sg, sums, act, free, meta)
    meta[1] -= 1
    slot = free[meta[1]]
    act[meta[0]] = slot
    meta[0] += 1
    return slot, counts, sg, sums, act, free


@numba.njit(cache=True)
def release_slot(k: int, act: np.ndarray, free: np.ndarray, meta: np.ndarray) -> None:
    """Deactivate slot ``k`` (swap-remove from the active list, push on the free stack)."""
    n_act = meta[0]
    for r in range(n_act):
        if act[r] == k:
            act[r] = act[n_act - 1]
            break
    meta[0] = n_act - 1
    free[meta[1]] = k
    meta[1] += 1


@numba.njit(cache=True)
def choose_partition(i: int, E, marg_new, counts, sg, act, n_act: int, u: float) -> int:
    """Position in ``act`` drawn with weight ``n_{-i,j} E[i, g_j]``, or ``n_act`` for a new partition."""
    total = 0.0
    for r in range(n_act):
        j = act[r]
        total += counts[j] * E[i, sg[j]]
    total += marg_new[i]
    target = u * total
    acc = 0.0
    for r in range(n_act):
        j = act[r]
        acc += counts[j] * E[i, sg[j]]
        if acc >= target:
            return r
    return n_act


@numba.njit(cache=True)
def move_row(sums, src: int, dst: int, row: np.ndarray, src_alive: bool) -> None:
    """Add ``row`` to slot ``dst``'s sum and, if ``src`` still has members, subtract it from ``src``'s."""
    for c in range(row.shape[0]):
        sums[dst, c] += row[c]
    if src_alive:
        for c in range(row.shape[0]):
            sums[src, c] -= row[c]


@numba.njit(cache=True)
def reassign(i, L, E, lp, marg_new, z, counts, sg, sums, act, free, meta, u_seat, u_goal, scratch):
    """Gibbs step for ``z_i``: existing partitions and one new one (its subgoal integrated out)."""
    k = z[i]
    if k >= 0:
        counts[k] -= 1
        if counts[k] == 0:
            release_slot(k, act, free, meta)
    r = choose_partition(i, E, marg_new, counts, sg, act, meta[0], u_seat)
    if r == meta[0]:
        slot, counts, sg, sums, act, free = take_slot(counts, sg, sums, act, free, meta)
        sg[slot] = categorical_log(L[i], lp, u_goal, scratch)
        counts[slot] = 1
        sums[slot, :] = L[i]
        if k >= 0 and k != slot and counts[k] > 0:
            for c in range(L.shape[1]):
                sums[k, c] -= L[i, c]
    else:
        slot = act[r]
        counts[slot] += 1
        if slot != k:
            move_row(sums, k, slot, L[i], k >= 0 and counts[k] > 0)
    z[i] = slot
    return counts, sg, sums, act, free


@numba.njit(cache=True)
def resample_subgoals(lp, sg, sums, act, n_act: int, u: np.ndarray, scratch: np.ndarray) -> None:
    """Draw every active partition's subgoal from prior x product of its members' likelihoods."""
    for r in range(n_act):
        j = act[r]
        sg[j] = categorical_log(sums[j], lp, u[r], scratch)


@numba.njit(cache=True)
def log_joint_state(const: float, log_eta: float, lp, counts, sg, sums, act, n_act: int) -> float:
    """``log P(z, g, O)`` of the current state (``const`` = lgamma(eta) - lgamma(eta + N))."""
    total = const + n_act * log_eta
    for r in range(n_act):
        j = act[r]
        total += math.lgamma(counts[j]) + lp[sg[j]] + sums[j, sg[j]]
    return total


@numba.njit(cache=True)
def record_sweep(s, total, z, sg, n_act, trace_lp, trace_k, best, best_z, best_sg_of_obs, record, rec_z, rec_g):
    """Trace entry of sweep ``s``; keep the state if it is the best so far; optionally store it."""
    n = z.shape[0]
    trace_lp[s] = total
    trace_k[s] = n_act
    if total > best[0]:
        best[0] = total
        best[1] = s
        for i in range(n):
            best_z[i] = z[i]
            best_sg_of_obs[i] = sg[z[i]]
    if record:
        for i in range(n):
            rec_z[s, i] = z[i]
            rec_g[s, i] = sg[z[i]]


@numba.njit(cache=True)
def _best_seat(i, L, lp, log_eta, counts, sg, act, n_act):
    """Most probable seat for ``i``: (position in ``act`` or ``n_act`` for new, subgoal of a new partition)."""
    best_r, best_v = n_act, -np.inf
    for r in range(n_act):
        j = act[r]
        v = math.log(counts[j]) + L[i, sg[j]]
        if v > best_v:
            best_r, best_v = r, v
    g_new, v_new = 0, -np.inf
    for c in range(L.shape[1]):
        v = lp[c] + L[i, c]
        if v > v_new:
            g_new, v_new = c, v
    if log_eta + v_new > best_v:
        return n_act, g_new
    return best_r, g_new


@numba.njit(cache=True)
def icm_sweep(L, lp, log_eta, z, counts, sg, sums, act, free, meta):
    """One sweep of iterated conditional modes: each ``z_i`` to its most probable seat, then each subgoal
    to its most probable candidate. Never lowers the joint. Returns (moves, arrays)."""
    moves = 0
    for i in range(z.shape[0]):
        k = z[i]
        counts[k] -= 1
        alive = counts[k] > 0
        if not alive:
            release_slot(k, act, free, meta)
        r, g_new = _best_seat(i, L, lp, log_eta, counts, sg, act, meta[0])
        if r == meta[0]:
            slot, counts, sg, sums, act, free = take_slot(counts, sg, sums, act, free, meta)
            sg[slot] = g_new
            counts[slot] = 1
            sums[slot, :] = L[i]
            if alive:
                for c in range(L.shape[1]):
                    sums[k, c] -= L[i, c]
                moves += 1
        else:
            slot = act[r]
            counts[slot] += 1
            if slot != k:
                move_row(sums, k, slot, L[i], alive)
                moves += 1
        z[i] = slot
    for r in range(meta[0]):
        j = act[r]
        best_c, best_v = 0, -np.inf
        for c in range(L.shape[1]):
            v = lp[c] + sums[j, c]
            if v > best_v:
                best_c, best_v = c, v
        sg[j] = best_c
    return moves, counts, sg, sums, act, free
