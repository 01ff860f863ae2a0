"""``gcs fly FILE`` on mission files other tools wrote: the bundled SITL starts at the file's home with the vehicle
the file names, a .plan's fence and rally points go up with it, and what cannot be flown is one line, exit 2,
no telemetry log left behind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from groundstation.mission.files import read_mission_file, write_mission
from groundstation.wire.tlog import read_tlog
from tests.groundstation.gcs_process import run_gcs
from tests.groundstation.mavlink.test_fence_rally_transfer import FENCE, RALLY, _plan_mission

DATA = Path(__file__).resolve().parents[2] / "data" / "missions"
QGC_PLAN = DATA / "mavsdk" / "qgroundcontrol_sample.plan"


def fly(*args: str, cwd: Path) -> tuple[int, dict, str]:
    proc = run_gcs("fly", *args, "--speedup", "30", "--json", "--quiet", cwd=cwd, timeout=300)
    return proc.returncode, json.loads(proc.stdout) if proc.stdout.strip() else {}, proc.stderr


def first_home(tlog: Path) -> tuple[float, float]:
    """Latitude, longitude (deg) of the vehicle's first HOME_POSITION in a telemetry log."""
    for _, msg in read_tlog(tlog):
        if msg.get_type() == "HOME_POSITION" and msg.get_srcSystem() == 1:
            return msg.latitude / 1e7, msg.longitude / 1e7
    raise AssertionError(f"no HOME_POSITION in {tlog}")


@pytest.mark.slow
def test_a_qgroundcontrol_plan_flies_from_its_planned_home_on_the_3d_vehicle(tmp_path):
    status, report, stderr = fly(str(QGC_PLAN), "--tlog", "flight.tlog", cwd=tmp_path)
    assert status == 0, stderr
    assert report["completed"] and report["all_reached"] and report["verified"]
    planned = json.loads(QGC_PLAN.read_text())["mission"]["plannedHomePosition"]
    lat, lon = first_home(tmp_path / "flight.tlog")
    assert abs(lat - planned[0]) < 1e-5 and abs(lon - planned[1]) < 1e-5
    assert all(w.get("north_m") is not None for w in report["waypoints"] if "y_m" in w)  # the 3-D vehicle
    assert "zeroed (MAV_FRAME_MISSION item)" in stderr  # the lenient reading's notes are printed


@pytest.mark.slow
def test_a_wpl_file_from_ardupilots_autotest_flies_every_item(tmp_path):
    status, report, stderr = fly(str(DATA / "ardupilot" / "aux_functions.txt"), cwd=tmp_path)
    assert status == 0, stderr
    assert report["completed"] and report["all_reached"]
    takeoff = report["waypoints"][0]
    # climbed where it stood, to within WPNAV_RADIUS (2 m) of its altitude (33 m when scored by its lat/lon)
    assert takeoff["command"] == "MAV_CMD_NAV_TAKEOFF" and takeoff["closest_m"] < 3.0


@pytest.mark.slow
def test_a_fenced_plan_sends_mission_fence_and_rally_to_a_connected_vehicle(sitl_factory, tmp_path):
    sitl = sitl_factory("--model", "quad3d", links=2)
    plan = tmp_path / "fenced.plan"
    write_mission(plan, _plan_mission(), FENCE, RALLY)
    status, report, stderr = fly(str(plan), "--connect", sitl.url_for(0), cwd=tmp_path)
    assert status == 0, stderr
    assert report["completed"] and report["all_reached"]
    back = tmp_path / "back.plan"
    down = run_gcs("download", "--connect", sitl.url_for(1), "--out", str(back))
    assert down.returncode == 0, down.stderr
    got = read_mission_file(back)
    assert got.fence == FENCE and got.rally == RALLY


def test_a_plane_plan_is_refused_in_one_line_and_leaves_no_tlog(tmp_path):
    doc = json.loads(QGC_PLAN.read_text())
    doc["mission"]["vehicleType"] = 1  # MAV_TYPE_FIXED_WING
    plane = tmp_path / "plane.plan"
    plane.write_text(json.dumps(doc))
    status, failure, stderr = fly(str(plane), cwd=tmp_path)
    assert status == 2 and failure["exit_status"] == 2
    assert stderr.strip().splitlines() == [f"gcs: error: {failure['error']}"]
    assert failure["error"].startswith(f"{plane}: a plane mission") and "gcs upload" in failure["error"]
    assert list(tmp_path.glob("*.tlog")) == []


def test_a_plan_far_from_the_vehicles_home_is_refused_before_upload(tmp_path):
    status, failure, stderr = fly(str(QGC_PLAN), "--home=42.3601,-71.0942,10", cwd=tmp_path)
    assert status == 2, stderr
    assert failure["error"].startswith(f"{QGC_PLAN}: planned for a home 6,584.") and "km from the vehicle" in stderr
    assert list(tmp_path.glob("*.tlog")) == []


def test_home_is_an_option_of_the_bundled_sitl_only(tmp_path):
    status, failure, _ = fly(
        str(QGC_PLAN), "--home=47.3977,8.5456,488", "--connect", "udpout:127.0.0.1:9", cwd=tmp_path
    )
    assert status == 2 and "--home places the bundled SITL" in failure["error"]
    status, failure, _ = fly(str(QGC_PLAN), "--home=95,0,0", cwd=tmp_path)
    assert status == 2 and "--home" in failure["error"]
