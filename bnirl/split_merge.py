"""Split-merge moves for the BNIRL sampler: sequentially allocated merge-split (Dahl 2003).

Single-site Gibbs moves cannot merge two large partitions that explain the
same subgoal: every observation that moves alone pays for leaving a partition
that fits it as well as the other. A split-merge move (Jain & Neal 2004; here
the sequentially allocated variant of Dahl 2003, "An improved merge-split
sampler for conjugate Dirichlet process mixture models", and Dahl & Newcomb
2022) changes a whole partition at once and is a Metropolis-Hastings step on
the exact posterior:

1. choose two observations ``i != j`` by a rule that depends on the data only,
   never on the current partition (so the same pair proposes the reverse move);
   the rules: uniformly, or ``j`` among the observations whose own best
   candidate explains ``i`` within ``neighbour_nats`` of ``i``'s best;
2. if ``i`` and ``j`` share a partition, propose to split it: seat ``i`` and
   ``j`` apart and allocate the other members one by one, in random order,
   each to a side with probability ``n_side x P(O_k | side)`` (the
   predictive of the side's members, subgoal integrated out over the finite
   candidate set); if they do not, propose to merge their partitions, and
   compute the probability that the same allocation would have produced the
   current split;
3. accept with the usual ratio of collapsed posteriors (CRP x marginal
   likelihoods) and proposal probabilities; then draw the subgoal of each
   changed partition from its exact conditional. Proposing (z', g') with g'
   from its conditional makes the joint (z, g) acceptance ratio equal to the
   collapsed one, so the chain keeps the joint posterior of
   :func:`bnirl.sampler.log_joint` invariant (tested against enumeration).

Costs: a merge whose ratio cannot reach the uniform even with the best
possible proposal probability (1) is rejected after ``O(G)`` work; otherwise a
move costs ``O(|S| G)`` for the ``|S|`` observations of the two partitions.
Each side's predictive uses only the candidates within ``SUPPORT_NATS`` of its
best (the others weigh less than ``e^-40`` each), with an exact sum over all
candidates whenever the neglected ones could matter to more than ``e^-15`` of
the result (an observation none of the supported candidates explains).

Randomness: numba's generator, seeded by the caller from its
``numpy.random.Generator`` (so runs stay reproducible).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from bnirl.gibbs_kernels import categorical_log, release_slot

SUPPORT_NATS = 40.0
"""Candidates within this many nats of a side's best make up its support."""
EXACT_MARGIN_NATS = 15.0
"""The support's sum must exceed the neglected candidates' bound by this much, else the sum is exact."""
SKIPPED, REJECTED, SPLIT, MERGED = -1, 0, 1, 2


@numba.njit(cache=True, nogil=True)
def seed(value: int) -> None:
    """Seed numba's generator (used by the split-merge moves) for this thread."""
    np.random.seed(value)


@numba.njit(cache=True)
def log_marginal(row: np.ndarray, lp: np.ndarray) -> float:
    """``log sum_g P(g) exp(row[g])``: a partition's likelihood with its subgoal integrated out."""
    m = -np.inf
    for g in range(row.shape[0]):
        v = row[g] + lp[g]
        if v > m:
            m = v
    total = 0.0
    for g in range(row.shape[0]):
        total += math.exp(row[g] + lp[g] - m)
    return m + math.log(total)


@numba.njit(cache=True)
def _refresh_side(h, lp, hs, hm, supp, ns, w, logz) -> None:
    """Recompute side ``h``'s best log weight, support and normalised weights from its sum ``hs[h]``."""
    g_n = lp.shape[0]
    m = -np.inf
    for g in range(g_n):
        v = hs[h, g] + lp[g]
        if v > m:
            m = v
    hm[h] = m
    count = 0
    total = 0.0
    for g in range(g_n):
        d = hs[h, g] + lp[g] - m
        if d > -SUPPORT_NATS:
            e = math.exp(d)
            w[h, g] = e
            total += e
            supp[h, count] = g
            count += 1
    ns[h] = count
    logz[h] = math.log(total)


