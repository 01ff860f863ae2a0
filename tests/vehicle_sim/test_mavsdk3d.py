"""MAVSDK (the PyPI ``mavsdk`` 4.x native binding) as a ground station of the 3-D vehicle: it imports a 3-D mission
file written by the ground station (Mission Planner's QGC WPL 110, with home at item 0 as ArduPilot stores it),
connects, uploads it, arms, starts it and follows it to the end; a pymavlink observer on a second port sees the
vehicle fly through every waypoint and land.

MAVSDK's high-level Mission plugin is not used: against an ArduPilot autopilot (this vehicle says it is one) its
first item lands in seq 0, which ArduPilot, and this SITL, keep as home (ArduPilot/ardupilot#1379); MissionRaw
uploads the items as written."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from groundstation.mission.files import write_mission
from groundstation.mission.items import Mission
from tests.vehicle_sim.peer import HOME_ALT, HOME_LAT, HOME_LON, recv
from vehicle_sim.protocol.geodesy import Home, deg_to_e7, global_from_offsets
from vehicle_sim.protocol.mission_item import MissionItem, home_item

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402

pytestmark = pytest.mark.slow
HOME = Home(HOME_LAT, HOME_LON, HOME_ALT)
WAYPOINTS = ((30.0, 0.0, 10.0), (30.0, 25.0, 10.0), (30.0, 25.0, 20.0), (0.0, 0.0, 15.0))
"""North, east, up of home: out, across, straight up, back over home."""
REL = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def write_3d_mission(path):
    items = [home_item(HOME), MissionItem(0, REL, 22, 0, 1, 0, 0, 0, math.nan, 0, 0, 8.0)]
    for n, e, u in WAYPOINTS:
        lat, lon = global_from_offsets(n, e, HOME)
        items.append(MissionItem(0, REL, 16, 0, 1, 0, 0, 0, math.nan, deg_to_e7(float(lat)), deg_to_e7(float(lon)), u))
    items.append(MissionItem(0, REL, 21, 0, 1, 0, 0, 0, math.nan, deg_to_e7(HOME_LAT), deg_to_e7(HOME_LON), 0.0))
    write_mission(path, Mission.from_items(items))
    return path


def test_mavsdk_uploads_and_flies_a_3d_mission(sitl, tmp_path):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--model", "quad3d", "--param", "DISARM_DELAY=0", speedup="10")
    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    with mavsdk.Mavsdk(config) as m:
        assert m.add_any_connection(f"udpout://127.0.0.1:{s.ports()[1]}") == mavsdk.ConnectionResult.SUCCESS
        system = m.first_autopilot(timeout_s=30.0)
        assert system is not None
        mission, action = MissionRaw(system), Action(system)
        imported = mission.import_mission_planner_mission(str(write_3d_mission(tmp_path / "m.waypoints")))
        assert [i.command for i in imported.mission_items][-len(WAYPOINTS) - 2 :] == [22] + [16] * len(WAYPOINTS) + [21]
        mission.upload_mission(imported.mission_items)
        action.arm()
        mission.start_mission()
        track = []
        deadline = time.monotonic() + 120.0
        while not mission.is_mission_finished():
            assert time.monotonic() < deadline, mission.mission_progress()
            p = recv(s.gcs, "LOCAL_POSITION_NED", timeout=5.0)
            if p is not None:
                track.append((p.x, p.y, -p.z))
        progress = mission.mission_progress()
        assert progress.current == progress.total
    assert recv(s.gcs, "HEARTBEAT", lambda h: not h.base_mode & 128, timeout=60.0) is not None  # landed, disarmed
    track = np.array(track)
    radius_m = 2.0  # the 3-D vehicle's WPNAV_RADIUS
    for w in WAYPOINTS:
        assert np.min(np.linalg.norm(track - np.array(w), axis=1)) <= radius_m + 0.5, w
