"""Shared fixtures for the ground-station tests: the real SITL as a subprocess on ephemeral loopback ports,
a lossy UDP relay between a ground station and a vehicle, and MAVProxy as a real second ground station.

Nothing here looks inside the SITL: it is started through its command line and spoken to over MAVLink.
A test that uses the ``sitl``, ``sitl_factory`` or ``mavproxy`` fixture starts a subprocess and is marked
``slow`` here (CI runs slow tests too; ``pytest -m "not slow"`` is the quick in-process loop). Tests that start
the bundled SITL through ``gcs fly`` carry the mark themselves.
"""

from __future__ import annotations

import heapq
import json
import os
import queue
import selectors
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from tests.subprocesses import stop_process

SUBPROCESS_FIXTURES = frozenset({"sitl", "sitl_factory", "mavproxy"})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the ground-station tests that start a SITL or MAVProxy subprocess as slow."""
    here = Path(__file__).resolve().parent
    for item in items:
        if SUBPROCESS_FIXTURES & set(getattr(item, "fixturenames", ())) and here in item.path.resolve().parents:
            item.add_marker(pytest.mark.slow)


STARTUP_S = 60.0
"""Wall-clock bound for a subprocess to come up on two loaded cores."""


def venv_script(name: str) -> list[str]:
    """Command line of a console script installed next to this Python (vehicle-sim, mavproxy.py)."""
    exe = Path(sys.executable).parent / name
    if not exe.exists():
        raise RuntimeError(f"{name} is not installed next to {sys.executable}")
    return [sys.executable, str(exe)] if name.endswith(".py") else [str(exe)]


@dataclass
class SitlProcess:
    """A running `vehicle-sim` listening on ephemeral loopback UDP ports."""

    proc: subprocess.Popen[bytes]
    ports: list[int]
    log_path: Path

    @property
    def url(self) -> str:
        """Connection string for a ground station (first listening port)."""
        return f"udpout:127.0.0.1:{self.ports[0]}"

    def url_for(self, index: int) -> str:
        """Connection string for the index-th listening port (one per --connect udpin:)."""
        return f"udpout:127.0.0.1:{self.ports[index]}"

    def stop(self) -> None:
        stop_process(self.proc)


DEFAULT_SPEEDUP = "20"
"""High enough for quick flights, low enough that telemetry (scheduled in sim time: about 900 packets/s at
20x, 25,000 at 'max') does not swamp a Python ground station's socket buffer."""


def start_sitl(work_dir: Path, *extra: str, links: int = 1, speedup: str = DEFAULT_SPEEDUP) -> SitlProcess:
    """Start `vehicle-sim` with `links` udpin:127.0.0.1:0 endpoints; wait for its port file."""
    work_dir.mkdir(parents=True, exist_ok=True)
    stamp = time.monotonic_ns()
    port_file = work_dir / f"sitl-ports-{stamp}.json"
    log_path = work_dir / f"sitl-{stamp}.log"
    args = venv_script("vehicle-sim") + ["--speedup", speedup, "--port-file", str(port_file)]
    for _ in range(links):
        args += ["--connect", "udpin:127.0.0.1:0"]
    args += list(extra)
    log = open(log_path, "wb")  # noqa: SIM115 - handed to the child
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
    log.close()
    deadline = time.monotonic() + STARTUP_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"vehicle-sim exited with {proc.returncode}: {log_path.read_text()[-2000:]}")
        if port_file.exists():
            ports = json.loads(port_file.read_text())["ports"]
            return SitlProcess(proc, [int(p) for p in ports], log_path)
        time.sleep(0.05)
    proc.kill()
    proc.wait(5)
    raise RuntimeError(f"vehicle-sim wrote no port file within {STARTUP_S:g} s: {log_path.read_text()[-2000:]}")


@pytest.fixture
def sitl_factory(tmp_path: Path) -> Iterator[Callable[..., SitlProcess]]:
    """Start SITLs on demand (args passed to vehicle-sim); all are stopped afterwards."""
    started: list[SitlProcess] = []

    def make(*extra: str, links: int = 1, speedup: str = DEFAULT_SPEEDUP) -> SitlProcess:
        sitl = start_sitl(tmp_path / "sitl", *extra, links=links, speedup=speedup)
        started.append(sitl)
        return sitl

    yield make
    for sitl in started:
        sitl.stop()


@pytest.fixture
def sitl(sitl_factory: Callable[..., SitlProcess]) -> SitlProcess:
    """One SITL at DEFAULT_SPEEDUP, listening on two ephemeral ports (a GCS link and a spare one)."""
    return sitl_factory(links=2)


# ------------------------------------------------------------------------------------------ lossy relay


def mavlink_msgid(packet: bytes) -> int | None:
    """Message id of a raw MAVLink 1/2 packet (None if it is not one)."""
    if len(packet) >= 10 and packet[0] == 0xFD:
        return packet[7] | packet[8] << 8 | packet[9] << 16
    if len(packet) >= 6 and packet[0] == 0xFE:
        return packet[5]
    return None


@dataclass
class RelayStats:
    """What the relay did to each direction (up: ground station -> vehicle, down: vehicle -> ground station)."""

    forwarded: dict[str, int] = field(default_factory=lambda: {"up": 0, "down": 0})
    dropped: dict[str, int] = field(default_factory=lambda: {"up": 0, "down": 0})
    duplicated: dict[str, int] = field(default_factory=lambda: {"up": 0, "down": 0})
    delayed: dict[str, int] = field(default_factory=lambda: {"up": 0, "down": 0})


