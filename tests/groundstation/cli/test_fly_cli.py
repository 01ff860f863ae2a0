"""`gcs fly`, `upload`, `download`, `review`, `record` through the command line, against the real SITL."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from groundstation.flight.log import flightlog_from_tlog
from groundstation.mission.files import read_mission
from groundstation.wire.tlog import read_tlog
from tests.groundstation.gcs_process import run_gcs

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def gcs(*args: str, cwd: Path | None = None, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return run_gcs(*args, cwd=cwd, timeout=timeout)


def chunks(rrd: Path) -> dict:
    return {c.entity_path: c.to_record_batch() for c in RrdReader(rrd).stream()}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["square", "cluttered", "flip"])
def test_fly_a_demonstration_reaches_every_subgoal(tmp_path, name):
    tlog, rrd = tmp_path / "flight.tlog", tmp_path / "flight.rrd"
    proc = gcs(
        "fly",
        str(MISSIONS / f"{name}.csv"),
        "--speedup",
        "40",
        "--json",
        "--tlog",
        str(tlog),
        "--rrd",
        str(rrd),
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["completed"] and out["verified"] and out["all_reached"]
    assert all(w["reached"] for w in out["waypoints"])
    assert all(s["reached"] for s in out["subgoals"])
    assert len(out["subgoals"]) == len(out["learn"]["subgoals"]) == {"square": 4, "cluttered": 4, "flip": 2}[name]
    for w in out["waypoints"]:
        if w["command"] == "MAV_CMD_NAV_WAYPOINT":
            assert w["closest_m"] < 0.15
    assert out["path_deviation"]["flight_to_demo"]["mean_m"] < 0.1
    assert out["files"] == {"tlog": str(tlog), "rrd": str(rrd)}
    # the telemetry log is a real tlog with both directions in it
    log = flightlog_from_tlog(str(tlog))
    assert log.sysid == 1 and log.mission is not None and len(log.mission) == out["mission_items"]
    assert log.reached_seqs >= set(range(1, out["mission_items"]))
    # the mission is started as ArduCopter accepts it: MISSION_START with first = last = 0 (it denies others)
    starts = [(m.param1, m.param2) for _, m in read_tlog(tlog) if m.get_type() == "COMMAND_LONG" and m.command == 300]
    assert starts == [(0.0, 0.0)]
    # the recording has the demonstration, the subgoals, the mission and the flight
    ch = chunks(rrd)
    for entity in (
        "/plane/demo/observations",
        "/plane/subgoals",
        "/plane/mission",
        "/plane/flight/path",
        "/plane/flight/body",
        "/telemetry/altitude_m",
        "/telemetry/roll_deg",
        "/events",
    ):
        assert entity in ch, entity
    assert len(ch["/plane/subgoals"].column("Points2D:positions").to_pylist()[0]) == len(out["subgoals"])
    if name == "flip":
        rolls = np.array([r[0] for r in ch["/telemetry/roll_deg"].column("Scalars:scalars").to_pylist()])
        assert np.max(np.abs(rolls)) > 170  # the flip is in the recording


@pytest.mark.slow
def test_fly_a_mission_file_and_the_human_report(tmp_path):
    mission = tmp_path / "square.waypoints"
    assert gcs("learn", str(MISSIONS / "square.csv"), "--out", str(mission)).returncode == 0
    proc = gcs("fly", str(mission), "--speedup", "40", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "flight completed" in proc.stdout
    assert "NO " not in proc.stdout
    assert "mission started" in proc.stderr  # progress is shown while it flies
    tlogs = list(tmp_path.glob("square-*.tlog"))
    assert len(tlogs) == 1, "a default, timestamped telemetry log is left behind"


def last_line(text: str) -> str:
    return text.strip().splitlines()[-1]


@pytest.mark.slow
def test_fly_refuses_a_mission_outside_the_vehicles_fence(tmp_path):
    """The vehicle's FENCE_ALT_MAX (6 m) is read before upload; an 8 m takeoff is refused, nothing uploaded."""
    proc = gcs("fly", str(MISSIONS / "square.csv"), "--speedup", "40", "--takeoff-alt", "8", cwd=tmp_path)
    assert proc.returncode == 2
    assert last_line(proc.stderr).startswith("gcs: error: mission rejected: item 1 (MAV_CMD_NAV_TAKEOFF)")
    assert "fence ceiling 6.000 m" in proc.stderr