@numba.njit(cache=True)
def _log_predictive(k, h, L, E, rowmax, lp, hs, hm, supp, ns, w, logz) -> float:
    """``log P(O_k | side h) - rowmax[k]``, the side's subgoal integrated out."""
    a = 0.0
    for t in range(ns[h]):
        g = supp[h, t]
        a += w[h, g] * E[k, g]
    g_n = lp.shape[0]
    if a > g_n * math.exp(EXACT_MARGIN_NATS - SUPPORT_NATS):
        return math.log(a) - logz[h]
    # no supported candidate explains O_k: the neglected ones might; sum over all of them exactly
    m = -np.inf
    for g in range(g_n):
        v = hs[h, g] + lp[g] - hm[h] + L[k, g] - rowmax[k]
        if v > m:
            m = v
    total = 0.0
    for g in range(g_n):
        total += math.exp(hs[h, g] + lp[g] - hm[h] + L[k, g] - rowmax[k] - m)
    return m + math.log(total) - logz[h]


@numba.njit(cache=True)
def _allocate(members, m, forced, side, L, E, rowmax, lp, hs, hm, supp, ns, w, logz, hn) -> float:
    """Seat ``members[:m]`` one by one on side 0 or 1; returns the log probability of the allocation.

    With ``forced`` the sides are given in ``side`` (the current split) and only their probability is
    computed; otherwise each is drawn and written to ``side``.
    """
    log_q = 0.0
    for t in range(m):
        k = members[t]
        l0 = math.log(hn[0]) + _log_predictive(k, 0, L, E, rowmax, lp, hs, hm, supp, ns, w, logz)
        l1 = math.log(hn[1]) + _log_predictive(k, 1, L, E, rowmax, lp, hs, hm, supp, ns, w, logz)
        top = max(l0, l1)
        log_norm = top + math.log(math.exp(l0 - top) + math.exp(l1 - top))
        if not forced:
            side[t] = 0 if np.random.random() < math.exp(l0 - log_norm) else 1
        h = side[t]
        log_q += (l0 if h == 0 else l1) - log_norm
        for g in range(lp.shape[0]):
            hs[h, g] += L[k, g]
        hn[h] += 1
        _refresh_side(h, lp, hs, hm, supp, ns, w, logz)
    return log_q


@numba.njit(cache=True)
def _collect(i, j, z, members, side) -> int:
    """Members of ``i``'s and ``j``'s partitions other than ``i`` and ``j``, in random order; their sides."""
    ci, cj = z[i], z[j]
    m = 0
    for k in range(z.shape[0]):
        if k != i and k != j and (z[k] == ci or z[k] == cj):
            members[m] = k
            m += 1
    for t in range(m - 1, 0, -1):  # Fisher-Yates
        r = np.random.randint(0, t + 1)
        members[t], members[r] = members[r], members[t]
    for t in range(m):
        side[t] = 0 if z[members[t]] == ci else 1
    return m


@numba.njit(cache=True)
def propose_pair(n, L, rowmax, targeted, best_start, best_obs, neighbour_nats):
    """Two observations chosen from the data alone; ``(-1, -1)`` when the targeted rule finds none.

    Targeted: ``i`` uniform, ``j`` uniform among the observations whose best candidate ``g`` has
    ``L[i, g] >= max_g L[i] - neighbour_nats`` (``best_obs[best_start[g]:best_start[g + 1]]``).
    """
    i = np.random.randint(0, n)
    if not targeted:
        j = np.random.randint(0, n - 1)
        return i, (j + 1 if j >= i else j)
    total = 0
    for g in range(L.shape[1]):
        if L[i, g] >= rowmax[i] - neighbour_nats:
            total += best_start[g + 1] - best_start[g]
    pick = np.random.randint(0, total)  # i itself is counted (its own best candidate qualifies)
    for g in range(L.shape[1]):
        if L[i, g] >= rowmax[i] - neighbour_nats:
            size = best_start[g + 1] - best_start[g]
            if pick < size:
                j = best_obs[best_start[g] + pick]
                return (i, j) if j != i else (-1, -1)
            pick -= size
    return -1, -1


@numba.njit(cache=True)
def _start_sides(i, j, L, lp, hs, hm, supp, ns, w, logz, hn) -> None:
    hs[0, :] = L[i]
    hs[1, :] = L[j]
    hn[0] = 1
    hn[1] = 1
    _refresh_side(0, lp, hs, hm, supp, ns, w, logz)
    _refresh_side(1, lp, hs, hm, supp, ns, w, logz)


