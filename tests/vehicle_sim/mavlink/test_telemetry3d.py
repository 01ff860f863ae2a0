"""The 3-D vehicle's pose messages from a known moving state: every field against its definition (positions through
the tangent plane's inverse, NED signs, centidegree heading, ZYX Euler angles of the attitude quaternion)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle_sim.mavlink import telemetry3d as tm3
from vehicle_sim.model.quad3d import hover_state
from vehicle_sim.model.rotation import quaternion_from_euler
from vehicle_sim.protocol.geodesy import Home, offsets_from_home_m

HOME = Home(-33.8688, 151.2093, 40.0)


@pytest.fixture(params=[(0.1, -0.2, 2.5), (-0.05, 0.3, -1.0), (0.0, 0.0, math.pi)])
def moving(request):
    roll, pitch, yaw = request.param
    x = hover_state(31.0, -22.5, 12.25)
    x[3:6] = 3.0, -4.0, 1.5  # north, east, up m/s
    x[6:10] = quaternion_from_euler(roll, pitch, yaw)
    x[10:13] = 0.1, -0.2, 0.3
    return x, (roll, pitch, yaw)


def test_positions_velocities_and_heading(moving):
    x, (_, _, yaw) = moving
    p = tm3.reported_pose_3d(x, np.zeros(3), np.zeros(3))
    g = tm3.global_position_int(1234, p, HOME)
    north, east = offsets_from_home_m(g.lat / 1e7, g.lon / 1e7, HOME)
    assert abs(float(north) - 31.0) < 0.012 and abs(float(east) - (-22.5)) < 0.012  # 1e-7 deg rounding
    assert g.alt == round((HOME.alt_m + 12.25) * 1000) and g.relative_alt == 12250
    assert (g.vx, g.vy, g.vz) == (300, -400, -150)  # cm/s, NED: climbing is negative vz
    assert g.hdg == round(math.degrees(yaw) * 100) % 36000 and 0 <= g.hdg < 36000
    local = tm3.local_position_ned(1234, p)
    assert (local.x, local.y, local.z) == pytest.approx((31.0, -22.5, -12.25))
    assert (local.vx, local.vy, local.vz) == pytest.approx((3.0, -4.0, -1.5))
    hud = tm3.vfr_hud(p, HOME, 50)
    assert hud.groundspeed == pytest.approx(5.0) and hud.climb == pytest.approx(1.5)
    assert hud.heading == (round(math.degrees(yaw) * 100) % 36000) // 100
    gps = tm3.gps_raw_int(1, p, HOME)
    assert gps.vel == 500 and gps.cog == round(math.degrees(math.atan2(-4.0, 3.0)) * 100) % 36000


def test_attitude_is_the_quaternions_zyx_euler_angles(moving):
    x, (roll, pitch, yaw) = moving
    p = tm3.reported_pose_3d(x, np.zeros(3), np.zeros(3))
    a = tm3.attitude(99, p)
    assert a.roll == pytest.approx(roll, abs=1e-6) and a.pitch == pytest.approx(pitch, abs=1e-6)
    assert math.remainder(a.yaw - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)
    assert (a.rollspeed, a.pitchspeed, a.yawspeed) == pytest.approx((0.1, -0.2, 0.3))
    q = tm3.attitude_quaternion(99, p)
    want = quaternion_from_euler(roll, pitch, yaw)
    got = np.array([q.q1, q.q2, q.q3, q.q4])
    assert min(np.max(np.abs(got - want)), np.max(np.abs(got + want))) < 1e-6


def test_the_gps_error_moves_the_reported_position_only(moving):
    x, _ = moving
    p = tm3.reported_pose_3d(x, np.array([1.5, -2.0, 0.75]), np.zeros(3))
    assert (p.north_m, p.east_m, p.up_m) == pytest.approx((32.5, -24.5, 13.0))
    assert (p.v_north_m_s, p.v_east_m_s, p.v_up_m_s) == pytest.approx((3.0, -4.0, 1.5))
