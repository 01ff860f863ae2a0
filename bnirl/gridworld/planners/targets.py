"""Spatial index of reward states on a grid: nearest target and best far-field estimate, fast.

A linear reward over many indicator features (Abbeel's baseline) has hundreds
of positive-reward states; the value of a state outside RTDP's sample set is
the best of their far-field estimates, and simulations break ties toward the
nearest one. Scanning every target per query would dominate the run time, so
targets are bucketed in ``BUCKET x BUCKET`` blocks and searched ring by ring
around the query's block, stopping as soon as no farther ring can do better.
All functions are numba kernels over plain arrays (usable inside other kernels).
"""

from __future__ import annotations

import numba
import numpy as np

from bnirl.gridworld.planners.farfield import estimate_offset

BUCKET = 16
"""Side of a bucket in cells."""
BRUTE_MAX = 32
"""Up to this many targets a plain scan is faster than the index."""


@numba.njit(cache=True)
def build_index(pos, width, height):
    """Bucket CSR of target states: ``(ptr, order, n_bx, n_by)``."""
    n_bx = (width + BUCKET - 1) // BUCKET
    n_by = (height + BUCKET - 1) // BUCKET
    counts = np.zeros(n_bx * n_by + 1, dtype=np.int64)
    bucket = np.empty(pos.shape[0], dtype=np.int64)
    for j in range(pos.shape[0]):
        b = (pos[j] // width // BUCKET) * n_bx + (pos[j] % width) // BUCKET
        bucket[j] = b
        counts[b + 1] += 1
    ptr = np.cumsum(counts)
    fill = ptr[:-1].copy()
    order = np.empty(pos.shape[0], dtype=np.int64)
    for j in range(pos.shape[0]):
        order[fill[bucket[j]]] = j
        fill[bucket[j]] += 1
    return ptr, order, n_bx, n_by


@numba.njit(cache=True)
def _ring_min_distance(r):
    """Smallest king-move distance from a cell to any cell of a bucket ``r`` rings away."""
    return 0 if r == 0 else (r - 1) * BUCKET + 1


@numba.njit(cache=True)
def nearest(t, pos, width, ptr, order, n_bx, n_by):
    """``(chebyshev, squared euclidean)`` of the target nearest ``t`` (king moves, then Euclid)."""
    tx = t % width
    ty = t // width
    bx = tx // BUCKET
    by = ty // BUCKET
    best_c = 1 << 40
    best_e = 1 << 40
    r_max = max(n_bx, n_by)
    for r in range(r_max + 1):
        if _ring_min_distance(r) > best_c:
            break
        for cy in range(by - r, by + r + 1):
            if cy < 0 or cy >= n_by:
                continue
            step = 1 if (cy == by - r or cy == by + r) else 2 * r
            cx = bx - r
            while cx <= bx + r:
                if 0 <= cx < n_bx:
                    b = cy * n_bx + cx
                    for q in range(ptr[b], ptr[b + 1]):
                        g = pos[order[q]]
                        dx = abs(tx - g % width)
                        dy = abs(ty - g // width)
                        c = max(dx, dy)
                        e = dx * dx + dy * dy
                        if c < best_c or (c == best_c and e < best_e):
                            best_c = c
                            best_e = e
                cx += step
    return best_c, best_e


@numba.njit(cache=True)
def best_estimate(t, pos, posw, w_max, width, ptr, order, n_bx, n_by, table, window, pref):
    """``max_j posw[j] * estimate(t - pos[j])`` (values of :mod:`bnirl.gridworld.planners.farfield`).

    ``w_max`` must bound ``posw[j] * estimate(a, b) / estimate(a, 0)`` (the largest weight
    times :attr:`FarField.axis_excess`) for the ring pruning to be exact. Returns
    ``(value, j)``, ``j = -1`` when no target contributes.
    """
    tx = t % width
    ty = t // width
    bx = tx // BUCKET
    by = ty // BUCKET
    best = 0.0
    arg = -1
    r_max = max(n_bx, n_by)
    for r in range(r_max + 1):
        d = _ring_min_distance(r)
        # the open-grid estimate is largest on an axis for a given king-move distance
        if w_max * estimate_offset(d, 0, table, window, pref) <= best:
            break
        for cy in range(by - r, by + r + 1):
            if cy < 0 or cy >= n_by:
                continue
            step = 1 if (cy == by - r or cy == by + r) else 2 * r
            cx = bx - r
            while cx <= bx + r:
                if 0 <= cx < n_bx:
                    b = cy * n_bx + cx
                    for q in range(ptr[b], ptr[b + 1]):
                        j = order[q]
                        g = pos[j]
                        v = posw[j] * estimate_offset(tx - g % width, ty - g // width, table, window, pref)
                        if v > best:
                            best = v
                            arg = j
                cx += step
    return best, arg


@numba.njit(cache=True, inline="always")
def brute_nearest(t, pos, width):
    """Reference for :func:`nearest` (scan every target)."""
    best_c = 1 << 40
    best_e = 1 << 40
    for j in range(pos.shape[0]):
        dx = abs(t % width - pos[j] % width)
        dy = abs(t // width - pos[j] // width)
        c = max(dx, dy)
        e = dx * dx + dy * dy
        if c < best_c or (c == best_c and e < best_e):
            best_c = c
            best_e = e
    return best_c, best_e


@numba.njit(cache=True, inline="always")
def brute_best_estimate(t, pos, posw, width, table, window, pref):
    """Reference for :func:`best_estimate` (scan every target); ``(value, j)``."""
    best = 0.0
    arg = -1
    for j in range(pos.shape[0]):
        g = pos[j]
        v = posw[j] * estimate_offset(t % width - g % width, t // width - g // width, table, window, pref)
        if v > best:
            best = v
            arg = j
    return best, arg
