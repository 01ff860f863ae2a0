"""Carried mode (--carry) and the command line's handling of bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import command, recv
from vehicle_sim.carry import CarryFileError, load_track

M = mavlink


def write_demo(path, n=41, dur=2.0):
    t = np.linspace(0.0, dur, n)
    y = 0.5 * t
    z = 1.0 + 0.2 * np.sin(t)
    theta = np.linspace(0.0, 1.2 * math.pi, n)  # beyond pi: wrapped in the file, unwrapped by the reader
    with open(path, "w") as f:
        f.write("t,y,z,theta,extra\n")
        for row in zip(t, y, z, theta, strict=True):
            f.write(f"{row[0]:.4f},{row[1]:.6f},{row[2]:.6f},{math.remainder(row[3], 2 * math.pi):.6f},x\n")
    return t, y, z, theta


@pytest.mark.slow
def test_carry_streams_the_demo_and_refuses_arming(sitl, tmp_path):
    demo = tmp_path / "demo.csv"
    t, y, z, theta = write_demo(demo)
    s = sitl("--carry", str(demo), speedup="5")
    m = s.gcs
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_FAILED
    assert recv(m, "STATUSTEXT", lambda x: "carried" in x.text) is not None
    m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    started = recv(m, "STATUSTEXT", lambda x: x.text == "carry: started")
    assert started is not None
    samples = []
    while True:
        msg = recv(m, ["LOCAL_POSITION_NED", "STATUSTEXT"], timeout=10)
        assert msg is not None
        if msg.get_type() == "STATUSTEXT":
            if msg.text == "carry: finished":
                break
            continue
        samples.append((msg.time_boot_ms, msg.y, -msg.z))
    tb = np.array([s_[0] for s_ in samples]) / 1000.0
    assert len(samples) >= 0.8 * 20 * t[-1]  # >= 20 Hz of sim time
    assert np.all(np.diff(tb) > 0)
    # Positions follow the demonstration (up to the documented few-mm noise) at consistent times.
    ys = np.array([s_[1] for s_ in samples])
    zs = np.array([s_[2] for s_ in samples])
    tau = tb - tb[0]
    assert np.max(np.abs(ys - np.interp(tau, t, y))) < 0.05
    assert np.max(np.abs(zs - np.interp(tau, t, z))) < 0.05
    # The last pose keeps streaming after the end ...
    lp = recv(m, "LOCAL_POSITION_NED")
    assert abs(lp.y - y[-1]) < 0.02
    att = recv(m, "ATTITUDE")
    assert abs(math.remainder(att.roll - theta[-1], 2 * math.pi)) < 0.02
    # ... until the vehicle is set down (3 s later by default): on the floor under its last position, upright,
    # no longer carried: it arms, and is disarmed again
    assert recv(m, "STATUSTEXT", lambda x: x.text == "carry: set down", timeout=10) is not None
    lp = recv(m, "LOCAL_POSITION_NED", lambda p: abs(p.z) < 0.02, timeout=5)
    assert lp is not None and abs(lp.y - y[-1]) < 0.02
    att = recv(m, "ATTITUDE", lambda a: abs(a.roll) < 0.02, timeout=5)
    assert att is not None
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED


def test_carry_file_errors_name_file_and_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,y,z\n0,0,0\n")
    with pytest.raises(CarryFileError, match=r"bad.csv:1: .*theta"):
        load_track(str(bad))
    bad.write_text("t,y,z,theta\n0,0,0,0\n0.1,0,zz,0\n")
    with pytest.raises(CarryFileError, match=r"bad.csv:3: not a number"):
        load_track(str(bad))
    bad.write_text("t,y,z,theta\n0,0,0,0\n0,1,0,0\n")
    with pytest.raises(CarryFileError, match=r"bad.csv:3: time"):
        load_track(str(bad))


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--connect", "tcp:127.0.0.1:5760"], "--connect"),
        (["--home", "42.3,abc,10"], "--home"),
        (["--speedup", "-3"], "--speedup"),
        (["--param", "NO_SUCH=1"], "unknown parameter"),
        (["--param", "FENCE_RADIUS=-1"], "FENCE_RADIUS"),
        (["--carry", "/nonexistent/demo.csv"], "demo.csv"),
        (["--max-peers", "0"], "--max-peers"),
        (["--peer-timeout", "nan"], "--peer-timeout"),
        (["--signing-key", "@/nonexistent/key"], "/nonexistent/key"),
        (["--wind-mps", "3"], "--wind-mps needs --model quad3d"),
        (["--model", "quad3d", "--gust-mps", "-1"], "--gust-mps must be >= 0"),
        (["--model", "quad3d", "--gps-noise-m", "nan"], "--gps-noise-m"),
        (
            ["--model", "quad3d", "--carry", str(Path(__file__).resolve().parents[2] / "missions" / "square.csv")],
            "--carry is a planar-vehicle mode",
        ),
    ],
)
@pytest.mark.slow
def test_bad_usage_exits_2_with_one_line(args, needle):
    r = subprocess.run(
        [sys.executable, "-m", "vehicle_sim", "--duration", "1", *args], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    err = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert needle in err[-1]
    assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_port_file_duration_and_clean_exit(tmp_path):
    pf = tmp_path / "ports.json"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "vehicle_sim",
            "--connect",
            "udpin:127.0.0.1:0",
            "--connect",
            "udpin:127.0.0.1:0",
            "--speedup",
            "max",
            "--duration",
            "5",
            "--port-file",
            str(pf),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0
    data = json.loads(pf.read_text())
    assert len(data["ports"]) == 2 and all(p > 0 for p in data["ports"]) and data["ports"][0] != data["ports"][1]
    assert "ready" in r.stderr.splitlines()[0]


@pytest.mark.slow
def test_sigterm_exits_cleanly(tmp_path):
    import signal
    import time

    pf = tmp_path / "p.json"
    p = subprocess.Popen(
        [sys.executable, "-m", "vehicle_sim", "--connect", "udpin:127.0.0.1:0", "--port-file", str(pf)],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert "ready" in p.stderr.readline()
    time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    assert p.wait(10) == 0
