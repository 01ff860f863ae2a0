"""The parts of a joint learning (groundstation.learning.joint) on flights read from a generated DataFlash log: the
flights joined without mixing, thinned to a budget of observations with their phases interleaved, the visit
orders' medoid."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.frames import FRAME_3D
from groundstation.ingest.flights import load_flights
from groundstation.learning.joint import edit_distance, frame_offset_m, join_flights, medoid_sequence, thin_flights
from groundstation.testing import box_flights as bf


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    d = tmp_path_factory.mktemp("joint-parts")
    paths = bf.write_case(bf.draw_case(1002, flights=2), d)
    demos = load_flights(paths["onboard"], FRAME_3D)
    assert len(demos) == 2
    return demos


def test_joined_flights_keep_their_samples_segments_and_order(flights):
    joined, which = join_flights(flights)
    assert joined.n == sum(d.n for d in flights)
    assert np.array_equal(np.bincount(which), [d.n for d in flights])
    assert np.all(np.diff(joined.t_s) > 0)
    gap_s = joined.t_s[flights[0].n] - joined.t_s[flights[0].n - 1]
    assert gap_s > FRAME_3D.max_gap_s  # nothing smooths, holds or visits across two flights
    assert set(joined.segment[which == 0]).isdisjoint(joined.segment[which == 1])
    # the second flight moved by the offset between the flights' homes (each flight's home is where it armed)
    shift = joined.pose[which == 1] - flights[1].pose
    expected = frame_offset_m(FRAME_3D, flights[1].home, flights[0].home)
    assert np.allclose(shift[:, :3], expected[None, :]) and np.allclose(shift[:, 3], 0.0)
    assert np.array_equal(joined.pose[which == 0], flights[0].pose)


def test_thinning_keeps_each_flight_uniform_and_interleaves_their_phases(flights):
    total = sum(d.n for d in flights)
    thinned, stride = thin_flights(flights, total // 3)
    assert stride == 4
    assert sum(d.n for d in thinned) <= total // 3 + 2 * (1 + max(int(d.segment.max()) for d in flights))
    for k, (d, t) in enumerate(zip(flights, thinned, strict=True)):
        assert t.rate_hz == pytest.approx(d.rate_hz / 4)
        first = np.flatnonzero(np.isin(d.t_s, t.t_s))
        assert first[0] == k  # flight k starts at sample k of its first segment
        same_segment = np.diff(t.segment) == 0
        assert np.allclose(np.diff(t.t_s)[same_segment], 4 / d.rate_hz)
    unchanged, one = thin_flights(flights, total)
    assert one == 1 and unchanged[0] is flights[0]


def test_the_visit_order_is_the_medoid_of_the_flights():
    assert edit_distance((0, 1, 2, 3), (0, 1, 3)) == 1
    assert edit_distance((), (4, 5)) == 2
    orders = [(0, 1, 2, 3, 0), (0, 1, 2, 3, 0), (0, 2, 1, 3, 0), (0, 1, 2, 0)]
    assert medoid_sequence(orders) == (0, 1, 2, 3, 0)
