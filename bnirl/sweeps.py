"""A block of sweeps of the BNIRL chain, compiled (numba): Gibbs seating, split-merge, subgoals, trace.

One sweep (:func:`run_block` runs several):

1. every ``z_i`` is resampled by :func:`bnirl.gibbs_kernels.reassign`;
2. ``n_moves`` split-merge proposals (:mod:`bnirl.split_merge`), alternately
   with a uniform and a targeted pair of observations, then ``partition_moves``
   proposals targeted at partitions with near keys;
3. every partition's subgoal is resampled;
4. the joint log posterior is traced and the best state kept.

:func:`polish` then climbs from the best state to the nearest local maximum of
the joint (iterated conditional modes), if asked.

Arguments are grouped in tuples (data, chain state, trace, split-merge
settings) to keep the signature readable; the chain state comes back because
growing the partition capacity reallocates its arrays.
"""

from __future__ import annotations

import numba
import numpy as np

from bnirl.gibbs_kernels import grow, icm_sweep, log_joint_state, reassign, record_sweep, resample_subgoals
from bnirl.split_merge import SKIPPED, partition_move, propose_pair, split_merge_move


@numba.njit(cache=True)
def _split_merge_moves(data, state, sm, stats, scratch):
    """``sm[0]`` proposals; ``stats`` counts (proposed, splits accepted, merges accepted)."""
    L, E, lp, marg_new, rowmax, log_eta, const = data
    z, counts, sg, sums, act, free, meta = state
    n_moves, best_start, best_obs, neighbour_nats, work, partition_moves, near = sm
    n = z.shape[0]
    if n < 2:
        return state
    for mv in range(n_moves + partition_moves):
        i, j = 0, 0
        if mv < n_moves:
            i, j = propose_pair(n, L, rowmax, mv % 2 == 1, best_start, best_obs, neighbour_nats)
            if i < 0:
                continue
        if meta[1] == 0:
            counts, sg, sums, act, free = grow(counts, sg, sums, act, free, meta)
        if mv < n_moves:
            res = split_merge_move(i, j, L, E, rowmax, lp, log_eta, z, counts, sg, sums, act, free, meta, work, scratch)
        else:
            res = partition_move(L, E, rowmax, lp, log_eta, near, z, counts, sg, sums, act, free, meta, work, scratch)
        if res != SKIPPED:
            stats[0] += 1
            if res > 0:
                stats[res] += 1
    return z, counts, sg, sums, act, free, meta


@numba.njit(cache=True, nogil=True)
def run_block(data, state, u, sweep0, trace, sm, stats):
    """Sweeps ``sweep0 .. sweep0 + u.shape[0] - 1`` (``u[b]``: the uniforms of sweep ``b``)."""
    L, E, lp, marg_new, rowmax, log_eta, const = data
    trace_lp, trace_k, best, best_z, best_sg_of_obs, record, rec_z, rec_g = trace
    n, g = L.shape
    scratch = np.empty(g)
    for b in range(u.shape[0]):
        z, counts, sg, sums, act, free, meta = state
        for i in range(n):
            counts, sg, sums, act, free = reassign(
                i, L, E, lp, marg_new, z, counts, sg, sums, act, free, meta, u[b, 0, i], u[b, 1, i], scratch
            )
        state = (z, counts, sg, sums, act, free, meta)
        if sm[0] + sm[5] > 0:
            state = _split_merge_moves(data, state, sm, stats, scratch)
        z, counts, sg, sums, act, free, meta = state
        resample_subgoals(lp, sg, sums, act, meta[0], u[b, 2], scratch)
        total = log_joint_state(const, log_eta, lp, counts, sg, sums, act, meta[0])
        record_sweep(
            sweep0 + b, total, z, sg, meta[0], trace_lp, trace_k, best, best_z, best_sg_of_obs, record, rec_z, rec_g
        )
    return state


@numba.njit(cache=True, nogil=True)
def polish(data, state, max_sweeps):
    """Iterated conditional modes from ``state`` until nothing moves (at most ``max_sweeps``): the nearest
    local maximum of the joint. Returns (state, log joint, sweeps run)."""
    L, E, lp, marg_new, rowmax, log_eta, const = data
    z, counts, sg, sums, act, free, meta = state
    done = 0
    while done < max_sweeps:
        moves, counts, sg, sums, act, free = icm_sweep(L, lp, log_eta, z, counts, sg, sums, act, free, meta)
        done += 1
        if moves == 0:
            break
    total = log_joint_state(const, log_eta, lp, counts, sg, sums, act, meta[0])
    return (z, counts, sg, sums, act, free, meta), total, done