class LossyRelay:
    """UDP forwarder between one ground station and one vehicle that drops, duplicates and reorders packets.

    Reordering: a packet chosen for it is held back a random 1..max_delay_s while later ones pass. `drop_if`
    (direction, packet) -> bool drops chosen packets deterministically; `cut()` drops everything.
    Randomness comes only from the numpy Generator `rng` (default: seeded by `seed`).
    """

    def __init__(
        self,
        vehicle_port: int,
        *,
        loss: float = 0.2,
        duplicate: float = 0.05,
        reorder: float = 0.05,
        max_delay_s: float = 0.02,
        seed: int = 0,
        rng: np.random.Generator | None = None,
        drop_if: Callable[[str, bytes], bool] | None = None,
    ) -> None:
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.loss = loss
        self.duplicate = duplicate
        self.reorder = reorder
        self.max_delay_s = max_delay_s
        self.drop_if = drop_if
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.stats = RelayStats()
        self.cut_up = False
        self.cut_down = False
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the ground station talks to this
        self._front.bind(("127.0.0.1", 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # this talks to the vehicle
        self._back.bind(("127.0.0.1", 0))
        self._gcs: tuple[str, int] | None = None
        self._held: list[tuple[float, int, str, bytes]] = []
        self._counter = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="lossy-relay", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self._front.getsockname()[1]

    @property
    def url(self) -> str:
        """Connection string for the ground station."""
        return f"udpout:127.0.0.1:{self.port}"

    def cut(self) -> None:
        """Drop everything, both ways, from now on."""
        self.cut_up = self.cut_down = True

    def restore(self) -> None:
        """Forward again (still lossy)."""
        self.cut_up = self.cut_down = False

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._front.close()
        self._back.close()

    def _emit(self, direction: str, packet: bytes) -> None:
        if direction == "up":
            self._back.sendto(packet, self.vehicle)
        elif self._gcs is not None:
            self._front.sendto(packet, self._gcs)
        self.stats.forwarded[direction] += 1

    def _handle(self, direction: str, packet: bytes, now: float) -> None:
        if (direction == "up" and self.cut_up) or (direction == "down" and self.cut_down):
            self.stats.dropped[direction] += 1
            return
        if self.drop_if is not None and self.drop_if(direction, packet):
            self.stats.dropped[direction] += 1
            return
        if self.rng.random() < self.loss:
            self.stats.dropped[direction] += 1
            return
        copies = 2 if self.rng.random() < self.duplicate else 1
        if copies == 2:
            self.stats.duplicated[direction] += 1
        for _ in range(copies):
            if self.rng.random() < self.reorder:
                self.stats.delayed[direction] += 1
                self._counter += 1
                due = now + float(self.rng.uniform(0.001, self.max_delay_s))
                heapq.heappush(self._held, (due, self._counter, direction, packet))
            else:
                self._emit(direction, packet)

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._front, selectors.EVENT_READ, "up")
        sel.register(self._back, selectors.EVENT_READ, "down")
        while not self._stop.is_set():
            now = time.monotonic()
            while self._held and self._held[0][0] <= now:
                _, _, direction, packet = heapq.heappop(self._held)
                if not ((direction == "up" and self.cut_up) or (direction == "down" and self.cut_down)):
                    self._emit(direction, packet)
            timeout = 0.05 if not self._held else max(0.0, self._held[0][0] - now)
            for key, _ in sel.select(timeout):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                try:
                    packet, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if key.data == "up":
                    self._gcs = addr
                elif addr != self.vehicle:
                    continue
                self._handle(key.data, packet, time.monotonic())
        sel.close()


@pytest.fixture
def lossy_relay() -> Iterator[Callable[..., LossyRelay]]:
    """Factory: lossy_relay(vehicle_port, loss=..., seed=...) -> a running LossyRelay, closed afterwards."""
    relays: list[LossyRelay] = []

    def make(vehicle_port: int, **kwargs: object) -> LossyRelay:
        relay = LossyRelay(vehicle_port, **kwargs)  # type: ignore[arg-type]
        relays.append(relay)
        return relay

    yield make
    for relay in relays:
        relay.close()


# ------------------------------------------------------------------------------------------ MAVProxy


class MavProxy:
    """MAVProxy (the PyPI package) as a second ground station, driven through its stdin like a user would."""

    def __init__(self, master_url: str, work_dir: Path) -> None:
        work_dir.mkdir(parents=True, exist_ok=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self.proc = subprocess.Popen(
            venv_script("mavproxy.py")
            + [
                "--master",
                master_url,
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
            env={**os.environ, "MAVLINK20": "1"},
        )
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait_for(self, needle: str, timeout_s: float = 30.0) -> str:
        """The first output line containing needle (AssertionError with recent output otherwise)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            self.seen.append(line)
            if needle in line:
                return line
        raise AssertionError(f"MAVProxy never printed {needle!r}; last output: {self.seen[-15:]}")

    def close(self) -> None:
        """'exit' as a user would; SIGTERM (MAVProxy's quit handler) if it lingers; SIGKILL as the last resort."""
        if self.proc.poll() is not None:
            return
        try:
            self.send("exit")
            assert self.proc.stdin is not None
            self.proc.stdin.close()
            self.proc.wait(3)
            return
        except (BrokenPipeError, OSError, subprocess.TimeoutExpired):
            pass
        stop_process(self.proc, grace_s=5)


@pytest.fixture
def mavproxy(tmp_path: Path) -> Iterator[Callable[[str], MavProxy]]:
    """Factory: mavproxy(master_url) -> a running MAVProxy; exited afterwards."""
    started: list[MavProxy] = []

    def make(master_url: str) -> MavProxy:
        proxy = MavProxy(master_url, tmp_path / f"mavproxy-{len(started)}")
        started.append(proxy)
        return proxy

    yield make
    for proxy in started:
        proxy.close()
