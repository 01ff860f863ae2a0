"""What the autopilot reads of each model's state: position, tilt, heading, against the rotation conventions."""

from __future__ import annotations

import math

import numpy as np

from vehicle_sim.autopilot.kinematics import PLANAR, QUAD3D, yaw_of_quaternion
from vehicle_sim.model.quad3d import hover_state
from vehicle_sim.model.rotation import euler_from_quaternion, quaternion_from_euler


def test_the_scalar_yaw_is_the_zyx_yaw_at_any_scale():
    rng = np.random.default_rng(0)
    for _ in range(500):
        q = quaternion_from_euler(rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3.1, 3.1))
        q = q * rng.uniform(0.5, 2.0)
        assert abs(math.remainder(yaw_of_quaternion(q) - float(euler_from_quaternion(q)[2]), 2 * math.pi)) < 1e-12


def test_quad3d_position_tilt_and_heading():
    x = hover_state(12.0, -7.0, 30.0, 2.0)
    x[6:10] = quaternion_from_euler(0.3, -0.4, 2.0)
    assert QUAD3D.position(x) == (12.0, -7.0, 30.0)
    assert abs(QUAD3D.tilt_rad(x) - math.acos(math.cos(0.3) * math.cos(-0.4))) < 1e-12  # thrust axis from vertical
    assert abs(QUAD3D.yaw_rad(x) - 2.0) < 1e-12
    assert not QUAD3D.planar


def test_planar_lives_on_the_east_axis():
    x = np.array([1.5, 2.0, 2 * math.pi + 0.25, 0, 0, 0, 0, 0])
    assert PLANAR.position(x) == (0.0, 1.5, 2.0)
    assert abs(PLANAR.tilt_rad(x) - 0.25) < 1e-12 and PLANAR.yaw_rad(x) == 0.0 and PLANAR.planar
