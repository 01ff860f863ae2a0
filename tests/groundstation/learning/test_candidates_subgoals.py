"""Candidate reduction and post-processing of the posterior mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.frames import PLANAR
from groundstation.learning.candidates import near_matrix, reduce_candidates
from groundstation.learning.subgoals import RAW, SubgoalSettings, postprocess


def test_candidates_are_observed_poses_one_per_cell():
    rng = np.random.default_rng(0)
    pose = np.column_stack([rng.uniform(-1, 1, 3000), rng.uniform(0, 2, 3000), rng.uniform(-4, 4, 3000)])
    c = reduce_candidates(pose, PLANAR, (0.25, math.pi / 2), max_candidates=10_000)
    np.testing.assert_allclose(c.pose[:, :2], pose[c.index, :2])
    np.testing.assert_allclose(np.cos(c.pose[:, 2]), np.cos(pose[c.index, 2]), atol=1e-12)
    assert np.all(np.abs(c.pose[:, 2]) <= math.pi)
    cells = {
        (math.floor(p[0] / 0.25), math.floor(p[1] / 0.25), math.floor((p[2] + math.pi) / (math.pi / 2))) for p in c.pose
    }
    assert len(cells) == c.g  # one representative per occupied cell
    assert c.g <= 8 * 8 * 4


def test_candidate_count_is_bounded_by_coarsening():
    rng = np.random.default_rng(1)
    pose = np.column_stack([rng.uniform(-5, 5, 20000), rng.uniform(0, 5, 20000), np.zeros(20000)])
    c = reduce_candidates(pose, PLANAR, max_candidates=300)
    assert c.g <= 300
    assert c.resolution[0] > 0.05


def _labels(runs):
    return np.concatenate([np.full(n, lab) for lab, n in runs])


def test_postprocess_merges_drops_orders_and_ignores_flicker():
    cand = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.05, 1.02, 0.1], [3.0, 3.0, 0.0], [1.0, 1.0, math.pi]])
    # partitions 0..4 with subgoals 1, 0, 2, 3, 4 (partition 2 ~ partition 1's subgoal: merge)
    part_cand = np.array([1, 0, 2, 3, 4])
    labels = _labels([(1, 40), (0, 40), (3, 2), (2, 30), (0, 5), (4, 30), (1, 40)])
    res = postprocess(
        labels, part_cand, cand, rate_hz=20.0, settings=SubgoalSettings(min_support=0.03, min_visit_s=0.5)
    )
    # partition 3 (support 2/187) is dropped; partition 2 merges into partition 1 (subgoal A);
    # the 5-sample run of partition 0 (subgoal B) is flicker and not a visit
    poses = [(round(s.east_m, 2), round(s.up_m, 2), round(s.roll_rad, 2)) for s in res.subgoals]
    assert poses == [(0.0, 1.0, 0.0), (1.0, 1.0, 0.0), (1.0, 1.0, round(math.pi, 2))]  # (-pi, pi]
    assert res.sequence == (0, 1, 0, 2, 0)
    assert res.observation_subgoal[80] == -1
    assert res.observation_subgoal[90] == 0
    assert sum(s.support for s in res.subgoals) == pytest.approx(1 - 2 / len(labels))
    assert res.subgoals[0].support == pytest.approx(110 / len(labels))
    assert res.subgoals[1].support == pytest.approx(45 / len(labels))


def test_inverted_subgoals_near_plus_and_minus_pi_merge():
    cand = np.array([[0.0, 2.0, math.pi - 0.05], [0.0, 2.0, -math.pi + 0.05]])
    res = postprocess(_labels([(0, 20), (1, 20)]), np.array([0, 1]), cand, rate_hz=20.0)
    assert len(res.subgoals) == 1
    assert res.sequence == (0,)


def test_raw_settings_keep_every_partition_of_the_mode():
    cand = np.array([[0.0, 1.0, 0.0], [0.05, 1.0, 0.0], [1.0, 1.0, 0.0]])
    labels = _labels([(0, 40), (1, 2), (2, 40)])
    res = postprocess(labels, np.array([0, 1, 2]), cand, rate_hz=20.0, settings=RAW)
    assert len(res.subgoals) == 3  # the 2-sample partition 5 cm from partition 0 is kept, unmerged
    assert sum(s.support for s in res.subgoals) == pytest.approx(1.0)
    default = postprocess(labels, np.array([0, 1, 2]), cand, rate_hz=20.0)
    assert len(default.subgoals) == 2


def test_support_floor_is_in_seconds_so_long_demonstrations_keep_rare_stations():
    cand = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    labels = _labels([(0, 20_000), (1, 10)])  # 0.5 s of a 1000 s demonstration: 0.05 % support
    res = postprocess(labels, np.array([0, 1]), cand, rate_hz=20.0)
    assert len(res.subgoals) == 2
    res = postprocess(labels, np.array([0, 1]), cand, rate_hz=20.0, settings=SubgoalSettings(min_support_s=1.0))
    assert len(res.subgoals) == 1


def test_a_visit_is_a_run_that_reaches_its_subgoal():
    """Transit labelled with a subgoal further along the same line is not a visit to it."""
    cand = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0]])
    # dwell at 0, move toward 1 (first half labelled 2, the subgoal beyond it), dwell at 1, move to 2, dwell
    y = np.concatenate([np.zeros(20), np.linspace(0, 1, 20), np.ones(20), np.linspace(1, 2, 20), np.full(20, 2.0)])
    positions = np.column_stack([y, np.ones_like(y)])
    labels = _labels([(0, 20), (2, 10), (1, 30), (2, 40)])
    res = postprocess(labels, np.array([0, 1, 2]), cand, rate_hz=20.0, positions=positions)
    assert res.sequence == (0, 1, 2)
    # without positions every run counts: the transit run reads as a visit to the far subgoal, numbered 1
    assert postprocess(labels, np.array([0, 1, 2]), cand, rate_hz=20.0).sequence == (0, 1, 2, 1)  # 2 first


def test_near_matrix_is_distance_and_wrapped_roll():
    """Near: within 15 cm in position and 30 deg in wrapped roll (+-179 deg are 2 deg apart)."""
    pose = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.1, 0.1, 0.0],
            [0.12, 0.1, 0.0],
            [0.0, 0.0, math.radians(35.0)],
            [0.0, 0.0, math.radians(179.0)],
            [0.0, 0.05, math.radians(-179.0)],
        ]
    )
    near = near_matrix(pose, PLANAR, PLANAR.merge_tolerance)
    expected = np.eye(6, dtype=bool)
    for a, b in [(0, 1), (1, 2), (4, 5)]:  # 14.1 cm; 2 cm; 5 cm and 2 deg across +-pi
        expected[a, b] = expected[b, a] = True
    # (0, 2): 15.6 cm; (0, 3): 35 deg; (1, 3): 14.1 cm but 35 deg; (3, 4): 144 deg
    assert np.array_equal(near, expected)
