"""A .plan with a geofence and rally points: ``gcs upload`` sends all three mission types to the real SITL,
``gcs download`` brings them back, and the vehicle enforces the polygon it stored."""

from __future__ import annotations

import json
import math
from pathlib import Path

from groundstation.mavlink.link import Link
from groundstation.mavlink.mission_client import (
    MissionRejectedByVehicle,
    download_fence,
    download_rally,
    upload_fence,
    upload_plan_items,
)
from groundstation.mission.files import read_mission_file, write_mission
from groundstation.mission.items import Mission
from tests.groundstation.gcs_process import run_gcs
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, deg_to_e7, global_from_offsets
from vehicle_sim.protocol.geofence import MISSION_TYPE_FENCE, Circle, Fence, Polygon, RallyPoint, fence_items
from vehicle_sim.protocol.mission_item import MissionItem, home_item


def _ll(north_m: float, east_m: float) -> tuple[float, float]:
    lat, lon = global_from_offsets(north_m, east_m, DEFAULT_HOME)
    return deg_to_e7(float(lat)) / 1e7, deg_to_e7(float(lon)) / 1e7  # on MAVLink's 1e-7 degree grid


def _plan_mission() -> Mission:
    lat, lon = _ll(0.0, 3.0)
    return Mission.from_items(
        [
            home_item(DEFAULT_HOME),
            MissionItem(0, 3, 22, 0, 1, 0, 0, 0, math.nan, 0, 0, 1.5),
            MissionItem(0, 3, 16, 0, 1, 0, 0.1, 0, math.nan, deg_to_e7(lat), deg_to_e7(lon), 1.5),
            MissionItem(0, 3, 21, 0, 1, 0, 0, 0, 0, 0, 0, 0.0),
        ]
    )


FENCE = Fence(
    (Polygon((_ll(-1, -2), _ll(-1, 8), _ll(1, 8), _ll(1, -2)), True), Polygon((_ll(-1, 5), _ll(1, 5), _ll(0, 6)), False)),
    (Circle(*_ll(0, 0), 9.0, True),),
)  # fmt: skip
RALLY = (RallyPoint(*_ll(0.0, -1.5), 2.0),)


def test_a_plan_uploads_mission_fence_and_rally_and_downloads_them(sitl, tmp_path: Path):
    plan = tmp_path / "fenced.plan"
    write_mission(plan, _plan_mission(), FENCE, RALLY)
    up = run_gcs("upload", str(plan), "--connect", sitl.url, "--json")
    assert up.returncode == 0, up.stderr
    out = json.loads(up.stdout)
    assert (out["items"], out["fence_items"], out["rally_points"], out["verified"]) == (4, 8, 1, True)
    back = tmp_path / "back.plan"
    down = run_gcs("download", "--connect", sitl.url, "--out", str(back), "--json")
    assert down.returncode == 0, down.stderr
    assert (json.loads(down.stdout)["fence_zones"], json.loads(down.stdout)["rally_points"]) == (3, 1)
    got = read_mission_file(back)
    assert got.fence == FENCE and got.rally == RALLY
    assert [(i.command, i.x, i.y) for i in got.mission.items[1:]] == [
        (i.command, i.x, i.y) for i in _plan_mission().items[1:]
    ]
    # a mission whose waypoint lies in the exclusion triangle is refused before upload, naming it
    inside = tmp_path / "inside.plan"
    lat, lon = _ll(0.2, 5.5)
    m = _plan_mission()
    items = list(m.items)
    items[2] = MissionItem(2, 3, 16, 0, 1, 0, 0.1, 0, math.nan, deg_to_e7(lat), deg_to_e7(lon), 1.5)
    write_mission(inside, Mission(tuple(items)), FENCE, RALLY)
    refused = run_gcs("upload", str(inside), "--connect", sitl.url)
    assert refused.returncode == 2, refused.stderr
    assert "item 2 (MAV_CMD_NAV_WAYPOINT): outside the geofence's exclusion polygon 2" in refused.stderr
    # an empty fence clears the vehicle's
    empty = tmp_path / "empty.plan"
    write_mission(empty, _plan_mission())
    assert run_gcs("upload", str(empty), "--connect", sitl.url).returncode == 0
    with Link.connect(sitl.url, timeout_s=20) as link:
        assert download_fence(link) == Fence() and download_rally(link) == ()


def test_fence_uploads_the_vehicle_refuses(sitl):
    with Link.connect(sitl.url, timeout_s=20) as link:
        upload_fence(link, FENCE)
        short = fence_items(FENCE)[:3]  # a 4-vertex polygon cut after 3 vertices: incomplete
        try:
            upload_plan_items(link, short, MISSION_TYPE_FENCE)
        except MissionRejectedByVehicle as exc:
            assert exc.result == 1 and "MAV_MISSION_ERROR" in str(exc)  # ArduPilot's answer to an incomplete set
        else:
            raise AssertionError("an incomplete polygon was accepted")
        assert download_fence(link) == FENCE  # the stored fence is untouched
        bad_radius = [i for i in fence_items(FENCE) if i.command == 5003][0]
        bad = MissionItem(0, bad_radius.frame, 5003, 0, 1, -5.0, 0, 0, 0, bad_radius.x, bad_radius.y, 0.0, 1)
        try:
            upload_plan_items(link, [bad], MISSION_TYPE_FENCE)
        except MissionRejectedByVehicle as exc:
            assert "INVALID_PARAM1" in str(exc)
        else:
            raise AssertionError("a negative radius was accepted")
