"""CSV demonstrations: every kind of bad input gets file:line and exit status 2; resampling is right."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.planar import load_demonstration, read_csv, read_raw


def write(tmp_path, text: str, name: str = "demo.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(n: int, rate_hz: float = 100.0, f=lambda t: (t, 1.0, 0.0)) -> str:
    out = []
    for k in range(n):
        t = k / rate_hz
        y, z, th = f(t)
        out.append(f"{t:.6f},{y:.9f},{z:.9f},{th:.9f}")
    return "\n".join(out) + "\n"


@pytest.mark.parametrize(
    ("text", "line", "problem"),
    [
        ("t,y,z\n" + "0,1,2\n" * 20, 1, "missing column(s) theta"),
        ("t,y,z,theta,vy\n" + "0,1,2,3,4\n" * 20, 1, "vy,vz,omega must be given together"),
        ("t,y,z,theta\n" + rows(12) + "0.5,1,abc,0\n", 14, "non-numeric value 'abc' in column 'z'"),
        ("t,y,z,theta\n" + rows(12) + "0.5,1,nan,0\n", 14, "non-finite value 'nan'"),
        ("t,y,z,theta\n" + rows(12) + "0.5,inf,1,0\n", 14, "non-finite value 'inf'"),
        ("t,y,z,theta\n" + rows(12) + "0.05,1,1,0\n", 14, "time does not increase"),
        ("t,y,z,theta\n" + rows(12) + "0.5,1,1\n", 14, "expected 4 fields, found 3"),
        ("t,y,z,theta\n" + rows(5), 1, "only 5 samples"),
        ("# comment\n\nt,y,z,theta\n" + rows(3), 3, "only 3 samples"),
        ("t,y,z,theta\n" + "".join(f"{k * 10000},1,1,0\n" for k in range(20)), 1, "10000 s apart"),
        ("t,y,z,theta\n" + rows(12) + "1e7,1,1,0\n", 14, "gap of 1e+07 s"),
        (
            "t,y,z,theta,label\n" + rows(12).replace("\n", ",x\n") + "0.5,1,abc,0,x\n",
            14,
            "non-numeric value 'abc' in column 'z'",
        ),
    ],
)
def test_bad_csv_names_file_line_and_problem(tmp_path, text, line, problem):
    path = write(tmp_path, text)
    with pytest.raises(DemoFormatError) as err:
        read_csv(path)
    assert err.value.line == line
    assert problem in str(err.value)
    assert str(err.value).startswith(f"{path}:{line}: ")


def test_spreadsheet_variants_read_as_the_plain_file(tmp_path):
    plain = read_csv(write(tmp_path, "t,y,z,theta\n" + rows(20), "plain.csv"))
    body = rows(20).splitlines()
    variants = {
        "quoted.csv": '"t","y","z","theta"\n'
        + "\n".join(f'"{a}","{b}",{c},{d}' for a, b, c, d in (r.split(",") for r in body))
        + "\n",
        "trailing.csv": "t,y,z,theta,\n" + "\n".join(r + "," for r in body) + "\n",
        "extra.csv": "label,t,y,z,theta,note\n" + "\n".join(f"a b,{r},free text" for r in body) + "\n",
    }
    for name, text in variants.items():
        got = read_csv(write(tmp_path, text, name))
        assert np.array_equal(got.t_s, plain.t_s) and np.array_equal(got.pose, plain.pose), name


def test_empty_and_binary_files(tmp_path):
    for content, problem in [
        (b"", "file is empty"),
        (b"\n \n", "file is empty"),
        (b"\x7fELF\x02\x01\x00\x00binary", "binary file"),
    ]:
        path = tmp_path / "x.csv"
        path.write_bytes(content)
        with pytest.raises(DemoFormatError, match=problem):
            read_csv(path)
    latin = tmp_path / "latin.csv"
    latin.write_bytes(b"t,y,z,theta\n0,1,2,\xe9\n")
    with pytest.raises(DemoFormatError, match=r"latin.csv:2: not UTF-8"):
        read_csv(latin)


def test_cli_exit_status_2_and_one_line(tmp_path):
    path = write(tmp_path, "t,y,z,theta\n" + rows(12) + "0.5,1,abc,0\n")
    proc = subprocess.run(
        [sys.executable, "-m", "groundstation.cli.main", "learn", str(path), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    failure = json.loads(proc.stdout)  # --json: the failure as one object, nothing else
    assert failure["exit_status"] == 2 and f"{path}:14:" in failure["error"]
    assert proc.stderr.count("\n") == 1
    assert f"{path}:14: non-numeric value 'abc'" in proc.stderr


@pytest.mark.parametrize("rate_hz", [30.0, 100.0, 240.0])
def test_velocity_of_smooth_motion_is_recovered_at_any_rate(tmp_path, rate_hz):
    """y = sin(t), z = 1 + 0.3 t, theta = 0.5 t: derivatives known exactly."""
    f = lambda t: (math.sin(t), 1 + 0.3 * t, 0.5 * t)  # noqa: E731
    path = write(tmp_path, "t,y,z,theta\n" + rows(int(6 * rate_hz), rate_hz, f))
    demo = load_demonstration(path, rate_hz=20.0)
    inner = slice(5, -5)
    t = demo.t_s[inner]
    assert np.allclose(np.diff(demo.t_s), 0.05)
    np.testing.assert_allclose(demo.vel[inner, 0], np.cos(t), atol=0.01)
    np.testing.assert_allclose(demo.vel[inner, 1], 0.3, atol=1e-6)
    np.testing.assert_allclose(demo.vel[inner, 2], 0.5, atol=1e-6)
    np.testing.assert_allclose(demo.pose[inner, 0], np.sin(t), atol=0.005)


def test_wrapped_theta_is_unwrapped_and_given_velocities_are_used(tmp_path):
    lines = ["t,y,z,theta,vy,vz,omega"]
    for k in range(200):
        t = k / 50
        th = math.remainder(2.0 * t, 2 * math.pi)  # wraps every pi seconds
        lines.append(f"{t},{0.1 * t},{1.0},{th},{0.1},{0.0},{2.0}")
    demo = load_demonstration(write(tmp_path, "\n".join(lines) + "\n"), rate_hz=10.0)
    assert np.all(np.diff(demo.pose[:, 2]) > 0)
    np.testing.assert_allclose(demo.pose[:, 2], 2.0 * demo.t_s + demo.pose[0, 2], atol=0.02)
    np.testing.assert_allclose(demo.vel, np.tile([0.1, 0.0, 2.0], (demo.n, 1)))


def test_jittered_and_irregular_time_stamps(tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, 600))
    lines = ["T,Y,Z,Theta"] + [f"{ti},{0.5 * ti},{1.0},{0.0}" for ti in t]
    demo = load_demonstration(write(tmp_path, "\n".join(lines) + "\n"))
    np.testing.assert_allclose(demo.vel[3:-3, 0], 0.5, atol=1e-6)
    assert demo.rate_hz == 20.0
    assert demo.duration_s == pytest.approx(t[-1] - t[0], abs=0.05)


def test_tlog_of_motion_capture_poses_is_a_demonstration(tmp_path):
    """ATT_POS_MOCAP (NED position, attitude quaternion) in a tlog, as a mocap bridge would send it."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from groundstation.wire.tlog import TlogWriter

    mav = mavlink.MAVLink(None, srcSystem=250, srcComponent=mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
    path = tmp_path / "mocap.tlog"
    with TlogWriter(path) as log:
        for k in range(300):  # 3 s at 100 Hz: y = 0.5 t, z = 1, roll = 0.8 t (through the quaternion)
            t = k / 100.0
            roll = 0.8 * t
            q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
            msg = mav.att_pos_mocap_encode(int(t * 1e6), q, 0.0, 0.5 * t, -1.0)
            log.write(msg.pack(mav), t_s=1_700_000_000 + t)
    demo = load_demonstration(path)
    inner = slice(3, -3)
    np.testing.assert_allclose(demo.pose[inner, 0], 0.5 * demo.t_s[inner], atol=1e-4)
    np.testing.assert_allclose(demo.pose[inner, 1], 1.0, atol=1e-6)
    np.testing.assert_allclose(demo.pose[inner, 2], 0.8 * demo.t_s[inner], atol=1e-4)
    np.testing.assert_allclose(demo.vel[inner], np.tile([0.5, 0.0, 0.8], (demo.n - 6, 1)), atol=1e-3)


def test_a_tlog_over_a_reboot_keeps_the_longer_boot(tmp_path):
    """time_boot_ms restarts at a reboot: the two boots must not be sorted into one track."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from groundstation.wire.tlog import TlogWriter

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "reboot.tlog"
    wall = 1_700_000_000.0
    with TlogWriter(path) as log:
        hb = mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
        log.write(hb.pack(mav), t_s=wall)
        for boot, (n, y0) in enumerate(((150, 5.0), (400, -3.0))):  # 1.5 s at y = 5, then 4 s from y = -3
            for k in range(n):
                t_ms = 2000 + 10 * k + 5 * (boot == 0)  # each boot's clock starts again
                wall += 0.01
                y = y0 + 0.2 * k / 100.0
                log.write(mav.attitude_encode(t_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav), t_s=wall)
                log.write(mav.local_position_ned_encode(t_ms, 0.0, y, -1.0, 0.0, 0.2, 0.0).pack(mav), t_s=wall)
    raw = read_raw(path)
    assert raw.t_s.shape[0] == 400 and np.all(np.diff(raw.t_s) > 0)
    np.testing.assert_allclose(raw.pose[:, 0], -3.0 + 0.2 * np.arange(400) / 100.0, atol=1e-5)
