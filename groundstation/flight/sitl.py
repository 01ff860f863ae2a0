"""The bundled SITL as a subprocess: started on an ephemeral loopback port, stopped afterwards.

The ground station never reaches into the SITL: it starts ``vehicle-sim``
listening on ``udpin:127.0.0.1:0``, reads the bound port from the port file the
SITL writes atomically, and talks to it over MAVLink like any other vehicle.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import TracebackType


class SitlError(RuntimeError):
    """The bundled SITL could not be started."""


class BundledSitl:
    """``with BundledSitl(speedup=20) as sitl: Link.connect(sitl.url)``."""

    def __init__(
        self,
        speedup: float | str = 1.0,
        *,
        seed: int = 0,
        home: str | None = None,
        extra_args: tuple[str, ...] = (),
        start_timeout_s: float = 30.0,
    ) -> None:
        self.speedup = speedup
        self.seed = seed
        self.home = home
        self.extra_args = extra_args
        self.start_timeout_s = start_timeout_s
        self.proc: subprocess.Popen[bytes] | None = None
        self.url = ""
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self.stderr_path: Path | None = None

    def start(self) -> str:
        """Start the SITL and return the connection URL for the ground station."""
        self._tmp = tempfile.TemporaryDirectory(prefix="gcs-sitl-")
        port_file = Path(self._tmp.name) / "ports.json"
        self.stderr_path = Path(self._tmp.name) / "stderr.txt"
        cmd = [
            sys.executable,
            "-m",
            "vehicle_sim",
            "--connect",
            "udpin:127.0.0.1:0",
            "--speedup",
            str(self.speedup),
            "--seed",
            str(self.seed),
            "--port-file",
            str(port_file),
            "--exit-with-parent",
            str(os.getpid()),
            *self.extra_args,
        ]
        if self.home:
            cmd += ["--home", self.home]
        with open(self.stderr_path, "wb") as err:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err)
        deadline = time.monotonic() + self.start_timeout_s
        while not port_file.exists():
            if self.proc.poll() is not None:
                raise SitlError(f"bundled SITL exited at start (status {self.proc.returncode}): {self._stderr_tail()}")
            if time.monotonic() > deadline:
                self.stop()
                raise SitlError(f"bundled SITL did not start within {self.start_timeout_s:g} s")
            time.sleep(0.02)
        ports = json.loads(port_file.read_text())["ports"]
        port = ports[0]["port"] if isinstance(ports[0], dict) else int(ports[0])
        self.url = f"udpout:127.0.0.1:{port}"
        return self.url

    def _stderr_tail(self) -> str:
        if self.stderr_path is None or not self.stderr_path.exists():
            return ""
        lines = self.stderr_path.read_text(errors="replace").strip().splitlines()
        return lines[-1] if lines else ""

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the SITL (SIGINT, then SIGKILL if it does not exit)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> BundledSitl:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
