"""`gcs teach` end to end: a carried demonstration on the bundled SITL subprocess, a 3-D one piped on standard
input, a motion-capture bridge over UDP beside a real vehicle, Ctrl-C, a declined mission and bad usage. Each
flown session is checked against what `gcs learn` finds in the demonstration it wrote."""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.flight.log import flightlog_from_tlog
from groundstation.ingest.planar import read_csv
from groundstation.testing.synthetic3d import FlightPlan, simulate_log
from groundstation.testing.synthetic3d_files import write_csv3d
from tests.groundstation.conftest import venv_script
from tests.groundstation.gcs_process import GCS, run_gcs, start_gcs
from tests.groundstation.review.conftest import blueprint_columns, read_recording
from tests.subprocesses import stop_process

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
TEACH_KEYS = {
    "end_reason",
    "frame",
    "samples",
    "restarts",
    "updates",
    "streamed_is_offline",
    "offline_pass",
    "lag_max_s",
    "lag_end_s",
    "end_to_learned_s",
    "end_to_uploaded_s",
    "end_to_takeoff_s",
}


def _learned_offline(demo: Path) -> dict:
    proc = run_gcs("learn", str(demo), "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[0])


def _same_subgoals(flown: list[dict], offline: list[dict], keys: tuple[str, ...]) -> None:
    """What was flown is what `gcs learn` finds in the written demonstration (2 cm, the same order)."""
    assert len(flown) == len(offline)
    for a, b in zip(flown, offline, strict=True):
        assert math.dist([a[k] for k in keys], [b[k] for k in keys]) <= 0.02


def _assert_flew_what_it_was_shown(out: dict, demo: Path, keys: tuple[str, ...]) -> None:
    assert out["completed"] and out["verified"] and out["all_reached"], out["failure"]
    assert out["subgoals"] and all(s["reached"] for s in out["subgoals"])
    assert set(out["teach"]) == TEACH_KEYS
    offline = _learned_offline(demo)
    _same_subgoals(out["subgoals"], offline["subgoals"], keys)
    assert out["learn"]["sequence"] == offline["sequence"]


@pytest.mark.slow
def test_a_carried_demonstration_is_learned_live_and_flown(tmp_path):
    demo, rrd = tmp_path / "square.csv", tmp_path / "teach.rrd"
    proc = run_gcs(
        "teach",
        "--demo",
        str(MISSIONS / "square.csv"),
        "--speedup",
        "10",
        "--yes",
        "--json",
        "--out",
        str(demo),
        "--rrd",
        str(rrd),
        cwd=tmp_path,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    teach = out["teach"]
    assert teach["end_reason"] == "vehicle finished" and teach["frame"] == "planar"
    assert teach["updates"] >= 1 and teach["offline_pass"] is (not teach["streamed_is_offline"])
    assert 0 <= teach["end_to_learned_s"] <= teach["end_to_uploaded_s"] <= teach["end_to_takeoff_s"]
    _assert_flew_what_it_was_shown(out, demo, ("y", "z"))
    # everything recorded is on disk: the demonstration, every raw pose, the tlog of the whole session
    assert read_csv(demo).t_s.shape[0] == teach["samples"]
    raw = (tmp_path / "square.poses.csv").read_text().splitlines()
    assert raw[0].startswith("t,north,east,up") and len(raw) - 1 >= teach["samples"]
    log = flightlog_from_tlog(str(tmp_path / "square.tlog"))
    texts = [e.text for e in log.events]
    assert any("carry: finished" in t for t in texts) and any("carry: set down" in t for t in texts)
    assert log.reached_seqs
    # the live view: the blueprint asks its two questions, the mode and the flight are in it
    views = {n for row in blueprint_columns(rrd, "ViewBlueprint:display_name") for n in row}
    assert {"What is it learning?", "Where is the demonstrator now?"} <= views
    entities = read_recording(rrd)
    assert {"/live/path", "/live/now", "/live/subgoals", "/live/flown", "/learn/lag_s", "/mission"} <= set(entities)


def _paced_stdin(proc: subprocess.Popen, lines: list[str], per_s: float) -> threading.Thread:
    """Write the lines to the process's standard input at ``per_s`` a second, then close it."""

    def feed() -> None:
        assert proc.stdin is not None
        t0 = time.perf_counter()
        try:
            for k, line in enumerate(lines):
                time.sleep(max(0.0, t0 + k / per_s - time.perf_counter()))
                proc.stdin.write(line + "\n")
                proc.stdin.flush()
        finally:
            proc.stdin.close()

    thread = threading.Thread(target=feed, daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
def test_a_3d_demonstration_on_standard_input_is_flown_by_the_3d_vehicle(tmp_path):
    waypoints = np.array([[40.0, 0.0, 15.0], [40.0, 50.0, 15.0], [0.0, 50.0, 25.0]])
    rows = simulate_log(FlightPlan(waypoints=waypoints, laps=1), np.random.default_rng(1))
    lines = write_csv3d(rows, tmp_path / "capture.csv").read_text().splitlines()
    demo = tmp_path / "taught.csv"
    with open(tmp_path / "stdout", "w") as stdout, open(tmp_path / "stderr", "w") as stderr:
        proc = subprocess.Popen(
            [*GCS, "teach", "--pose-stdin", "--yes", "--json", "--speedup", "20", "--out", str(demo)],
            stdin=subprocess.PIPE,
            stdout=stdout,
            stderr=stderr,
            text=True,
            cwd=tmp_path,
        )
        try:
            deadline = time.monotonic() + 60  # the poses stream once it listens, as a capture system's would
            while "demonstrate now" not in (tmp_path / "stderr").read_text() and time.monotonic() < deadline:
                time.sleep(0.05)
            _paced_stdin(proc, lines, per_s=400.0)
            proc.wait(timeout=240)
        finally:
            stop_process(proc)
    assert proc.returncode == 0, (tmp_path / "stderr").read_text()
    stdout = (tmp_path / "stdout").read_text()
    out = json.loads(stdout)
    assert out["teach"]["frame"] == "3d" and out["teach"]["end_reason"] == "end of input"
    assert out["teach"]["samples"] == len(lines) - 1 and out["teach"]["updates"] >= 1
    _assert_flew_what_it_was_shown(out, demo, ("x", "y", "z"))


def _wait_for_line(proc: subprocess.Popen, needle: str, timeout_s: float = 60.0) -> list[str]:
    """Read the process's stderr up to the line holding ``needle``; the lines read."""
    assert proc.stderr is not None
    seen: list[str] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        line = proc.stderr.readline()
        seen.append(line)
        if needle in line:
            return seen
    raise AssertionError(f"no {needle!r} from the process: {''.join(seen)[-2000:]}")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


CORNERS = [(0.0, 1.0), (1.0, 1.0), (1.0, 2.0), (0.0, 2.0)]
"""East, up of the stations the bridge's path dwells at (metres)."""


def _bridge_path(rate_hz: float) -> list[tuple[float, float, float]]:
    """(t, east, up): lifted off the floor, a dwell at each corner in turn, then set down and left still."""
    points, t = [], 0.0
    legs = [((0.0, 0.0), CORNERS[0])] + list(zip(CORNERS, CORNERS[1:], strict=False)) + [(CORNERS[-1], (0.0, 0.0))]
    for k, (a, b) in enumerate(legs):
        for s in np.linspace(0.0, 1.0, int(1.2 * rate_hz), endpoint=False):
            w = s * s * (3 - 2 * s)
            points.append((t, a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])))
            t += 1 / rate_hz
        if k < len(legs) - 1:
            for _ in range(int(1.5 * rate_hz)):
                points.append((t, *b))
                t += 1 / rate_hz
    for _ in range(int(4.0 * rate_hz)):
        points.append((t, 0.0, 0.0))
        t += 1 / rate_hz
    return points


def _bridge(port: int, kind: str, stop: threading.Event, sent: list[float]) -> None:
    """A motion-capture bridge: its own system on the network, streaming the path at 100 Hz to the GCS."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
    rng = np.random.default_rng(3)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        t0 = time.perf_counter()
        for t, east, up in _bridge_path(100.0):
            if stop.is_set():
                return
            time.sleep(max(0.0, t0 + t - time.perf_counter()))
            e, u = east + rng.normal(0, 0.002), up + rng.normal(0, 0.002)
            usec = int(t * 1e6) + 1
            if kind == "ATT_POS_MOCAP":
                msg = mav.att_pos_mocap_encode(usec, [1.0, 0.0, 0.0, 0.0], 0.0, e, -u)
            else:
                msg = mav.vision_position_estimate_encode(usec, 0.0, e, -u, 0.0, 0.0, 0.0)
            sock.sendto(msg.pack(mav), ("127.0.0.1", port))
            sent.append(usec * 1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE"])
def test_a_mocap_bridge_beside_the_vehicle_is_the_demonstration(tmp_path, kind):
    port = _free_udp_port()
    gcs = start_gcs(
        "teach",
        "--connect",
        f"udpin:127.0.0.1:{port}",
        "--yes",
        "--json",
        "--out",
        str(tmp_path / "mocap.csv"),
        cwd=tmp_path,
    )
    vehicle = subprocess.Popen(
        [*venv_script("vehicle-sim"), "--speedup", "10", "--connect", f"udpout:127.0.0.1:{port}"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    stop, sent = threading.Event(), []
    try:
        seen = _wait_for_line(gcs, "demonstrate now")  # the ground station has found the vehicle and listens
        bridge = threading.Thread(target=_bridge, args=(port, kind, stop, sent), daemon=True)
        bridge.start()
        stdout, rest = gcs.communicate(timeout=240)
        stderr = "".join(seen) + rest
    finally:
        stop.set()
        stop_process(gcs)
        stop_process(vehicle)
    assert gcs.returncode == 0, stderr
    out = json.loads(stdout)
    assert out["teach"]["end_reason"] == "set down" and out["teach"]["frame"] == "planar"
    assert out["teach"]["updates"] >= 1 and out["teach"]["restarts"] == 1  # the vehicle's estimate, then the bridge
    _assert_flew_what_it_was_shown(out, tmp_path / "mocap.csv", ("y", "z"))
    for east, up in CORNERS:  # every station the bridge dwelt at is a subgoal
        assert min(math.dist((east, up), (s["y"], s["z"])) for s in out["subgoals"]) < 0.1
    raw = (tmp_path / "mocap.poses.csv").read_text().splitlines()
    recorded = [float(line.split(",")[0]) for line in raw if line.endswith("," + kind)]
    # every pose the bridge sent until the end (2 s into its 4 s still) is recorded, in order, none missing
    assert recorded == pytest.approx(sent[: len(recorded)], abs=2e-6)
    assert len(recorded) >= len(sent) - 250


@pytest.mark.slow
def test_ctrl_c_while_demonstrating_keeps_everything_recorded(tmp_path):
    demo = tmp_path / "cut.csv"
    proc = start_gcs("teach", "--demo", str(MISSIONS / "cluttered.csv"), "--out", str(demo), "--yes", cwd=tmp_path)
    raw = tmp_path / "cut.poses.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not raw.exists() or len(raw.read_text().splitlines()) < 200):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=60)
    finally:
        stop_process(proc)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr.splitlines()[-1]
    recorded = len(raw.read_text().splitlines()) - 1
    assert recorded >= 199
    assert read_csv(demo).t_s.shape[0] == recorded  # the demonstration so far, whole
    assert flightlog_from_tlog(str(tmp_path / "cut.tlog")).messages > 0


@pytest.mark.slow
def test_a_declined_mission_is_not_flown_and_the_demonstration_is_kept(tmp_path):
    demo = tmp_path / "flip.csv"
    proc = subprocess.run(
        [*GCS, "teach", "--demo", str(MISSIONS / "flip.csv"), "--speedup", "10", "--out", str(demo), "--json"],
        input="n\n",
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {
        "flown": False,
        "files": {"demo": str(demo), "poses": str(tmp_path / "flip.poses.csv"), "tlog": str(tmp_path / "flip.tlog")},
    }
    assert "fly this mission? [y/N]" in proc.stderr
    assert read_csv(demo).t_s.shape[0] > 100


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ((), "give --connect URL"),
        (("--pose-stdin",), "add --yes"),
        (("--demo", "nowhere.csv"), "nowhere.csv: no such demonstration file"),
        (("--demo", "x.csv", "--connect", "udpout:127.0.0.1:9"), "with --connect the vehicle is carried by hand"),
        (("--demo", "x.csv", "--pose-stdin", "--yes"), "give one"),
        (("--pose-stdin", "--yes", "--still-s", "-1"), "--still-s must be >= 0"),
        (("--pose-stdin", "--yes", "--out", "/proc/nope/d.csv"), "/proc/nope/d.csv"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(tmp_path, args, needle):
    (tmp_path / "x.csv").write_text("t,y,z,theta\n0,0,0,0\n")
    proc = run_gcs("teach", *args, "--json", cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert needle in line
    assert json.loads(proc.stdout)["exit_status"] == 2
    assert not list(tmp_path.glob("teach-*"))
