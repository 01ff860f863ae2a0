"""The 3-D vehicle (``model="quad3d"``) in process, with the real autopilot, plant, wind and endpoint: a mission
with a yawed waypoint, a leg facing its direction of travel, a vertical leg and two laps by DO_JUMP, in wind;
the circular fence in three dimensions; off-axis locations accepted by the 3-D vehicle only."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.autopilot import ItemReached, StatusText
from vehicle_sim.autopilot.mission_store import validate_item
from vehicle_sim.model.rotation import euler_from_quaternion
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, deg_to_e7, global_from_offsets, offsets_from_home_m
from vehicle_sim.protocol.mission_item import MissionItem, home_item

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def located(
    seq: int,
    north_m: float,
    east_m: float,
    up_m: float,
    command: int = M.MAV_CMD_NAV_WAYPOINT,
    yaw_deg: float = math.nan,
) -> MissionItem:
    lat, lon = global_from_offsets(north_m, east_m, DEFAULT_HOME)
    return MissionItem(
        seq, REL, command, 0, 1, 0.0, 0.0, 0.0, yaw_deg, deg_to_e7(float(lat)), deg_to_e7(float(lon)), up_m
    )


def plain(seq: int, command: int, p1: float = 0.0, p2: float = 0.0, z: float = 0.0) -> MissionItem:
    return MissionItem(seq, REL, command, 0, 1, p1, p2, 0.0, 0.0, 0, 0, z)


class Recorder:
    """Keeps the autopilot's events with the true state at the tick each was raised (a spy on the event flush)."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle.v
        self.events: list[tuple[object, np.ndarray]] = []
        self.states: list[np.ndarray] = []
        flush = self.v.flush_events

        def spy() -> None:
            self.events.extend((e, self.v.plant.state) for e in self.v.ap.events)
            flush()

        self.v.flush_events = spy

    def step(self, seconds: float, until=None) -> bool:
        for _ in range(int(round(seconds / self.v.cfg.block_s))):
            self.v.step()
            self.states.append(self.v.plant.state)
            if until is not None and until():
                return True
        return until is None

    def reached(self) -> list[tuple[int, np.ndarray]]:
        return [(e.seq, x) for e, x in self.events if isinstance(e, ItemReached)]

    def texts(self) -> list[str]:
        return [e.text for e, _ in self.events if isinstance(e, StatusText)]


def yaw_of(x: np.ndarray) -> float:
    return float(euler_from_quaternion(x[6:10])[2])


