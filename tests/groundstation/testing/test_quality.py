"""Scores of a learning run against a demonstration's truth, on cases worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.testing.quality import levenshtein, match_subgoals, score_run, summarise

STATIONS = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 2.0, math.pi]])


def test_levenshtein_by_hand():
    assert levenshtein([0, 1, 2], [0, 1, 2]) == 0
    assert levenshtein([0, 1, 2], [0, 2]) == 1
    assert levenshtein([0, 1, 2, 0], [1, 1, 2]) == 2
    assert levenshtein([], [3, 4]) == 2


def test_matching_is_one_to_one_by_position():
    learned = np.array([[1.02, 2.0, -math.pi + 0.01], [0.01, 0.99, 0.0]])
    assert sorted(match_subgoals(learned, STATIONS)) == [(0, 2), (1, 0)]


def test_a_perfect_run_scores_perfectly():
    # visits 1 -> 0 -> 2 -> 0: numbered by first visit the truth is stations (1, 0, 2), sequence 0, 1, 2, 1
    learned = np.array([[1.0, 1.01, 0.0], [0.02, 1.0, 0.0], [1.0, 2.0, -math.pi + 0.05]])
    s = score_run(learned, [0, 1, 2, 1], 3, STATIONS, [1, 0, 2, 0])
    assert s["count_ok"] and s["raw_count_ok"] and s["sequence_exact"]
    assert s["sequence_similarity"] == 1.0
    assert sorted(s["position_err_m"]) == pytest.approx([0.0, 0.01, 0.02])
    assert max(s["roll_err_rad"]) == pytest.approx(0.05)


def test_a_missing_subgoal_and_a_raw_duplicate_are_counted():
    learned = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])  # station 2 missed
    s = score_run(learned, [0, 1, 0], 4, STATIONS, [1, 0, 2, 0])
    assert not s["count_ok"] and not s["raw_count_ok"]
    assert s["expected"] == 3 and s["learned"] == 2
    assert not s["sequence_exact"]
    assert s["sequence_similarity"] == pytest.approx(1 - 2 / 4)  # 0, 1, 0 against 0, 1, 2, 1: two edits


def test_summary_pools_errors_over_runs():
    runs = [
        score_run(np.array([[0.0, 1.0, 0.0]]), [0], 1, STATIONS[:1], [0]),
        score_run(np.array([[0.1, 1.0, 0.0]]), [0], 2, STATIONS[:1], [0]),
    ]
    s = summarise(runs)
    assert s["exact_count_rate"] == 1.0 and s["raw_count_rate"] == 0.5
    assert s["position_err_m"]["max"] == pytest.approx(0.1)
    assert s["position_err_m"]["median"] == pytest.approx(0.05)
