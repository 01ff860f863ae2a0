"""The ArduCopter-like flight generator and its file writers against what they promise."""

from __future__ import annotations

import math

import numpy as np

from groundstation.testing import synthetic3d as s3
from groundstation.testing import synthetic3d_files as f3


def test_flights_fly_every_waypoint_of_every_lap_within_the_limits():
    rng = np.random.default_rng(2)
    wps = s3.random_mission(rng, n_waypoints=4)
    plan = s3.FlightPlan(waypoints=wps, laps=2, flights=2)
    rows = s3.simulate_log(plan, rng)
    assert set(np.unique(rows.flight)) == {0, 1, 2}
    # every waypoint reported reached, in mission order, twice per flight
    assert [w for _, w in rows.reached_s] == list(range(len(wps))) * 4
    # the track passes within the corner cut (10 m) plus the logged track's error of every waypoint
    for w in wps:
        dist = np.linalg.norm(rows.pose[:, :3] - w, axis=1)
        assert dist.min() < 10.0 + 4.0
    lim = plan.limits
    # speeds respect the navigator's limits, up to the gusts and the logged velocity noise
    assert np.percentile(np.hypot(rows.vel[:, 0], rows.vel[:, 1]), 99) < lim.speed_m_s + 1.0
    assert np.percentile(rows.vel[:, 2], 99.5) < lim.climb_m_s + 0.5
    assert np.percentile(-rows.vel[:, 2], 99.5) < lim.descent_m_s + 0.5
    # on the ground (disarmed) between flights, and armed only during flights
    assert not rows.armed[rows.flight == 0].any() and rows.armed[rows.flight > 0].all()
    assert np.all(np.abs(rows.pose[:, 3]) <= math.pi)


def test_the_dataflash_writer_round_trips_through_pymavlink(tmp_path):
    from pymavlink import DFReader

    path = tmp_path / "w.bin"
    with open(path, "wb") as out:
        w = f3.DataFlashWriter(out)
        w.define(200, "TEST", "QcCLefZ", "TimeUS,A,B,Lat,Alt,F,Text")
        w.write("TEST", 1234567, -12.34, 359.99, 42.3601234, 487.25, 1.5, b"hello")
    log = DFReader.DFReader_binary(str(path), zero_time_base=True)
    msg = log.recv_match(type="TEST")
    assert msg.TimeUS == 1234567 and msg.Text == "hello" and msg.F == 1.5
    assert abs(msg.A + 12.34) < 1e-9 and abs(msg.B - 359.99) < 1e-9  # hundredths
    assert abs(msg.Lat - 42.3601234) < 1e-9 and abs(msg.Alt - 487.25) < 1e-9  # 1e-7 degrees, centimetres


def test_reboots_restart_the_boot_clock_before_the_flight():
    rng = np.random.default_rng(3)
    rows = s3.simulate_log(s3.FlightPlan(waypoints=s3.random_mission(rng, 4), laps=1, flights=2), rng)
    boot = f3.boot_times(rows, f3.LogFaults(reboot_before=(2,)))
    back = np.flatnonzero(np.diff(boot) < 0)
    assert back.size == 1
    first_of_2 = np.flatnonzero(rows.flight == 2)[0]
    assert abs(rows.t_s[first_of_2] - rows.t_s[back[0] + 1] - 12.0) < 0.11
    assert abs(boot[back[0] + 1] - 2.5) < 0.11
