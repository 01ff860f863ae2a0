"""Benchmark: upload a 100-item mission over loopback, gcs vs MAVProxy `wp load`, side by side on one SITL.

One `vehicle-sim` (real time by default: nothing flies, so telemetry runs at a real vehicle's rates) listens on
two ports. `gcs` (groundstation.mavlink.link + mission_client) uses one, MAVProxy (driven through its stdin, as a user
would) the other. Each client's traffic passes through an identical passive tap (a lossless UDP forwarder
in this process) that timestamps the client's MISSION_COUNT and the vehicle's final MISSION_ACK: the same
measurement for both ("observed"). Runs alternate gcs / MAVProxy `--repeats` times. Also reported: our own
`upload_s` (COUNT sent -> ACK, no tap in the way; also through the tap), MAVProxy's own "Loaded N waypoints in
T s" (COUNT -> last item requested, 10 ms resolution), and one verified upload (with the read-back).

Usage: python benchmarks/bench_upload.py [--items 100] [--repeats 5] [--speedup 1]
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import selectors
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mavlink.link import Link
from groundstation.mission.files import read_mission, write_mission
from groundstation.mission.items import MissionOptions, subgoals_to_mission

MSG_MISSION_COUNT = 44
MSG_MISSION_ACK = 47


def _msgid(packet: bytes) -> int | None:
    if len(packet) >= 10 and packet[0] == 0xFD:
        return packet[7] | packet[8] << 8 | packet[9] << 16
    if len(packet) >= 6 and packet[0] == 0xFE:
        return packet[5]
    return None


class Tap:
    """Lossless UDP forwarder client <-> vehicle that timestamps MISSION_COUNT (up) and MISSION_ACK (down)."""

    def __init__(self, vehicle_port: int) -> None:
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.client: tuple[str, int] | None = None
        self.count_t: float | None = None
        self.exchanges: queue.Queue[float] = queue.Queue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.front.getsockname()[1]}"

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.front, selectors.EVENT_READ, "up")
        sel.register(self.back, selectors.EVENT_READ, "down")
        while not self._stop.is_set():
            for key, _ in sel.select(0.05):
                packet, addr = key.fileobj.recvfrom(65535)  # type: ignore[union-attr]
                now = time.perf_counter()
                msg_id = _msgid(packet)
                if key.data == "up":
                    self.client = addr
                    if msg_id == MSG_MISSION_COUNT:
                        self.count_t = now
                    self.back.sendto(packet, self.vehicle)
                else:
                    if self.client is not None:
                        self.front.sendto(packet, self.client)
                    # the vehicle's MISSION_ACK that ends the upload started by the timestamped COUNT
                    if msg_id == MSG_MISSION_ACK and self.count_t is not None:
                        self.exchanges.put(now - self.count_t)
                        self.count_t = None

    def next_exchange_s(self, timeout_s: float = 60.0) -> float:
        return self.exchanges.get(timeout=timeout_s)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.front.close()
        self.back.close()


class MavProxy:
    """MAVProxy driven through stdin; lines of its output queued."""

    def __init__(self, url: str, work_dir: Path) -> None:
        exe = Path(sys.executable).parent / "mavproxy.py"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                str(exe),
                "--master",
                url,
                "--state-basedir",
                str(work_dir),
                "--nowait",
                "--default-modules",
                "wp,cmdlong,mode,arm,param,misc",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=str(work_dir),
        )
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def send(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def wait_for(self, pattern: str, timeout_s: float = 60.0) -> re.Match[str]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            match = re.search(pattern, line)
            if match:
                return match
        raise RuntimeError(f"MAVProxy did not print /{pattern}/ within {timeout_s:g} s")

    def close(self) -> None:
        try:
            self.send("exit")
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            self.proc.wait(3)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def start_sitl(work_dir: Path, speedup: str) -> tuple[subprocess.Popen[bytes], list[int]]:
    port_file = work_dir / "ports.json"
    exe = Path(sys.executable).parent / "vehicle-sim"
    proc = subprocess.Popen(
        [
            str(exe),
            "--speedup",
            speedup,
            "--port-file",
            str(port_file),
            "--connect",
            "udpin:127.0.0.1:0",
            "--connect",
            "udpin:127.0.0.1:0",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while not port_file.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError("vehicle-sim did not start")
        time.sleep(0.05)
    return proc, [int(p) for p in json.loads(port_file.read_text())["ports"]]


def hundred_item_mission(n_items: int):  # noqa: ANN201
    n_goals = n_items - 3  # home, takeoff, ..., land
    goals = [Subgoal(-2.0 + 4.0 * i / n_goals, 1.0 + 0.01 * i, 0.0, 1.0 / n_goals) for i in range(n_goals)]
    mission = subgoals_to_mission(goals, list(range(n_goals)), options=MissionOptions())
    assert len(mission) == n_items
    return mission


def summary(values: list[float]) -> dict[str, float | list[float]]:
    return {
        "median": statistics.median(values),
        "min": min(values),
        "max": max(values),
        "all": [round(v, 5) for v in values],
    }


def alternate(
    link: Link,
    direct: Link,
    proxy: MavProxy,
    gcs_tap: Tap,
    mavproxy_tap: Tap,
    mission,
    path: Path,  # noqa: ANN001
    repeats: int,
) -> dict[str, list[float]]:
    """Alternate gcs and MAVProxy uploads of the same file, ``repeats`` times; every timing of both."""
    runs: dict[str, list[float]] = {
        "gcs_tap": [],
        "gcs_self_tap": [],
        "gcs_direct": [],
        "mavproxy_tap": [],
        "mavproxy_self": [],
    }
    mc.upload(direct, mission, verify=False)  # warm-up (first-call imports, caches)
    for _ in range(repeats):
        runs["gcs_self_tap"].append(mc.upload(link, mission, verify=False).upload_s)
        runs["gcs_tap"].append(gcs_tap.next_exchange_s())
        runs["gcs_direct"].append(mc.upload(direct, mission, verify=False).upload_s)
        proxy.send(f"wp load {path}")
        loaded = proxy.wait_for(rf"Loaded {len(mission)} waypoints in ([0-9.]+)s")
        runs["mavproxy_self"].append(float(loaded.group(1)))
        runs["mavproxy_tap"].append(mavproxy_tap.next_exchange_s())
        proxy.wait_for(r"MISSION_ACK: TYPE_MISSION: ACCEPTED")
    return runs


def measure(args: argparse.Namespace, tmp: Path):  # noqa: ANN201
    """Start the SITL, MAVProxy and the taps; (mission, timings, verified upload)."""
    path = tmp / "mission.waypoints"
    write_mission(path, hundred_item_mission(args.items))
    mission = read_mission(path)  # both clients upload this very file
    sitl, ports = start_sitl(tmp, args.speedup)
    gcs_tap, mavproxy_tap = Tap(ports[0]), Tap(ports[1])
    proxy = None
    try:
        proxy = MavProxy(mavproxy_tap.url, tmp)
        proxy.wait_for(r"online system 1")
        try:  # let MAVProxy finish its start-up parameter download first
            proxy.wait_for(r"Received \d+ parameters", timeout_s=20)
        except RuntimeError:
            pass
        with (
            Link.connect(gcs_tap.url, timeout_s=20) as link,
            Link.connect(f"udpout:127.0.0.1:{ports[0]}", timeout_s=20) as direct,
        ):
            runs = alternate(link, direct, proxy, gcs_tap, mavproxy_tap, mission, path, args.repeats)
            verified = mc.upload(direct, mission)
    finally:
        if proxy is not None:
            proxy.close()
        gcs_tap.close()
        mavproxy_tap.close()
        sitl.terminate()
        sitl.wait(10)
    return mission, runs, verified


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--items", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--speedup", default="1")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        mission, runs, verified = measure(args, Path(tmp_name))
    ours_med, theirs_med = statistics.median(runs["gcs_tap"]), statistics.median(runs["mavproxy_tap"])
    print(
        json.dumps(
            {
                "benchmark": "upload",
                "items": len(mission),
                "speedup": args.speedup,
                "repeats": args.repeats,
                "observed_exchange_s": {
                    "gcs": summary(runs["gcs_tap"]),
                    "mavproxy": summary(runs["mavproxy_tap"]),
                    "ratio_gcs_over_mavproxy": ours_med / theirs_med,
                },
                "gcs_upload_s": {"direct": summary(runs["gcs_direct"]), "through_tap": summary(runs["gcs_self_tap"])},
                "mavproxy_self_reported_s": summary(runs["mavproxy_self"]),
                "gcs_verified_upload": {
                    "upload_s": verified.upload_s,
                    "verify_s": verified.verify_s,
                    "verified": verified.verified,
                },
                "budget_s": 1.0,
                "within_budget": statistics.median(runs["gcs_direct"]) < 1.0 and ours_med < 1.0,
                "no_slower_than_mavproxy": ours_med <= theirs_med,
                "python": sys.version.split()[0],
                "cpus": os.cpu_count(),
                "note": "observed = client's MISSION_COUNT to the vehicle's MISSION_ACK at identical passive taps",
            }
        )
    )


if __name__ == "__main__":
    main()