def test_a_two_lap_mission_with_heading_and_a_vertical_leg_in_wind(vehicle):
    v = vehicle(model="quad3d", wind_m_s=3.0, gust_m_s=1.0, gps_noise_m=1.0, seed=7)
    items = (
        home_item(DEFAULT_HOME),
        plain(1, M.MAV_CMD_NAV_TAKEOFF, z=10.0),
        located(2, 50.0, 0.0, 15.0, yaw_deg=180.0),  # fly north facing south
        located(3, 50.0, 40.0, 15.0),  # no heading: face the direction of travel (east)
        located(4, 50.0, 40.0, 35.0),  # vertical leg
        plain(5, M.MAV_CMD_DO_JUMP, p1=2, p2=1),
        plain(6, M.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    )
    rec = Recorder(v)
    v.v.ap.new_mission(items, 1)
    assert v.v.ap.set_mode(3) == M.MAV_RESULT_ACCEPTED  # AUTO
    assert v.v.ap.arm() == M.MAV_RESULT_ACCEPTED
    assert rec.step(400.0, until=lambda: not v.v.ap.armed)
    reached = rec.reached()
    assert [seq for seq, _ in reached] == [1, 2, 3, 4, 5, 2, 3, 4, 5, 6]
    radius_m = v.v.params["WPNAV_RADIUS"] / 100.0
    for seq, x in reached:
        item = items[seq]
        if item.command == M.MAV_CMD_NAV_WAYPOINT:
            north, east = offsets_from_home_m(item.lat_deg, item.lon_deg, DEFAULT_HOME)
            assert np.linalg.norm(x[:3] - [float(north), float(east), item.z]) <= radius_m + 1e-6, (seq, x[:3])
        if seq == 2:
            assert abs(math.remainder(yaw_of(x) - math.pi, 2 * math.pi)) < math.radians(5)
    states = np.array(rec.states)
    # on the east leg, half-way, the nose points east
    east_leg = np.flatnonzero(
        (np.abs(states[:, 0] - 50.0) < 3.0) & (np.abs(states[:, 1] - 20.0) < 1.0) & (np.abs(states[:, 2] - 15.0) < 1.0)
    )
    assert east_leg.size > 0
    assert all(abs(math.remainder(yaw_of(x) - math.pi / 2, 2 * math.pi)) < math.radians(5) for x in states[east_leg])
    # the vertical leg (climbing in the column) keeps the heading and the climb limit
    vertical = np.flatnonzero(
        (np.hypot(states[:, 0] - 50.0, states[:, 1] - 40.0) < 1.5)
        & (states[:, 2] > 17.0)
        & (states[:, 2] < 33.0)
        & (states[:, 5] > 0.5)
    )
    assert vertical.size > 0
    assert np.max(states[vertical, 5]) <= v.v.params["WPNAV_SPEED_UP"] / 100.0 * 1.05
    for lap in np.split(vertical, np.flatnonzero(np.diff(vertical) > 1) + 1):  # the heading it arrived with
        yaws = np.unwrap([yaw_of(x) for x in states[lap]])
        assert np.ptp(yaws) < math.radians(1) and abs(math.remainder(yaws[0] - math.pi / 2, 2 * math.pi)) < 0.5
    end = states[-1]
    assert end[2] == 0.0 and np.hypot(end[0], end[1]) < 1.5  # RTL landed at home
    assert "Land complete" in rec.texts()


def test_the_circular_fence_counts_north_too(vehicle):
    v = vehicle(model="quad3d", params={"FENCE_RADIUS": 30.0, "FENCE_ENABLE": 1})
    items = (
        home_item(DEFAULT_HOME),
        plain(1, M.MAV_CMD_NAV_TAKEOFF, z=10.0),
        located(2, 60.0, 0.0, 10.0),
        plain(3, M.MAV_CMD_NAV_LAND),
    )
    rec = Recorder(v)
    v.v.ap.new_mission(items, 1)
    v.v.ap.set_mode(3)
    v.v.ap.arm()
    assert rec.step(200.0, until=lambda: not v.v.ap.armed)
    states = np.array(rec.states)
    assert "Fence breach: circle, RTL" in rec.texts()
    assert np.max(states[:, 0]) < 40.0  # turned back soon after 30 m north
    assert 2 not in [seq for seq, _ in rec.reached()]
    assert np.hypot(states[-1, 0], states[-1, 1]) < 1.5


@pytest.mark.parametrize("planar, accepted", [(True, False), (False, True)])
def test_locations_off_the_east_axis_are_for_the_3d_vehicle_only(planar, accepted):
    result, reason = validate_item(located(1, 25.0, 10.0, 5.0), 2, DEFAULT_HOME, planar=planar)
    assert (result == M.MAV_MISSION_ACCEPTED) == accepted, reason


def test_guided_targets_fly_north_too(vehicle):
    """SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED through the real dispatcher: the 3-D vehicle keeps the north."""
    v = vehicle(model="quad3d")
    st = v.station()
    ap = v.v.ap
    assert ap.set_mode(4) == M.MAV_RESULT_ACCEPTED and ap.arm() == M.MAV_RESULT_ACCEPTED  # GUIDED
    assert ap.takeoff(10.0) == M.MAV_RESULT_ACCEPTED
    assert v.fly_until(lambda: ap.z > 9.0, 30.0, st=st)
    lat, lon = global_from_offsets(40.0, -15.0, DEFAULT_HOME)
    mask_pos = 0b110111111000  # position only
    st.send(
        M.MAVLink_set_position_target_global_int_message(
            0, 1, 1, REL, mask_pos, deg_to_e7(float(lat)), deg_to_e7(float(lon)), 12.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    assert v.fly_until(lambda: math.dist((ap.n, ap.y, ap.z), (40.0, -15.0, 12.0)) < 0.3, 60.0, st=st)
    st.send(
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, M.MAV_FRAME_LOCAL_OFFSET_NED, mask_pos, -10.0, 5.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    assert v.fly_until(lambda: math.dist((ap.n, ap.y, ap.z), (30.0, -10.0, 15.0)) < 0.3, 60.0, st=st)
    mask_vel = 0b110111000111  # velocity only
    for _ in range(3):  # a velocity target lasts 3 s (ArduCopter): a ground station streams it
        st.send(
            M.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask_vel, 0, 0, 0, 2.0, 0.0, 0.0, 0, 0, 0, 0, 0
            )
        )
        v.fly_until(lambda: False, 2.0, st=st)  # (the Iris yaws slowly: a 150 degree turn takes about 3.5 s)
    x = v.v.plant.state
    assert abs(x[3] - 2.0) < 0.1 and abs(x[4]) < 0.1 and abs(x[5]) < 0.1  # flying north at 2 m/s, level
    assert abs(math.remainder(yaw_of(x), 2 * math.pi)) < math.radians(5)  # facing where it goes