def test_fly_refuses_a_flight_number_a_planar_demonstration_or_mission_lacks(tmp_path):
    mission = tmp_path / "sq.waypoints"
    assert gcs("learn", str(MISSIONS / "square.csv"), "--out", str(mission)).returncode == 0
    for source, needle in ((MISSIONS / "square.csv", "there is no flight 3"), (mission, "a mission file has none")):
        proc = gcs("fly", str(source), "--flight", "3", "--connect", "udpout:127.0.0.1:9", cwd=tmp_path)
        assert proc.returncode == 2 and needle in last_line(proc.stderr), proc.stderr


def test_fly_to_nobody_fails_with_exit_1_not_a_hang(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    proc = gcs("fly", str(MISSIONS / "square.csv"), "--connect", f"udpout:127.0.0.1:{port}", cwd=tmp_path)
    assert proc.returncode == 1
    assert last_line(proc.stderr).startswith("gcs: error: no vehicle heartbeat")
    assert time.monotonic() - t0 < 60


def test_upload_download_and_review_of_our_own_tlog(sitl, tmp_path):
    mission = tmp_path / "flip.plan"
    assert gcs("learn", str(MISSIONS / "flip.csv"), "--out", str(mission)).returncode == 0
    up = gcs("upload", str(mission), "--connect", sitl.url, "--json")
    assert up.returncode == 0, up.stderr
    out = json.loads(up.stdout)
    assert out["items"] == len(read_mission(mission)) and out["verified"] is True and out["upload_s"] < 5
    back = tmp_path / "back.waypoints"
    down = gcs("download", "--connect", sitl.url, "--out", str(back), "--json")
    assert down.returncode == 0, down.stderr
    assert json.loads(down.stdout)["items"] == out["items"]
    sent, got = read_mission(mission), read_mission(back)
    assert [(i.command, i.x, i.y) for i in sent.items[1:]] == [(i.command, i.x, i.y) for i in got.items[1:]]
    assert out["vehicle_changes"] == []  # the SITL keeps every field
    # a command the SITL does not fly is the vehicle's to refuse (a real one may fly it): its answer, status 1
    servo = tmp_path / "servo.waypoints"
    lines = back.read_text().splitlines()
    lines.insert(3, "\t".join(["2", "0", "2", "3000", "3", "0", "0", "0", "0", "0", "0", "1"]))  # VTOL transition
    servo.write_text(
        "\n".join(
            lines[:3] + [lines[3]] + ["\t".join([str(k + 3)] + row.split("\t")[1:]) for k, row in enumerate(lines[4:])]
        )
        + "\n"
    )
    refused = gcs("upload", str(servo), "--connect", sitl.url)
    assert refused.returncode == 1, refused.stderr
    assert "UNSUPPORTED" in refused.stderr and len(refused.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_review_of_a_flight_tlog_and_of_garbage(tmp_path):
    tlog = tmp_path / "f.tlog"
    assert (
        gcs(
            "fly", str(MISSIONS / "flip.csv"), "--speedup", "40", "--tlog", str(tlog), "--quiet", cwd=tmp_path
        ).returncode
        == 0
    )
    rrd = tmp_path / "review.rrd"
    proc = gcs("review", str(tlog), "--rrd", str(rrd), "--json", "--demo", str(MISSIONS / "flip.csv"))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["positions"] > 50 and out["mission_items"] == 7 and out["reached"] == list(range(1, 7))
    ch = chunks(rrd)
    assert "/plane/flight/path" in ch and "/plane/demo/path" in ch and "/plane/mission" in ch
    alt = [r[0] for r in ch["/telemetry/altitude_m"].column("Scalars:scalars").to_pylist()]
    assert max(alt) == pytest.approx(2.0, abs=0.2)
    texts = ch["/events"].column("TextLog:text").to_pylist()
    assert any("reached mission item 6" in t for t in texts)
    # a file that is not a tlog: no MAVLink in it at all, one line naming it, status 2, no recording
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(bytes(range(256)) * 20)
    proc = gcs("review", str(junk), "--rrd", str(tmp_path / "junk.rrd"), "--json")
    assert proc.returncode == 2
    assert "junk.tlog: no MAVLink messages in this file" in proc.stderr.strip()
    assert json.loads(proc.stdout)["exit_status"] == 2 and not (tmp_path / "junk.rrd").exists()
    missing = gcs("review", str(tmp_path / "nope.tlog"), "--rrd", str(tmp_path / "x.rrd"))
    assert missing.returncode == 2 and "no such telemetry log" in missing.stderr
    demo_as_log = gcs("review", str(MISSIONS / "flip.csv"), "--rrd", str(tmp_path / "x.rrd"))
    assert demo_as_log.returncode == 2 and "a demonstration, not a telemetry log" in demo_as_log.stderr
    assert not (tmp_path / "x.rrd").exists()
    # a bad or missing --demo: one line naming it, status 2, no recording
    bad_demo = tmp_path / "bad.csv"
    bad_demo.write_text("t,y,z,theta\n0,1,1,0\n0,1,1,0\n")
    for demo, needle in ((bad_demo, f"{bad_demo}:"), (tmp_path / "none.csv", "no such demonstration")):
        out_rrd = tmp_path / "demo.rrd"
        proc = gcs("review", str(tlog), "--rrd", str(out_rrd), "--demo", str(demo))
        assert proc.returncode == 2 and needle in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and not out_rrd.exists()


def test_record_a_carried_demonstration_and_learn_from_it(sitl_factory, tmp_path):
    sitl = sitl_factory("--carry", str(MISSIONS / "square.csv"), speedup="10")
    out = tmp_path / "recorded.csv"
    proc = gcs("record", "--connect", sitl.url, "--out", str(out), "--json", timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["stopped_by"] == "vehicle" and summary["samples"] > 300
    # the whole demonstration (15.4 s) plus part of the SITL's 2 s initial hold is recorded
    assert 15.3 <= summary["duration_s"] <= 15.4 + 2.1
    assert not (tmp_path / "recorded.csv.part").exists()
    learned = gcs("learn", str(out), "--json")
    assert learned.returncode == 0, learned.stderr
    got = json.loads(learned.stdout)
    truth = json.loads((MISSIONS / "square.truth.json").read_text())["stations"]
    assert len(got["subgoals"]) == 4 and got["sequence"] == [0, 1, 2, 3, 0]
    for sg, st in zip(got["subgoals"], truth, strict=True):
        assert math.hypot(sg["y"] - st["y"], sg["z"] - st["z"]) < 0.05


@pytest.mark.slow
def test_learn_from_a_telemetry_log(tmp_path):
    tlog = tmp_path / "carried.tlog"
    # the flight's own telemetry, read back as a demonstration: the flown subgoals are learned again
    assert (
        gcs(
            "fly",
            str(MISSIONS / "square.csv"),
            "--speedup",
            "40",
            "--tlog",
            str(tlog),
            "--quiet",
            "--hold",
            "2",
            cwd=tmp_path,
        ).returncode
        == 0
    )
    proc = gcs("learn", str(tlog), "--json")
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    corners = {(round(s["y"] * 2) / 2, round(s["z"] * 2) / 2) for s in got["subgoals"]}
    assert {(-0.5, 1.0), (0.5, 1.0), (0.5, 2.0), (-0.5, 2.0)} <= corners
    not_a_demo = tmp_path / "empty.tlog"
    not_a_demo.write_bytes(b"")
    proc = gcs("learn", str(not_a_demo))
    assert proc.returncode == 2 and "no LOCAL_POSITION_NED" in proc.stderr


def test_fly_fails_when_the_vehicle_is_disarmed_in_flight(sitl_factory, tmp_path):
    """Another ground station force-disarms the vehicle mid-mission: gcs fly stops with exit 1, not a hang."""
    from groundstation.mavlink.link import Link, mavlink

    sitl = sitl_factory(links=2, speedup="4")
    fly = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "groundstation.cli.main",
            "fly",
            str(MISSIONS / "square.csv"),
            "--connect",
            sitl.url_for(0),
            "--tlog",
            str(tmp_path / "f.tlog"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        with Link.connect(sitl.url_for(1), timeout_s=20) as other:
            with other.subscribe({"LOCAL_POSITION_NED"}) as sub:
                deadline = time.monotonic() + 60
                while time.monotonic() < deadline:
                    msg = sub.get(1.0)
                    if msg is not None and -msg.z > 0.8:
                        break
                else:
                    pytest.fail("the vehicle never took off")
            other.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0, 21196])
        out, err = fly.communicate(timeout=60)
    finally:
        fly.kill()
    assert fly.returncode == 1
    assert "disarmed" in last_line(err) and "before the mission was done" in last_line(err)
    assert out.startswith("flight NOT completed") and "why: vehicle disarmed at item" in out  # the report still
    assert (tmp_path / "f.tlog").stat().st_size > 0  # what was recorded is kept
