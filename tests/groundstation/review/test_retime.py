"""The demonstration on the flight's clock, and roll drawn without wrap jumps."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import PlanarItem
from groundstation.review.retime import anchors, flight_visit_times, on_branch_of, retime, visit_times


def test_visits_are_the_closest_approaches_in_turn() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    # out to y = 1 and back to 0, twice: closest to (1, 0) at t = 2.5 and 7.5, to (0, 0) at 0, 5, 10
    yz = np.column_stack([np.abs(np.sin(np.pi * t / 5.0)), np.zeros_like(t)])
    got = visit_times(t, yz, np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]), radius_m=0.1)
    np.testing.assert_allclose(got[:3], [2.5, 5.0, 7.5], atol=0.011)
    assert np.isnan(got[3])  # never within reach


def test_flight_visits_follow_the_missions_waypoints_in_order() -> None:
    subgoals = [Subgoal(0.0, 1.0, 0.0, 0.5), Subgoal(0.0, 2.0, 3.1, 0.5)]
    items = [
        PlanarItem(1, 22, 0.0, 1.0, 0.0, None),
        PlanarItem(2, 16, 0.0, 1.0, 0.0, None),
        PlanarItem(3, 16, 0.0, 2.0, 0.0, 3.1),
        PlanarItem(5, 16, 0.0, 1.0, 0.0, None),
    ]
    reached = [(4.0, 0.0, 1), (5.0, 0.0, 2), (7.0, 0.0, 3), (9.0, 0.0, 4), (11.0, 0.0, 5)]
    # the takeoff (#1) is at g0 too, but is not the waypoint flown for the visit
    np.testing.assert_array_equal(flight_visit_times([0, 1, 0], items, subgoals, reached), [5.0, 7.0, 11.0])
    assert np.isnan(flight_visit_times([1, 1], items, subgoals, reached)[1])  # no second waypoint at g1


def test_retime_hits_every_anchor_and_keeps_the_demonstrations_pace_outside() -> None:
    d, f = anchors(np.array([1.0, 3.0, np.nan, 2.0, 6.0]), np.array([10.0, 14.0, 15.0, 16.0, 17.0]))
    # NaN dropped, and 2.0 (backwards in demonstration time) dropped
    np.testing.assert_array_equal(d, [1.0, 3.0, 6.0])
    np.testing.assert_array_equal(f, [10.0, 14.0, 17.0])
    np.testing.assert_allclose(retime(d, d, f), f)
    np.testing.assert_allclose(retime(np.array([0.0, 2.0, 7.5]), d, f), [9.0, 12.0, 18.5])
    with pytest.raises(ValueError):
        retime(np.array([1.0]), np.array([]), np.array([]))


def test_roll_on_the_references_turn_breaks_instead_of_jumping() -> None:
    demo = np.array([0.0, 90.0, 180.0, 270.0, 355.0])  # a full flip one way round
    flight = np.array([0.0, -80.0, -178.0, -100.0, -5.0])  # flown back the other way
    got = on_branch_of(demo, flight)
    finite = got[np.isfinite(got)]
    assert np.all(np.abs(finite - flight[np.isfinite(got)]) <= 180.0)
    assert np.isnan(got).sum() == 1  # one break where the turn changes, no 360-degree line
    np.testing.assert_allclose(np.mod(finite, 360.0), np.mod(demo[np.isfinite(got)], 360.0))
