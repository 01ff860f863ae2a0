"""Summary statistics and the result fields built from them, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.cells import Cell, RunRecord
from bnirl.gridworld.methods import METHODS
from bnirl.gridworld.stats import summarize


def test_t_interval_of_four_values_by_hand():
    s = summarize([1.0, 2.0, 3.0, 4.0])
    # mean 2.5, sample sd sqrt(5/3), t_{0.975, 3} = 3.182446305
    half = 3.182446305284263 * np.sqrt(5.0 / 3.0) / 2.0
    assert s.mean == 2.5 and s.median == 2.5 and (s.min, s.max) == (1.0, 4.0)
    assert s.ci95 == pytest.approx((2.5 - half, 2.5 + half))


def test_interval_is_clipped_to_the_range_and_absent_for_one_value():
    s = summarize([0.0, 0.0, 0.5], lower=0.0, upper=1.0)
    assert s.ci95[0] == 0.0 and s.ci95[1] < 1.0
    assert summarize([3.0]).ci95 is None
    with pytest.raises(ValueError):
        summarize([])


def test_setup_is_added_to_every_run_of_a_cell():
    cell = Cell(METHODS["bnirl-rtdp-farfield"], 100, "10x10", setup_seconds=2.0)
    for sec, loss, count, obs in ((1.0, 0.0, 0, 10), (2.0, 0.25, 2, 8), (3.0, 0.5, 3, 6)):
        cell.runs.append(RunRecord(sec, loss, count, 5, obs, 100.0, rounds=2.0, sample_states=40.0, grew=1.0))
    j = cell.as_json()
    assert j["setup_seconds"] == 2.0 and j["run_seconds"] == 2.0
    assert j["seconds"] == 4.0 and j["seconds_min"] == 3.0 and j["seconds_max"] == 5.0
    run_ci = summarize([1.0, 2.0, 3.0], lower=0.0).ci95  # run times are never negative
    assert j["seconds_ci95"] == pytest.approx([run_ci[0] + 2.0, run_ci[1] + 2.0])
    assert j["policy_loss"] == 0.25 and j["policy_loss_count"] == pytest.approx(5 / 3)
    assert j["rounds_mean"] == 2.0 and j["grew_fraction"] == 1.0 and j["repeats"] == 3


def test_a_cell_without_runs_is_skipped_with_its_reason():
    cell = Cell(METHODS["bnirl-vi"], 10**6, "1000x1000", skipped="too slow")
    assert cell.as_json() == {
        "method": "bnirl-vi",
        "states": 10**6,
        "grid": "1000x1000",
        "skipped": True,
        "reason": "too slow",
        "repeats": 0,
    }
