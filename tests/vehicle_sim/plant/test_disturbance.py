"""The seeded wind and GPS-error processes: stationary standard deviation and correlation of the exact OU step."""

from __future__ import annotations

import math

import numpy as np

from vehicle_sim.plant.disturbance import GPS_TAU_S, GPS_VERTICAL_RATIO, GpsError, OrnsteinUhlenbeck, Wind


def test_ou_keeps_its_variance_and_decorrelates_at_its_time_constant():
    ou = OrnsteinUhlenbeck(np.array([2.0, 0.5]), tau_s=4.0, rng=np.random.default_rng(0))
    xs = np.array([ou.step(1.0).copy() for _ in range(40000)])
    assert np.allclose(xs.std(axis=0), [2.0, 0.5], rtol=0.05)
    lag1 = [np.corrcoef(xs[:-1, k], xs[1:, k])[0, 1] for k in range(2)]
    assert np.allclose(lag1, math.exp(-1.0 / 4.0), atol=0.02)


def test_wind_is_the_mean_plus_gusts():
    wind = Wind(5.0, 0.0, np.random.default_rng(3))
    w = wind.step(0.02)
    assert abs(math.hypot(w[0], w[1]) - 5.0) < 1e-12
    assert w[2] == 0.0
    gusty = Wind(5.0, 1.0, np.random.default_rng(3))
    samples = np.array([gusty.step(0.5).copy() for _ in range(20000)])
    assert np.allclose(samples.mean(axis=0), wind.mean_neu, atol=0.1)
    assert np.allclose(samples.std(axis=0), [1.0, 1.0, 1.0 / 3.0], rtol=0.1)


def test_gps_error_wanders_slowly_and_is_worse_vertically():
    gps = GpsError(1.0, np.random.default_rng(5))
    xs = np.array([gps.at(0.1 * k).copy() for k in range(200000)])
    assert np.allclose(xs.std(axis=0), [1.0, 1.0, GPS_VERTICAL_RATIO], rtol=0.2)
    # metres of wander over tens of seconds, centimetres sample to sample: the exact step's increment
    step_std = math.sqrt(1.0 - math.exp(-2.0 * 0.1 / GPS_TAU_S))
    assert np.allclose(np.diff(xs, axis=0).std(axis=0), step_std * np.array([1.0, 1.0, GPS_VERTICAL_RATIO]), rtol=0.05)
    assert np.array_equal(gps.at(0.1 * 199999), xs[-1])  # the same instant twice: the same error


def test_a_seeded_wind_does_not_depend_on_when_telemetry_is_asked_for():
    """The wind is stepped every tick from its own random stream: extra telemetry (requests from a ground
    station, whose timing depends on the machine's load) must not change the flight a seed gives."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from tests.vehicle_sim.harness import InProcessVehicle

    quiet, asked = (
        InProcessVehicle(model="quad3d", wind_m_s=4.0, gust_m_s=1.0, gps_noise_m=1.0, seed=3) for _ in range(2)
    )
    try:
        gusts = []
        for k in range(200):
            if k % 3 == 0:
                for msg_id in (
                    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
                    mavlink.MAVLINK_MSG_ID_ATTITUDE,
                ):
                    asked.v.build(msg_id)
            quiet.pump()
            asked.pump()
            gusts.append((quiet.v.wind.gusts.value.copy(), asked.v.wind.gusts.value.copy()))
        assert all(np.array_equal(a, b) for a, b in gusts)
        assert np.ptp([g[0][0] for g in gusts]) > 0.0  # the gusts did move
    finally:
        quiet.close()
        asked.close()
