"""Mission files exchanged with MAVProxy (a real second ground station) through the real SITL:
a gcs .waypoints file goes up with `wp load`, comes back with `wp save`, and gcs reads the result."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mavlink.link import Link
from groundstation.mission.files import as_qgc_writes, read_mission, write_mission
from groundstation.mission.items import Mission, MissionOptions, mission_differences, subgoals_to_mission
from vehicle_sim.protocol.mission_item import float32


def learned_mission() -> Mission:
    goals = [
        Subgoal(-1.234567, 1.05, 0.0, 0.3),
        Subgoal(1.5, 1.25, 0.05, 0.3),
        Subgoal(1.5, 2.0, math.pi, 0.2),
        Subgoal(-1.5, 2.0, -0.7, 0.2),
        Subgoal(0.3333333, 1.5, 0.0, 0.1),
    ]
    return subgoals_to_mission(goals, [0, 1, 2, 3, 4, 0], options=MissionOptions(cruise_speed_m_s=0.6))


def assert_same_at_mavproxy_precision(ours: Mission, saved: Mission) -> None:
    """The vehicle keeps params as float32, and MAVProxy's writer is '%f': 6 decimals for params, altitudes and
    lat/lon degrees (x/y within 5 units of 1e-7 degree)."""
    assert len(saved) == len(ours)
    for a, b in zip(ours.items[1:], saved.items[1:], strict=True):
        assert (a.seq, a.frame, a.command, a.autocontinue) == (b.seq, b.frame, b.command, b.autocontinue)
        for pa, pb in zip((*a.params, a.z), (*b.params, b.z), strict=True):
            assert pb == pytest.approx(float32(pa), abs=5.01e-7)
        assert abs(a.x - b.x) <= 5 and abs(a.y - b.y) <= 5


@pytest.fixture
def sitl(sitl_factory):  # noqa: ANN001, ANN201
    """Real time: no flight here, and MAVProxy then sees telemetry at the rates a real vehicle sends."""
    return sitl_factory(links=2, speedup="1")


def test_gcs_file_loads_in_mavproxy_and_its_save_loads_in_gcs(sitl, mavproxy, tmp_path: Path) -> None:  # noqa: ANN001
    mission = learned_mission()
    ours = tmp_path / "learned.waypoints"
    write_mission(ours, mission)

    proxy = mavproxy(sitl.url_for(1))
    proxy.wait_for("online system 1")
    proxy.send(f"wp load {ours}")
    proxy.wait_for(f"Loaded {len(mission)} waypoints in")
    proxy.wait_for("MISSION_ACK: TYPE_MISSION: ACCEPTED")

    # What MAVProxy put on the vehicle is exactly our mission (x/y integers included).
    with Link.connect(sitl.url, timeout_s=20) as link:
        on_vehicle = mc.download(link).mission
    assert mission_differences(mission, on_vehicle) == []

    saved = tmp_path / "saved_by_mavproxy.txt"
    proxy.send(f"wp save {saved}")
    proxy.wait_for(f"Saved {len(mission)} waypoints to {saved}")
    assert_same_at_mavproxy_precision(mission, read_mission(saved))


def test_mission_uploaded_by_gcs_is_saved_by_mavproxy(sitl, mavproxy, tmp_path: Path) -> None:  # noqa: ANN001
    mission = learned_mission()
    with Link.connect(sitl.url, timeout_s=20) as link:
        assert mc.upload(link, mission).verified
    proxy = mavproxy(sitl.url_for(1))
    proxy.wait_for("online system 1")
    saved = tmp_path / "way.txt"
    proxy.send(f"wp save {saved}")
    proxy.wait_for(f"Saved {len(mission)} waypoints to {saved}")
    got = read_mission(saved)
    assert_same_at_mavproxy_precision(mission, got)
    # and gcs writes it back out as a QGroundControl plan that round-trips exactly
    plan = tmp_path / "from_mavproxy.plan"
    write_mission(plan, got)
    assert read_mission(plan).items[1:] == as_qgc_writes(got).items[1:]
