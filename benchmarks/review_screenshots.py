"""Screenshots of the Rerun review recordings as a user first sees them, for the README and ``docs/review.md``.

A documented tool, not part of the test suite (the recordings' structure is tested in-process in
``tests/groundstation/review/``). It

1. makes the recordings the way a user does: ``gcs fly missions/square.csv --speedup 20 --rrd ...``,
   ``gcs fly missions/flip.csv ...`` and ``gcs learn missions/square.csv --rrd ...``
   (or takes existing ``.rrd`` files with ``--rrd NAME=PATH``);
2. serves each with ``rerun --serve-web`` (which keeps about one core busy while it runs);
3. opens the web viewer in headless Chromium from Debian's package (``apt-get install -y chromium``)
   with software WebGL (SwiftShader), driven over the Chrome DevTools protocol;
4. waits on real time until the viewer has drawn (tens of seconds under software WebGL: the page is
   captured every few seconds until two captures in a row are identical) and saves the PNG of the
   default layout, in the light theme (Chromium's default) and, with ``--dark``, the dark theme too.

Usage (from the repository root, in the project's venv with the ``docs`` extra)::

    pip install -e '.[docs]'
    python benchmarks/review_screenshots.py                  # -> docs/images/{square,flip,learn}.png
    python benchmarks/review_screenshots.py --out docs/images/before --dark
    python benchmarks/review_screenshots.py --rrd square=/tmp/square.rrd --only square
    python benchmarks/review_screenshots.py --only square --hover square=394,369   # + square-hover.png

Chromium and the viewer's server run under ``nice -n 10`` and are stopped when a capture is done.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
]
RECORDINGS = {
    "square": ["fly", str(MISSIONS / "square.csv"), "--speedup", "20", "--quiet"],
    "flip": ["fly", str(MISSIONS / "flip.csv"), "--speedup", "20", "--quiet"],
    "learn": ["learn", str(MISSIONS / "square.csv")],
}
"""Recording name -> ``gcs`` arguments (``--rrd FILE`` is appended)."""


def free_port() -> int:
    """A TCP port nobody listens on right now (the OS picks it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_recording(name: str, workdir: Path) -> Path:
    """Run ``gcs`` as a user would and return the ``.rrd`` it wrote."""
    rrd = workdir / f"{name}.rrd"
    cmd = [sys.executable, "-m", "groundstation.cli.main", *RECORDINGS[name], "--rrd", str(rrd)]
    if RECORDINGS[name][0] == "fly":
        cmd += ["--tlog", str(workdir / f"{name}.tlog")]
    with open(workdir / f"{name}.gcs.log", "wb") as log:
        subprocess.run(cmd, check=True, cwd=workdir, stdout=log, stderr=subprocess.STDOUT)
    return rrd


def wait_for_port(port: int, timeout_s: float) -> None:
    """Block until something accepts TCP connections on ``port`` (a server we just started), or raise."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=2):
                return
        except OSError:
            if time.monotonic() > deadline:
                raise RuntimeError(f"nothing listens on port {port} after {timeout_s:.0f} s") from None
            time.sleep(0.3)


@contextmanager
def started(cmd: list[str], log: Path) -> Iterator[subprocess.Popen]:
    """A niced child process in its own session, stopped on exit with its whole process group (the
    ``rerun`` script runs the viewer binary as a child, Chromium starts helpers)."""
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            ["nice", "-n", "10", *cmd], stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
    try:
        yield proc
    finally:
        stop_group(proc)


def stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM the process group led by ``proc`` (its own session), then SIGKILL what is left after 10 s."""
    for sig, wait_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:  # the leader is gone; wait for the rest of its group
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)


