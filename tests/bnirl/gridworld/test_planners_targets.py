"""The bucketed target index returns what a full scan returns."""

from __future__ import annotations

import numpy as np

from bnirl.gridworld.planners.farfield import far_field
from bnirl.gridworld.planners.targets import (
    best_estimate,
    brute_best_estimate,
    brute_nearest,
    build_index,
    nearest,
)


def test_index_queries_equal_brute_force():
    ff = far_field(0.7, 0.99)
    rng = np.random.default_rng(0)
    width, height = 300, 200
    for n_targets in (1, 40, 400):
        pos = rng.choice(width * height, n_targets, replace=False).astype(np.int64)
        posw = rng.random(n_targets) + 0.1
        ptr, order, nbx, nby = build_index(pos, width, height)
        assert np.array_equal(np.sort(order), np.arange(n_targets))
        for t in rng.choice(width * height, 300):
            assert nearest(int(t), pos, width, ptr, order, nbx, nby) == brute_nearest(int(t), pos, width)
            w_bound = float(posw.max()) * ff.axis_excess
            a = best_estimate(
                int(t), pos, posw, w_bound, width, ptr, order, nbx, nby, ff.ratio_table, ff.window, ff.prefactor
            )
            b = brute_best_estimate(int(t), pos, posw, width, ff.ratio_table, ff.window, ff.prefactor)
            assert a[0] == b[0]
            if b[1] >= 0:
                g = pos[a[1]]
                assert a[0] == posw[a[1]] * ff.value(int(t) % width - g % width, int(t) // width - g // width)
