"""The vectorised tangent-plane offsets against the scalar ones of the planar contract, and their inverse."""

from __future__ import annotations

import numpy as np
import pytest

from vehicle_sim.protocol.geodesy import Home, global_from_offsets, horizontal_offset_m, offsets_from_home_m


def test_vectorised_offsets_agree_with_the_scalar_ones_and_invert():
    home = Home(-33.9, 151.2, 20.0)
    rng = np.random.default_rng(0)
    north, east = rng.uniform(-2000, 2000, 50), rng.uniform(-2000, 2000, 50)
    lat, lon = global_from_offsets(north, east, home)
    n2, e2 = offsets_from_home_m(lat, lon, home)
    np.testing.assert_allclose(n2, north, atol=1e-8)
    np.testing.assert_allclose(e2, east, atol=1e-8)
    for k in range(0, 50, 10):
        np.testing.assert_allclose(horizontal_offset_m(float(lat[k]), float(lon[k]), home), (n2[k], e2[k]), atol=1e-9)


def test_offsets_are_taken_the_short_way_round_the_antimeridian():
    home = Home(10.0, 179.999, 0.0)
    lat, lon = global_from_offsets(0.0, 500.0, home)  # 500 m east crosses 180 degrees
    assert float(lon) < -179.99
    _, east = offsets_from_home_m(lat, lon, home)
    assert float(east) == pytest.approx(500.0, abs=1e-6)
