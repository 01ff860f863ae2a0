"""The oracle loss: each planner's Q for the demonstrator's own targets, without the sampler."""

from __future__ import annotations

import numpy as np

from bnirl.gridworld.demos import demonstrate, random_demonstration
from bnirl.gridworld.diagnostics import oracle_loss
from bnirl.gridworld.mdp import GridWorld


def test_exact_value_iteration_has_no_oracle_loss_on_greedy_demonstrations():
    w = GridWorld(30, 25)
    for seed in range(3):
        d = random_demonstration(w, np.random.default_rng(seed), n_subgoals=2)
        rec = oracle_loss(w, d, "vi")
        assert rec.observations == d.n_observations and rec.mismatches == 0 and rec.loss == 0.0


def test_paper_rtdp_agrees_with_value_iteration_where_the_demonstration_covers_the_grid():
    w = GridWorld(10, 8)
    targets = np.array([int(w.state(9, 1)), int(w.state(0, 4)), int(w.state(9, 6))])
    d = demonstrate(w, int(w.state(0, 1)), targets, np.random.default_rng(9))
    exact, paper = oracle_loss(w, d, "vi"), oracle_loss(w, d, "rtdp")
    # next to walls the geometric demonstrator is only near-optimal: both planners see the same
    assert (paper.mismatches, paper.geometric_ties) == (exact.mismatches, exact.geometric_ties)


def test_paper_rtdp_mismatches_are_counted_with_their_geometric_ties():
    w = GridWorld(60, 60)
    recs = [
        oracle_loss(w, random_demonstration(w, np.random.default_rng(s)), "rtdp", seed=s, boundary="zero-outside")
        for s in range(4)
    ]
    assert sum(r.mismatches for r in recs) > 0  # zero outside the sample set costs accuracy
    for r in recs:
        assert 0 <= r.geometric_ties <= r.mismatches <= r.observations
        assert r.planner == "rtdp/zero-outside"
