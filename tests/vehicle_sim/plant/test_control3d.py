"""The 3-D inner loops on the quad3d model, in process: hover equilibrium, cruise at the speed limits, heading,
the tilt a steady wind needs (closed form), ground contact and lift-off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle_sim.model.quad3d import DEFAULT_PARAMS as P
from vehicle_sim.model.quad3d import hover_state
from vehicle_sim.model.rotation import euler_from_quaternion
from vehicle_sim.plant.control3d import SP3, hold_setpoint_3d
from vehicle_sim.plant.physics3d import Plant3D

BLOCK_S = 0.02


def _fly(plant: Plant3D, c: np.ndarray, seconds: float) -> list[np.ndarray]:
    return [plant.advance(c).copy() for _ in range(int(round(seconds / BLOCK_S)))]


def _setpoint(
    x: np.ndarray, n: float, e: float, u: float, yaw: float, v_h: float = 5.0, v_up: float = 2.5, v_dn: float = 1.5
) -> np.ndarray:
    c = hold_setpoint_3d(x, yaw)
    c[SP3["n_sp_m"]], c[SP3["e_sp_m"]], c[SP3["u_sp_m"]] = n, e, u
    c[SP3["v_max_h_m_s"]], c[SP3["v_max_up_m_s"]], c[SP3["v_max_dn_m_s"]] = v_h, v_up, v_dn
    c[SP3["enable"]] = 1.0
    return c


def _airborne(n=0.0, e=0.0, u=10.0, yaw=0.0) -> Plant3D:
    plant = Plant3D()
    plant.set_state(hover_state(n, e, u, yaw))
    return plant


@pytest.mark.parametrize("yaw", [0.0, 2.0, -3.0])
def test_hover_at_the_setpoint_is_an_equilibrium(yaw):
    plant = _airborne(3.0, -4.0, 12.0, yaw)
    x0 = plant.state
    x = _fly(plant, _setpoint(x0, 3.0, -4.0, 12.0, yaw), 3.0)[-1]
    assert np.max(np.abs(x[:6] - x0[:6])) < 1e-6
    assert abs(math.remainder(float(euler_from_quaternion(x[6:10])[2]) - yaw, 2 * math.pi)) < 1e-6


def test_a_far_target_is_flown_at_the_horizontal_limit_and_reached():
    plant = _airborne()
    traj = np.array(_fly(plant, _setpoint(plant.state, 80.0, 60.0, 10.0, 0.5, v_h=4.0), 40.0))
    speed = np.hypot(traj[:, 3], traj[:, 4])
    assert 3.9 < np.max(speed) < 4.1  # saturated at the limit, not beyond
    # direction kept: the cruise is along the line to the target
    mid = traj[int(10 / BLOCK_S)]
    assert abs(math.atan2(mid[4], mid[3]) - math.atan2(60.0, 80.0)) < math.radians(2)
    assert np.linalg.norm(traj[-1, :3] - [80.0, 60.0, 10.0]) < 0.05
    assert abs(math.remainder(float(euler_from_quaternion(traj[-1, 6:10])[2]) - 0.5, 2 * math.pi)) < math.radians(1)


@pytest.mark.parametrize("target_up, limit, index", [(40.0, 2.5, "v_up"), (2.0, 1.5, "v_dn")])
def test_climbs_and_descents_keep_their_limits(target_up, limit, index):
    plant = _airborne(u=20.0)
    traj = np.array(_fly(plant, _setpoint(plant.state, 0.0, 0.0, target_up, 0.0), 25.0))
    assert abs(np.max(np.abs(traj[:, 5])) - limit) < 0.05 * limit
    assert abs(traj[-1, 2] - target_up) < 0.05


@pytest.mark.parametrize("wind", [(4.0, 0.0), (0.0, -6.0), (3.0, 3.0)])
def test_a_steady_wind_is_held_against_at_the_tilt_its_drag_needs(wind):
    """Hovering in a steady wind w the rotors must cancel the drag c w: the thrust leans into the wind by
    atan(c |w| / (m g)), its horizontal part exactly -c w."""
    plant = _airborne()
    c = _setpoint(plant.state, 0.0, 0.0, 10.0, 0.0)
    c[SP3["wind_n_m_s"]], c[SP3["wind_e_m_s"]] = wind
    x = _fly(plant, c, 20.0)[-1]
    roll, pitch, _ = (float(a) for a in euler_from_quaternion(x[6:10]))
    tilt = math.acos(math.cos(roll) * math.cos(pitch))
    expected = math.atan(P.drag_n_s_m * math.hypot(*wind) / (P.mass_kg * P.gravity_m_s2))
    assert abs(tilt - expected) < 0.03 * expected
    # leaning into the wind: facing north, a wind toward north needs the nose up, one toward east a left roll
    assert math.copysign(1, -pitch) == math.copysign(1, -wind[0]) or wind[0] == 0.0
    assert math.copysign(1, roll) == math.copysign(1, -wind[1]) or wind[1] == 0.0
    assert np.max(np.abs(x[3:6])) < 1e-3  # still
    assert np.hypot(x[0], x[1]) < 0.5  # a P loop without integrator: a small, steady offset downwind


def test_on_the_ground_idle_it_rests_and_lifts_off_when_driven():
    plant = Plant3D()
    idle = hold_setpoint_3d(plant.state, 0.0)
    rest = _fly(plant, idle, 2.0)[-1]
    assert rest[2] == 0.0 and np.all(rest[3:6] == 0.0) and plant.on_ground
    traj = np.array(_fly(plant, _setpoint(plant.state, 0.0, 0.0, 5.0, 0.0), 8.0))
    assert not plant.on_ground and abs(traj[-1, 2] - 5.0) < 0.05
    assert np.max(np.abs(traj[:, :2])) < 0.05  # straight up