@contextmanager
def served(rrd: Path, workdir: Path) -> Iterator[str]:
    """``rerun --serve-web`` on free ports; yields the web viewer's URL for this recording."""
    web, grpc = free_port(), free_port()
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"
    cmd = [rerun, "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc), str(rrd)]
    with started(cmd, workdir / f"{rrd.stem}.serve.log"):
        wait_for_port(web, 60)
        wait_for_port(grpc, 60)  # the viewer shows its welcome page if it connects before the gRPC server is up
        yield f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"


class DevTools:
    """A minimal Chrome DevTools protocol client over one page's websocket: send a command, get its result."""

    def __init__(self, ws_url: str) -> None:
        import websocket  # the optional 'docs' extra: websocket-client

        self._ws = websocket.create_connection(ws_url, timeout=120, suppress_origin=True)
        self._next_id = 0

    def call(self, method: str, **params) -> dict:
        """Send one command and return its ``result`` (events that arrive meanwhile are dropped)."""
        self._next_id += 1
        self._ws.send(json.dumps({"id": self._next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self._ws.recv())
            if msg.get("id") == self._next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def close(self) -> None:
        """Close the websocket."""
        self._ws.close()


@contextmanager
def chromium(width_px: int, height_px: int, workdir: Path) -> Iterator[DevTools]:
    """Headless Chromium with a fresh profile; yields a DevTools client of its first page."""
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"{CHROMIUM} is missing: apt-get install -y chromium")
    profile = Path(tempfile.mkdtemp(prefix="chromium-", dir=workdir))
    cmd = [
        CHROMIUM,
        *CHROMIUM_FLAGS,
        f"--user-data-dir={profile}",
        "--remote-debugging-port=0",
        f"--window-size={width_px},{height_px}",
        "about:blank",
    ]
    with started(cmd, workdir / "chromium.log"):
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not port_file.exists() or not port_file.read_text().strip():
            if time.monotonic() > deadline:
                raise RuntimeError("Chromium did not open its DevTools port within 60 s")
            time.sleep(0.2)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as resp:
            page = next(t for t in json.load(resp) if t["type"] == "page")
        client = DevTools(page["webSocketDebuggerUrl"])
        try:
            client.call(
                "Emulation.setDeviceMetricsOverride",
                width=width_px,
                height=height_px,
                deviceScaleFactor=1,
                mobile=False,
            )
            yield client
        finally:
            client.close()


SETTLED_CAPTURES = 3
"""The page counts as drawn when this many captures in a row are identical."""


def capture_when_settled(client: DevTools, min_wait_s: float, max_wait_s: float, every_s: float) -> bytes:
    """PNG of the page once :data:`SETTLED_CAPTURES` captures ``every_s`` apart are identical (after at
    least ``min_wait_s``; after ``max_wait_s`` the last capture, with a warning)."""
    start = time.monotonic()
    time.sleep(min_wait_s)
    same, last = 0, b""
    while True:
        png = base64.b64decode(client.call("Page.captureScreenshot", format="png")["data"])
        same = same + 1 if png == last else 1
        if same >= SETTLED_CAPTURES:
            return png
        if time.monotonic() - start > max_wait_s:
            print(f"warning: the page did not settle within {max_wait_s:.0f} s", file=sys.stderr)
            return png
        last = png
        time.sleep(every_s)


def hover(client: DevTools, x_px: float, y_px: float, settle_s: float = 3.0) -> bytes:
    """PNG of the page with the mouse resting at ``(x_px, y_px)`` (the viewer's hover text shown)."""
    for dx in (0.0, 1.0, 0.0):  # a small move, so the viewer sees the pointer arrive and rest
        client.call("Input.dispatchMouseEvent", type="mouseMoved", x=x_px + dx, y=y_px)
        time.sleep(settle_s)
    return base64.b64decode(client.call("Page.captureScreenshot", format="png")["data"])


def screenshot(
    url: str,
    out: Path,
    args: argparse.Namespace,
    workdir: Path,
    dark: bool,
    hover_at: tuple[float, float] | None = None,
) -> None:
    """Open ``url`` in a fresh headless Chromium and save the settled page as ``out`` (and, with
    ``hover_at``, the page with the mouse resting there as ``out`` with ``-hover`` added)."""
    with chromium(args.width, args.height, workdir) as client:
        scheme = "dark" if dark else "light"
        client.call("Emulation.setEmulatedMedia", features=[{"name": "prefers-color-scheme", "value": scheme}])
        client.call("Page.navigate", url=url)
        pngs = {out: capture_when_settled(client, args.min_wait_s, args.max_wait_s, args.every_s)}
        if hover_at is not None:
            pngs[out.with_name(f"{out.stem}-hover.png")] = hover(client, *hover_at)
    for path, png in pngs.items():
        path.write_bytes(png)
        print(f"{path}: {len(png) / 1024:.0f} kB", file=sys.stderr)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "images", help="folder for the PNGs")
    p.add_argument("--only", nargs="+", choices=sorted(RECORDINGS), default=sorted(RECORDINGS))
    p.add_argument(
        "--rrd", action="append", default=[], metavar="NAME=PATH", help="use an existing recording instead of making it"
    )
    p.add_argument("--dark", action="store_true", help="also save NAME-dark.png in the dark theme")
    p.add_argument("--width", type=int, default=1600)
    p.add_argument("--height", type=int, default=1000)
    p.add_argument("--min-wait-s", type=float, default=30.0, help="real time before the first capture")
    p.add_argument("--max-wait-s", type=float, default=240.0, help="capture anyway after this long")
    p.add_argument("--every-s", type=float, default=5.0, help="real time between captures")
    p.add_argument("--keep", type=Path, help="keep the recordings and logs in this folder")
    p.add_argument(
        "--hover",
        action="append",
        default=[],
        metavar="NAME=X,Y",
        help="also save NAME-hover.png with the mouse resting at pixel X,Y (e.g. on a subgoal)",
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Make (or take) the recordings, serve each, and save its screenshots."""
    args = parse_args(argv)
    given = dict(item.split("=", 1) for item in args.rrd)
    hovers = {name: tuple(float(v) for v in at.split(",")) for name, at in (h.split("=", 1) for h in args.hover)}
    args.out.mkdir(parents=True, exist_ok=True)
    workdir = args.keep or Path(tempfile.mkdtemp(prefix="review-shots-"))
    workdir.mkdir(parents=True, exist_ok=True)
    try:
        for name in args.only:
            rrd = Path(given[name]).resolve() if name in given else make_recording(name, workdir)
            with served(rrd, workdir) as url:
                screenshot(url, args.out / f"{name}.png", args, workdir, dark=False, hover_at=hovers.get(name))
                if args.dark:
                    screenshot(url, args.out / f"{name}-dark.png", args, workdir, dark=True)
    finally:
        if args.keep is None:
            shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
