"""`gcs fly` on real links that misbehave, against the real SITL: Ctrl-C / SIGTERM mid-flight (the vehicle is
told what --on-interrupt says, exit 130, then --resume finishes the mission), a link cut mid-flight (a gap, the
connection re-opened, the flight completed), and kill -9 (a tlog readable to the last whole packet, no
half-written files)."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from groundstation.mavlink.link import Link
from groundstation.wire.dialect import mavlink
from groundstation.wire.tlog import read_tlog
from tests.groundstation.gcs_process import start_gcs

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
LOITER, LAND = 5, 9

pytestmark = pytest.mark.slow


def start_fly(*args: str, cwd: Path) -> subprocess.Popen[str]:
    return start_gcs("fly", *args, cwd=cwd)


def wait_airborne(url: str, above_m: float = 0.8, timeout_s: float = 90) -> None:
    """Watch the vehicle from a second link until it is above ``above_m``."""
    with Link.connect(url, timeout_s=20) as other, other.subscribe({"LOCAL_POSITION_NED"}) as sub:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = sub.get(1.0)
            if msg is not None and -msg.z > above_m:
                return
    pytest.fail("the vehicle never took off")


def vehicle_heartbeat(url: str):  # noqa: ANN201
    with Link.connect(url, timeout_s=20) as other:
        return other.wait_heartbeat(lambda hb: True, 10, "heard")


@pytest.mark.parametrize("sig, action, mode", [(signal.SIGTERM, "loiter", LOITER), (signal.SIGINT, "land", LAND)])
def test_interrupt_mid_flight_then_resume(sitl_factory, tmp_path: Path, sig: int, action: str, mode: int) -> None:  # noqa: ANN001
    sitl = sitl_factory(links=2, speedup="4")
    tlog = tmp_path / "f.tlog"
    fly = start_fly(
        str(MISSIONS / "square.csv"),
        "--connect",
        sitl.url_for(0),
        "--tlog",
        str(tlog),
        "--json",
        "--on-interrupt",
        action,
        cwd=tmp_path,
    )
    try:
        wait_airborne(sitl.url_for(1))
        fly.send_signal(sig)
        out, err = fly.communicate(timeout=60)
    finally:
        fly.kill()
    assert fly.returncode == 130, err
    report = json.loads(out)
    assert report["completed"] is False
    assert report["interrupted"]["signal"] == signal.Signals(sig).name and report["interrupted"]["action"] == action
    last = err.strip().splitlines()[-1]
    assert f"resume with: gcs fly --resume --connect {sitl.url_for(0)}" in last and str(tlog) in last
    hb = vehicle_heartbeat(sitl.url_for(1))
    assert hb.custom_mode == mode
    commanded = [
        m
        for _, m in read_tlog(tlog)
        if m.get_type() == "COMMAND_LONG" and m.get_srcSystem() == 255 and m.command == mavlink.MAV_CMD_DO_SET_MODE
    ]
    assert commanded and int(commanded[-1].param2) == mode  # the interrupt's mode change is in the closed tlog
    if action != "loiter":
        return
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # loitering in the air, waiting
    resumed = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation.cli.main",
            "fly",
            "--resume",
            "--connect",
            sitl.url_for(0),
            "--json",
            "--tlog",
            str(tmp_path / "resume.tlog"),
        ],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tmp_path,
    )
    assert resumed.returncode == 0, resumed.stderr
    done = json.loads(resumed.stdout)
    assert done["completed"] and done["resumed"] and done["upload_s"] is None
    assert done["mission_items"] == report["mission_items"]
    assert "AUTO re-selected to resume the mission" in done["events"]
    assert not vehicle_heartbeat(sitl.url_for(1)).base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # landed


def test_resume_of_a_vehicle_on_the_ground_is_refused(sitl, tmp_path: Path) -> None:  # noqa: ANN001
    proc = subprocess.run(
        [sys.executable, "-m", "groundstation.cli.main", "fly", "--resume", "--connect", sitl.url],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 1
    assert "nothing to resume: the vehicle is disarmed" in proc.stderr.strip().splitlines()[-1]


def test_a_link_cut_mid_flight_is_a_gap_and_the_flight_completes(sitl_factory, lossy_relay, tmp_path: Path) -> None:  # noqa: ANN001
    sitl = sitl_factory(links=2, speedup="2")
    relay = lossy_relay(sitl.ports[0], loss=0.0, duplicate=0.0, reorder=0.0)
    fly = start_fly(
        str(MISSIONS / "square.csv"),
        "--connect",
        relay.url,
        "--tlog",
        str(tmp_path / "f.tlog"),
        "--json",
        "--hold",
        "2",
        cwd=tmp_path,
    )
    try:
        wait_airborne(sitl.url_for(1), above_m=0.5)
        relay.cut()
        time.sleep(4.5)  # past REOPEN_AFTER_S: the connection is re-opened while the link is still dead
        relay.restore()
        out, err = fly.communicate(timeout=180)
    finally:
        fly.kill()
    assert fly.returncode == 0, err
    report = json.loads(out)
    assert report["completed"]
    gaps = report["link"]["gaps"]
    assert gaps and max(g["duration_s"] for g in gaps) >= 4.0
    assert report["link"]["reopens"] >= 1
    assert any(e.startswith("link back after") for e in report["events"])


def tlog_records(path: Path) -> tuple[int, int]:
    """(whole records, bytes they span) walking the tlog framing: 8-byte timestamp + one MAVLink 2 packet."""
    data = path.read_bytes()
    offset = records = 0
    while offset + 8 + 12 <= len(data):
        packet = data[offset + 8 :]
        assert packet[0] == 0xFD, f"record {records} at byte {offset} is not a MAVLink 2 packet"
        length = 12 + packet[1] + (13 if packet[2] & 1 else 0)
        if offset + 8 + length > len(data):
            break
        struct.unpack(">Q", data[offset : offset + 8])
        offset += 8 + length
        records += 1
    return records, offset


def test_kill_9_mid_flight_leaves_a_readable_tlog_and_no_half_written_files(sitl_factory, tmp_path: Path) -> None:  # noqa: ANN001
    sitl = sitl_factory(links=2, speedup="4")
    tlog, rrd, plan = tmp_path / "f.tlog", tmp_path / "f.rrd", tmp_path / "square.plan"
    assert (
        subprocess.run(
            [sys.executable, "-m", "groundstation.cli.main", "learn", str(MISSIONS / "square.csv"), "--out", str(plan)],
            capture_output=True,
            timeout=120,
        ).returncode
        == 0
    )
    before = sorted(p.name for p in tmp_path.iterdir())
    fly = start_fly(
        str(plan), "--connect", sitl.url_for(0), "--tlog", str(tlog), "--rrd", str(rrd), "--json", cwd=tmp_path
    )
    try:
        wait_airborne(sitl.url_for(1))
        os.kill(fly.pid, signal.SIGKILL)
        out, _ = fly.communicate(timeout=30)
    finally:
        fly.kill()
    assert fly.returncode == -signal.SIGKILL
    assert out == ""  # no report, not even half of one
    after = sorted(p.name for p in tmp_path.iterdir())
    assert after == sorted(before + ["f.tlog"])  # no .rrd, no temporary files; the .plan untouched
    records, end = tlog_records(tlog)
    assert records > 50 and tlog.stat().st_size - end < 8 + 280  # at most one partial record at the end
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    parsed = 0
    while (msg := log.recv_msg()) is not None:
        assert msg.get_type() != "BAD_DATA"
        parsed += 1
    assert parsed == records


def children_of(pid: int) -> list[int]:
    """Live processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] not in ("Z", "X"):
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    """Running (not gone, not a zombie nobody reaped)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_a_gcs_killed_outright_takes_its_bundled_sitl_with_it(tmp_path: Path) -> None:
    fly = start_fly(str(MISSIONS / "square.csv"), "--speedup", "1", "--tlog", str(tmp_path / "f.tlog"), cwd=tmp_path)
    try:
        deadline, sitl = time.monotonic() + 120, []
        while not sitl and time.monotonic() < deadline and fly.poll() is None:
            sitl = children_of(fly.pid)
            time.sleep(0.1)
        assert sitl, "gcs fly started no bundled SITL"
        time.sleep(1.0)  # the SITL is up and watching its parent
        os.kill(fly.pid, signal.SIGKILL)
        fly.communicate(timeout=30)
        deadline = time.monotonic() + 10.0
        while alive(sitl[0]) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not alive(sitl[0]), "the bundled SITL outlived the ground station that started it"
    finally:
        fly.kill()
        for pid in children_of(fly.pid) + [p for p in sitl if alive(p)]:
            os.kill(pid, signal.SIGKILL)