@numba.njit(cache=True)
def split_merge_move(i, j, L, E, rowmax, lp, log_eta, z, counts, sg, sums, act, free, meta, work, scratch):
    """One merge-split proposal for a pair ``(i, j)`` chosen from the data alone; returns SPLIT, MERGED
    or REJECTED. ``work`` = (members, side, hs, hm, supp, ns, w, logz, hn) scratch arrays; a free slot
    must exist."""
    no_keys = np.zeros(0, dtype=np.int64)
    no_near = np.zeros((0, 0), dtype=np.bool_)
    return _move(
        i, j, L, E, rowmax, lp, log_eta, z, counts, sg, sums, act, free, meta, work, scratch, 0.0, 0.0, no_keys, no_near
    )


@numba.njit(cache=True)
def _move(
    i,
    j,
    L,
    E,
    rowmax,
    lp,
    log_eta,
    z,
    counts,
    sg,
    sums,
    act,
    free,
    meta,
    work,
    scratch,
    merge_log_q,
    split_log_q,
    keys,
    near,
):
    """The merge-split step for ``(i, j)``; ``merge_log_q`` / ``split_log_q`` are the log ratios of the
    pair-choice probabilities (reverse over forward, 0 for a data-only pair). With ``near`` (the
    partition-targeted move, :func:`partition_move`) a split's ratio is completed once its sides' keys
    are known, and a split whose keys are not near is rejected (its reverse merge cannot be proposed)."""
    members, side, hs, hm, supp, ns, w, logz, hn = work
    ci, cj = z[i], z[j]
    log_u = math.log(np.random.random())
    if ci != cj:
        merged = sums[ci] + sums[cj]
        ratio = (
            log_marginal(merged, lp)
            - log_marginal(sums[ci], lp)
            - log_marginal(sums[cj], lp)
            + math.lgamma(counts[ci] + counts[cj])
            - math.lgamma(counts[ci])
            - math.lgamma(counts[cj])
            - log_eta
            + merge_log_q
        )
        if log_u >= ratio:  # even a proposal probability of 1 could not make up for it
            return REJECTED
        m = _collect(i, j, z, members, side)
        _start_sides(i, j, L, lp, hs, hm, supp, ns, w, logz, hn)
        ratio += _allocate(members, m, True, side, L, E, rowmax, lp, hs, hm, supp, ns, w, logz, hn)
        if log_u >= ratio:
            return REJECTED
        for k in range(z.shape[0]):
            if z[k] == cj:
                z[k] = ci
        counts[ci] += counts[cj]
        counts[cj] = 0
        sums[ci, :] = merged
        release_slot(cj, act, free, meta)
        sg[ci] = categorical_log(sums[ci], lp, np.random.random(), scratch)
        return MERGED
    m = _collect(i, j, z, members, side)
    _start_sides(i, j, L, lp, hs, hm, supp, ns, w, logz, hn)
    log_q = _allocate(members, m, False, side, L, E, rowmax, lp, hs, hm, supp, ns, w, logz, hn)
    ratio = (
        hm[0]
        + logz[0]
        + hm[1]
        + logz[1]
        - log_marginal(sums[ci], lp)
        + log_eta
        + math.lgamma(hn[0])
        + math.lgamma(hn[1])
        - math.lgamma(counts[ci])
        - log_q
    )
    if near.shape[0] > 0:
        key0, key1 = _best_candidate(hs[0], lp), _best_candidate(hs[1], lp)
        if not near[key0, key1]:
            return REJECTED
        pairs = _close_pairs_after_split(ci, key0, key1, keys, act, meta[0], near)
        ratio += split_log_q - math.log(pairs) - math.log(hn[0]) - math.log(hn[1])
    if log_u >= ratio:
        return REJECTED
    meta[1] -= 1
    new = free[meta[1]]
    act[meta[0]] = new
    meta[0] += 1
    z[j] = new
    for t in range(m):
        if side[t] == 1:
            z[members[t]] = new
    counts[ci] = hn[0]
    counts[new] = hn[1]
    sums[ci, :] = hs[0]
    sums[new, :] = hs[1]
    sg[ci] = categorical_log(sums[ci], lp, np.random.random(), scratch)
    sg[new] = categorical_log(sums[new], lp, np.random.random(), scratch)
    return SPLIT


@numba.njit(cache=True)
def _best_candidate(row, lp) -> int:
    """``argmax_g row[g] + lp[g]``: the key of a partition whose summed log-likelihood row is ``row``."""
    best, arg = -np.inf, 0
    for g in range(lp.shape[0]):
        v = row[g] + lp[g]
        if v > best:
            best, arg = v, g
    return arg


