"""MAVProxy (the real PyPI package) as a second ground station: wp load, mode AUTO, arm throttle, mission flown."""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import HOME_ALT, HOME_LAT, HOME_LON, MissionProgress, lon_of_y, recv

M = mavlink


def mavproxy_cmd() -> list[str]:
    exe = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
    return [sys.executable, exe] if os.path.exists(exe) else [sys.executable, "-m", "MAVProxy.mavproxy"]


def wait_line(lines: queue.Queue, needle: str, seen: list[str], timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            continue
        seen.append(line)
        if needle in line:
            return True
    return False


def test_mavproxy_loads_and_flies_a_qgc_wpl_mission(sitl, tmp_path):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--param", "DISARM_DELAY=0", speedup="10")
    observer = s.gcs
    wpl = tmp_path / "square.waypoints"
    rows = [
        (0, 1, 0, 16, 0, 0, HOME_LAT, HOME_LON, HOME_ALT),
        (1, 0, 3, 22, 0, 0, 0.0, 0.0, 1.5),
        (2, 0, 3, 16, 0.5, 0.3, HOME_LAT, lon_of_y(1.0), 1.5),
        (3, 0, 3, 16, 0, 0.3, HOME_LAT, lon_of_y(-1.0), 2.0),
        (4, 0, 3, 21, 0, 0, 0.0, 0.0, 0.0),
    ]
    with open(wpl, "w") as f:
        f.write("QGC WPL 110\n")
        for seq, cur, frame, cmd, p1, p2, lat, lon, alt in rows:
            f.write(f"{seq}\t{cur}\t{frame}\t{cmd}\t{p1}\t{p2}\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.6f}\t1\n")
    port = s.ports()[1]
    proc = subprocess.Popen(
        mavproxy_cmd() + ["--master", f"udpout:127.0.0.1:{port}", "--state-basedir", str(tmp_path), "--nowait"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=str(tmp_path),
    )
    lines: queue.Queue = queue.Queue()
    seen: list[str] = []

    def pump():
        for line in proc.stdout:
            lines.put(line.rstrip())

    threading.Thread(target=pump, daemon=True).start()

    def send(cmd: str) -> None:
        proc.stdin.write(cmd + "\n")
        proc.stdin.flush()

    try:
        assert wait_line(lines, "online system 1", seen), seen
        send(f"wp load {wpl}")
        assert wait_line(lines, "MISSION_ACK: TYPE_MISSION: ACCEPTED", seen), seen
        send("mode AUTO")
        assert wait_line(lines, "DO_SET_MODE: ACCEPTED", seen), seen
        send("arm throttle")
        assert wait_line(lines, "COMPONENT_ARM_DISARM: ACCEPTED", seen), seen
        # The pymavlink observer (a second GCS on the other link) sees every item reached, the last included.
        # (MISSION_ITEM_REACHED is sent once per item and UDP may drop it; MISSION_CURRENT is streamed.)
        progress = MissionProgress()
        while not progress.complete:
            r = recv(observer, ["MISSION_ITEM_REACHED", "MISSION_CURRENT"], timeout=60)
            assert r is not None, (progress.reached, progress.currents, seen[-20:])
            progress.add(r)
        assert progress.done() == {1, 2, 3, 4}
        assert recv(observer, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
        # MAVProxy downloads the same mission back ("wp list").
        send("wp list")
        assert wait_line(lines, "Saved 5 waypoints", seen), seen[-20:]
    finally:
        try:
            send("exit")
        except (BrokenPipeError, OSError):
            pass
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
