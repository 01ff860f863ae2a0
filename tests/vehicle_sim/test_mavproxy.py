"""MAVProxy (the real PyPI package) as a second ground station: wp load, mode AUTO, arm throttle, mission flown;
and with MAVLink 2 signing: the same passphrase flies a signed SITL, no key commands nothing, ``signing setup``."""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import HOME_ALT, HOME_LAT, HOME_LON, MissionProgress, command, drain, lon_of_y, recv

pytestmark = pytest.mark.slow
M = mavlink
PASSPHRASE = "sesame-open"


def mavproxy_cmd() -> list[str]:
    exe = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
    return [sys.executable, exe] if os.path.exists(exe) else [sys.executable, "-m", "MAVProxy.mavproxy"]


class MavProxy:
    """MAVProxy on ``--master udpout:127.0.0.1:PORT``, driven through its stdin, its output lines queued."""

    def __init__(self, port: int, work_dir) -> None:
        self.proc = subprocess.Popen(
            mavproxy_cmd() + ["--master", f"udpout:127.0.0.1:{port}", "--state-basedir", str(work_dir), "--nowait"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=str(work_dir),
        )
        self.lines: queue.Queue = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def send(self, cmd: str) -> None:
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def wait_line(self, needle: str, timeout: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if needle in line:
                return True
        return False

    def close(self) -> None:
        try:
            self.send("exit")
        except (BrokenPipeError, OSError):
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


def write_square(tmp_path):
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
    return wpl


def load_and_start(proxy: MavProxy, wpl) -> None:
    """MAVProxy: wp load, mode AUTO, arm throttle, each acknowledged."""
    proxy.send(f"wp load {wpl}")
    assert proxy.wait_line("MISSION_ACK: TYPE_MISSION: ACCEPTED"), proxy.seen
    proxy.send("mode AUTO")
    assert proxy.wait_line("DO_SET_MODE: ACCEPTED"), proxy.seen
    proxy.send("arm throttle")
    # MAVProxy prints the ACK, and "ARMED" when the vehicle's heartbeat says so; on a loaded machine the ACK line
    # was once missing from its console though the vehicle armed and flew (2 of 1,209 tests in one CI run), so
    # either line is the vehicle doing what MAVProxy asked
    assert proxy.wait_line("COMPONENT_ARM_DISARM: ACCEPTED") or any(line.strip() == "ARMED" for line in proxy.seen), (
        "\n".join(proxy.seen)
    )


def fly_square(proxy: MavProxy, observer, wpl) -> None:
    """MAVProxy loads the square, flies it in AUTO; the pymavlink observer sees every item done, then disarmed."""
    load_and_start(proxy, wpl)
    # (MISSION_ITEM_REACHED is sent once per item and UDP may drop it; MISSION_CURRENT is streamed.)
    progress = MissionProgress()
    while not progress.complete:
        r = recv(observer, ["MISSION_ITEM_REACHED", "MISSION_CURRENT"], timeout=60)
        assert r is not None, (progress.reached, progress.currents, proxy.seen[-20:])
        progress.add(r)
    assert progress.done() == {1, 2, 3, 4}
    assert recv(observer, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None


def test_mavproxy_loads_and_flies_a_qgc_wpl_mission(sitl, tmp_path):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--param", "DISARM_DELAY=0", speedup="10")
    proxy = MavProxy(s.ports()[1], tmp_path)
    try:
        assert proxy.wait_line("online system 1"), proxy.seen
        fly_square(proxy, s.gcs, write_square(tmp_path))
        proxy.send("wp list")  # MAVProxy downloads the same mission back
        assert proxy.wait_line("Saved 5 waypoints"), proxy.seen[-20:]
    finally:
        proxy.close()


def test_mavproxy_with_the_passphrase_flies_a_signed_sitl(sitl, tmp_path):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--param", "DISARM_DELAY=0", "--signing-key", PASSPHRASE, speedup="10")
    proxy = MavProxy(s.ports()[1], tmp_path)
    try:
        proxy.send(f"signing key {PASSPHRASE}")  # MAVProxy's signing module: SHA-256 of the passphrase
        assert proxy.wait_line("online system 1"), proxy.seen  # only its signed heartbeats get it telemetry
        fly_square(proxy, s.gcs, write_square(tmp_path))
    finally:
        proxy.close()


def test_mavproxy_without_the_key_cannot_command_a_signed_sitl(sitl, tmp_path):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--signing-key", PASSPHRASE, speedup="10")
    proxy = MavProxy(s.ports()[1], tmp_path)
    try:
        time.sleep(2.0)
        for cmd in (f"wp load {write_square(tmp_path)}", "mode GUIDED", "arm throttle"):
            proxy.send(cmd)
        assert not proxy.wait_line("ACCEPTED", timeout=6.0), proxy.seen
        drain(s.gcs)
        hb = recv(s.gcs, "HEARTBEAT")
        assert hb.custom_mode == 5 and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED  # LOITER, disarmed
        assert recv(s.gcs, "MISSION_CURRENT").total == 65535  # no mission was stored
    finally:
        proxy.close()


def test_mavproxy_signing_setup_turns_signing_on_and_then_flies(sitl, tmp_path):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--param", "DISARM_DELAY=0", speedup="10")
    proxy = MavProxy(s.ports()[1], tmp_path)
    try:
        assert proxy.wait_line("online system 1"), proxy.seen
        proxy.send(f"signing setup {PASSPHRASE}")  # SETUP_SIGNING to the vehicle, then the key on its own link
        assert recv(s.gcs, "STATUSTEXT", lambda t: t.text == "Signing enabled") is not None
        # Unsigned commands (this pymavlink observer's) are refused from now on.
        assert command(s.gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION, timeout=2.0) is None
        fly_square(proxy, s.gcs, write_square(tmp_path))
    finally:
        proxy.close()
