"""Planar <-> global conversion against the formula in docs/architecture.md."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehicle_sim.protocol.geodesy import (
    DEFAULT_HOME,
    WGS84_A_M,
    WGS84_E2,
    Home,
    deg_to_e7,
    e7_to_deg,
    east_to_lon_deg,
    global_to_planar,
    horizontal_distance_m,
    lat_to_north_m,
    lon_to_east_m,
    meridian_radius_m,
    planar_to_global,
    prime_vertical_radius_m,
)


def test_default_home_is_the_documented_one() -> None:
    assert (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m) == (42.3601, -71.0942, 10.0)


def test_radii_at_equator_and_pole_match_closed_forms() -> None:
    assert prime_vertical_radius_m(0.0) == WGS84_A_M
    assert meridian_radius_m(0.0) == pytest.approx(WGS84_A_M * (1 - WGS84_E2), rel=1e-15)
    assert prime_vertical_radius_m(90.0) == pytest.approx(WGS84_A_M / math.sqrt(1 - WGS84_E2), rel=1e-15)


def test_one_degree_of_longitude_at_the_equator() -> None:
    home = Home(0.0, 10.0, 0.0)
    one_degree_m = WGS84_A_M * math.pi / 180.0
    assert east_to_lon_deg(one_degree_m, home) == pytest.approx(11.0, abs=1e-12)


def test_longitude_offset_follows_the_documented_formula_at_default_home() -> None:
    lat = math.radians(DEFAULT_HOME.lat_deg)
    r_e = WGS84_A_M / math.sqrt(1 - WGS84_E2 * math.sin(lat) ** 2)
    y_m = 3.7
    expected_lon = DEFAULT_HOME.lon_deg + math.degrees(y_m / (r_e * math.cos(lat)))
    lat_deg, lon_deg, alt_m = planar_to_global(y_m, 2.5, DEFAULT_HOME)
    assert lat_deg == DEFAULT_HOME.lat_deg
    assert lon_deg == pytest.approx(expected_lon, abs=1e-13)
    assert alt_m == 2.5


@settings(database=None)
@given(y_m=st.floats(-5000, 5000), z_m=st.floats(-100, 1000), lat=st.floats(-80, 80), lon=st.floats(-179, 179))
def test_planar_global_round_trip(y_m: float, z_m: float, lat: float, lon: float) -> None:
    home = Home(lat, lon, 10.0)
    back_y, back_z = global_to_planar(*planar_to_global(y_m, z_m, home), home)
    assert back_y == pytest.approx(y_m, abs=1e-8)
    assert back_z == z_m


def test_north_offset_uses_meridian_radius_and_distance_is_euclidean() -> None:
    home = DEFAULT_HOME
    dlat = 1e-4
    north = lat_to_north_m(home.lat_deg + dlat, home)
    assert north == pytest.approx(math.radians(dlat) * meridian_radius_m(home.lat_deg), rel=1e-9)
    lon = east_to_lon_deg(4.0, home)
    dist = horizontal_distance_m(home.lat_deg + dlat, lon, home)
    assert dist == pytest.approx(math.hypot(north, 4.0), rel=1e-9)
    assert lon_to_east_m(lon, home) == pytest.approx(4.0, abs=1e-9)


def test_e7_rounds_to_nearest() -> None:
    assert deg_to_e7(42.3601) == 423601000
    assert deg_to_e7(-71.0942) == -710942000
    assert deg_to_e7(1.23456785e-5) == 123  # 123.456785 rounds up
    assert e7_to_deg(423601000) == 42.3601
    with pytest.raises(ValueError):
        deg_to_e7(math.nan)


@pytest.mark.parametrize(
    "lat, lon, alt", [(90.0, 0.0, 0.0), (0.0, 181.0, 0.0), (math.nan, 0.0, 0.0), (0.0, 0.0, math.inf)]
)
def test_home_rejects_unusable_positions(lat: float, lon: float, alt: float) -> None:
    with pytest.raises(ValueError):
        Home(lat, lon, alt)