@numba.njit(cache=True)
def _close_pairs_after_split(c, key0, key1, keys, act, n_act, near) -> int:
    """Near pairs of partitions once partition ``c`` is replaced by two with keys ``key0`` and ``key1``."""
    total = 1 if near[key0, key1] else 0
    for a in range(n_act):
        ca = act[a]
        if ca == c:
            continue
        total += int(near[key0, keys[ca]]) + int(near[key1, keys[ca]])
        for b in range(a + 1, n_act):
            cb = act[b]
            if cb != c and near[keys[ca], keys[cb]]:
                total += 1
    return total


@numba.njit(cache=True)
def _random_member(z, c, size, skip) -> int:
    """A uniformly chosen observation of partition ``c`` (of ``size``), other than ``skip``."""
    r = np.random.randint(0, size if skip < 0 else size - 1)
    for k in range(z.shape[0]):
        if z[k] == c and k != skip:
            if r == 0:
                return k
            r -= 1
    return -1


@numba.njit(cache=True)
def partition_move(L, E, rowmax, lp, log_eta, near, z, counts, sg, sums, act, free, meta, work, scratch):
    """A merge-split proposal targeted at partitions whose keys are near; SKIPPED when there is none.

    A partition's key is its most probable subgoal given its members, ``argmax_g P(g) prod P(O_i | g)``
    (a function of the partition alone). With probability 1/2 a merge: a pair of partitions uniformly
    among the ``P`` whose keys are ``near``, then ``i`` and ``j`` uniformly in each; otherwise a split: a
    partition uniformly among the ``K2`` with two members or more, ``i != j`` uniformly in it. The
    reverse of each is a move of the other kind, so the acceptance ratio carries the pair-choice
    probabilities: ``(1/K2') (2/(n(n-1))) / ((1/P) (1/(n_i n_j)))`` for a merge into ``n`` members and
    its inverse for a split (with ``P'`` counted on the split state; a split into sides whose keys are
    not near cannot be reversed and is rejected). Unlike a pair of observations drawn from the data,
    this finds two same-subgoal partitions however small one of them is.
    """
    n_act = meta[0]
    keys = np.zeros(counts.shape[0], dtype=np.int64)
    pairs, big = 0, 0
    for a in range(n_act):
        keys[act[a]] = _best_candidate(sums[act[a]], lp)
        big += 1 if counts[act[a]] >= 2 else 0
    for a in range(n_act):
        for b in range(a + 1, n_act):
            pairs += 1 if near[keys[act[a]], keys[act[b]]] else 0
    if np.random.random() < 0.5:
        if pairs == 0:
            return SKIPPED
        r = np.random.randint(0, pairs)
        for a in range(n_act):
            for b in range(a + 1, n_act):
                ca, cb = act[a], act[b]
                if near[keys[ca], keys[cb]]:
                    if r == 0:
                        n = counts[ca] + counts[cb]
                        big_after = big + 1 - (1 if counts[ca] >= 2 else 0) - (1 if counts[cb] >= 2 else 0)
                        log_q = (
                            math.log(pairs)
                            + math.log(counts[ca])
                            + math.log(counts[cb])
                            - math.log(big_after)
                            - math.log(0.5 * n * (n - 1))
                        )
                        i, j = _random_member(z, ca, counts[ca], -1), _random_member(z, cb, counts[cb], -1)
                        return _move(
                            i,
                            j,
                            L,
                            E,
                            rowmax,
                            lp,
                            log_eta,
                            z,
                            counts,
                            sg,
                            sums,
                            act,
                            free,
                            meta,
                            work,
                            scratch,
                            log_q,
                            0.0,
                            keys,
                            near,
                        )
                    r -= 1
        return SKIPPED
    if big == 0:
        return SKIPPED
    r = np.random.randint(0, big)
    for a in range(n_act):
        c = act[a]
        if counts[c] >= 2:
            if r == 0:
                n = counts[c]
                i = _random_member(z, c, n, -1)
                j = _random_member(z, c, n, i)
                log_q = math.log(big) + math.log(0.5 * n * (n - 1))
                return _move(
                    i,
                    j,
                    L,
                    E,
                    rowmax,
                    lp,
                    log_eta,
                    z,
                    counts,
                    sg,
                    sums,
                    act,
                    free,
                    meta,
                    work,
                    scratch,
                    0.0,
                    log_q,
                    keys,
                    near,
                )
            r -= 1
    return SKIPPED
