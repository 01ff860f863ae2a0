"""``vehicle-sim``: run the SITL as a MAVLink vehicle over UDP: the planar quadrotor (default) or, with
``--model quad3d``, a multirotor in three dimensions (wind, gusts and GPS noise with ``--wind-mps``,
``--gust-mps``, ``--gps-noise-m``, seeded by ``--seed``)."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable

from vehicle_sim.carry import CarryFileError, load_track
from vehicle_sim.mavlink.endpoint import LinkSpec
from vehicle_sim.mavlink.peers import DEFAULT_MAX_PEERS, PEER_TIMEOUT_S
from vehicle_sim.protocol.geodesy import parse_home
from vehicle_sim.protocol.signing import SigningKeyError, parse_signing_key


def _speedup(text: str) -> float:
    if text.strip().lower() == "max":
        return math.inf
    try:
        k = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--speedup wants a positive number or 'max', got {text!r}") from None
    if not (k > 0 and math.isfinite(k)):
        raise argparse.ArgumentTypeError(f"--speedup must be > 0, got {text!r}")
    return k


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--param wants NAME=VALUE, got {text!r}")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {name}: value {value!r} is not a number") from None


def build_parser() -> argparse.ArgumentParser:
    """The ``vehicle-sim`` argument parser."""
    p = argparse.ArgumentParser(prog="vehicle-sim", description=__doc__)
    p.add_argument(
        "--connect",
        action="append",
        metavar="URL",
        help="udpout:HOST:PORT (send there) or udpin:HOST:PORT (listen; PORT 0 = ephemeral); "
        "repeatable; default udpout:127.0.0.1:14550",
    )
    p.add_argument(
        "--speedup", type=_speedup, default=1.0, metavar="K", help="sim time / wall time, or 'max' (default 1)"
    )
    p.add_argument("--home", default="42.3601,-71.0942,10", metavar="LAT,LON,ALT", help="home (deg, deg, m AMSL)")
    p.add_argument("--seed", type=int, default=0, help="seed of the telemetry noise (default 0)")
    p.add_argument("--duration", type=float, default=None, metavar="SIM_S", help="exit after this much sim time")
    p.add_argument("--carry", metavar="DEMO.csv", help="carried mode: follow this demonstration (t,y,z,theta) disarmed")
    p.add_argument("--carry-loop", action="store_true", help="replay the carried demonstration forever")
    p.add_argument(
        "--carry-delay",
        type=float,
        default=2.0,
        metavar="S",
        help="hold the first pose this long (sim s) after the first GCS heartbeat (default 2)",
    )
    p.add_argument(
        "--carry-set-down",
        type=float,
        default=3.0,
        metavar="S",
        help="set the carried vehicle down (on the floor under its last position, upright, armable) this long (sim "
        "s) after the demonstration ends (default 3; never with --carry-loop)",
    )
    p.add_argument(
        "--param", action="append", type=_param, default=[], metavar="NAME=VALUE", help="set a parameter at boot"
    )
    p.add_argument("--port-file", metavar="PATH", help="write the bound local ports as JSON here (atomically)")
    p.add_argument(
        "--exit-with-parent",
        type=int,
        default=None,
        metavar="PID",
        help="stop when process PID (the ground station that started this SITL) is gone, however it ended",
    )
    p.add_argument(
        "--max-peers",
        type=int,
        default=DEFAULT_MAX_PEERS,
        metavar="N",
        help=f"ground stations (GCS heartbeat senders) served telemetry at once (default {DEFAULT_MAX_PEERS})",
    )
    p.add_argument(
        "--peer-timeout",
        type=float,
        default=PEER_TIMEOUT_S,
        metavar="S",
        help=f"wall seconds without a GCS heartbeat before a peer stops receiving telemetry "
        f"(default {PEER_TIMEOUT_S:g})",
    )
    p.add_argument(
        "--signing-key",
        metavar="PASSPHRASE|@KEYFILE",
        help="MAVLink 2 signing: key = SHA-256 of the passphrase (MAVProxy 'signing setup'); "
        "@KEYFILE holds 64 hex digits (the key) or a passphrase; unsigned packets are then refused",
    )
    p.add_argument(
        "--model",
        choices=("planar", "quad3d"),
        default="planar",
        help="vehicle model: planar (default) or quad3d (3-D multirotor, ArduCopter-like defaults)",
    )
    p.add_argument("--wind-mps", type=float, default=0.0, metavar="M_S", help="quad3d: steady wind speed (default 0)")
    p.add_argument(
        "--gust-mps", type=float, default=0.0, metavar="M_S", help="quad3d: gust standard deviation (default 0)"
    )
    p.add_argument(
        "--gps-noise-m",
        type=float,
        default=0.0,
        metavar="M",
        help="quad3d: wandering GPS error, horizontal standard deviation (default 0)",
    )
    return p


def _check_disturbances(args: argparse.Namespace) -> None:
    for name in ("wind_mps", "gust_mps", "gps_noise_m"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {value}")
        if value > 0.0 and args.model != "quad3d":
            raise ValueError(f"--{name.replace('_', '-')} needs --model quad3d")


PARENT_POLL_S = 0.5
"""How often a SITL started with ``--exit-with-parent`` looks for its parent."""


def watch_parent(pid: int, on_gone: Callable[[], None], poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """Call ``on_gone`` once process ``pid`` is no longer this process's parent (it exited, was killed -9, or
    crashed: the orphan is re-parented), from a daemon thread; a bundled SITL never outlives its ground station."""

    def watch() -> None:
        while os.getppid() == pid:
            time.sleep(poll_s)
        on_gone()

    thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
    thread.start()
    return thread


def _write_port_file(path: str, data: dict) -> None:
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".ports-", dir=d)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def main(argv: list[str] | None = None) -> int:
    """Run the SITL until a signal or ``--duration``; exit status 0, 1 (socket) or 2 (bad usage)."""
    args = build_parser().parse_args(argv)
    urls = args.connect or ["udpout:127.0.0.1:14550"]
    try:
        links = [LinkSpec.parse(u) for u in urls]
        try:
            home = parse_home(args.home)
        except ValueError as exc:
            raise ValueError(f"--home: {exc}") from None
        if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
            raise ValueError(f"--duration must be > 0, got {args.duration}")
        carry = load_track(args.carry) if args.carry else None
        if args.carry_loop and carry is None:
            raise ValueError("--carry-loop needs --carry")
        if not (args.carry_delay >= 0 and math.isfinite(args.carry_delay)):
            raise ValueError(f"--carry-delay must be >= 0, got {args.carry_delay}")
        if not (args.carry_set_down >= 0 and math.isfinite(args.carry_set_down)):
            raise ValueError(f"--carry-set-down must be >= 0, got {args.carry_set_down}")
        if args.max_peers < 1:
            raise ValueError(f"--max-peers must be >= 1, got {args.max_peers}")
        if not (args.peer_timeout > 0 and math.isfinite(args.peer_timeout)):
            raise ValueError(f"--peer-timeout must be > 0, got {args.peer_timeout}")
        key = parse_signing_key(args.signing_key) if args.signing_key is not None else None
        _check_disturbances(args)
    except (ValueError, CarryFileError, SigningKeyError) as exc:
        print(f"vehicle-sim: error: {exc}", file=sys.stderr)
        return 2
    from vehicle_sim.sim import SimOptions, Vehicle  # heavy imports after argument checks

    opts = SimOptions(
        links=links,
        speedup=args.speedup,
        home=home,
        seed=args.seed,
        duration_s=args.duration,
        carry=carry,
        carry_loop=args.carry_loop,
        carry_delay_s=args.carry_delay,
        carry_set_down_s=None if args.carry_loop else args.carry_set_down,
        params=dict(args.param),
        max_peers=args.max_peers,
        peer_timeout_s=args.peer_timeout,
        signing_key=key,
        model=args.model,
        wind_m_s=args.wind_mps,
        gust_m_s=args.gust_mps,
        gps_noise_m=args.gps_noise_m,
    )
    try:
        vehicle = Vehicle(opts)
    except ValueError as exc:
        print(f"vehicle-sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"vehicle-sim: error: cannot open socket: {exc}", file=sys.stderr)
        return 1

    def stop(signum, frame):  # noqa: ARG001
        vehicle.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    if args.exit_with_parent is not None:
        watch_parent(args.exit_with_parent, lambda: setattr(vehicle, "running", False))
    ports = vehicle.endpoint.local_ports()
    if args.port_file:
        _write_port_file(args.port_file, {"ports": ports, "connect": urls, "pid": os.getpid()})
    desc = ", ".join(f"{u} (local port {p})" for u, p in zip(urls, ports, strict=True))
    speed = "max" if math.isinf(args.speedup) else f"{args.speedup:g}"
    signed = ", signed" if key is not None else ""
    model = "" if args.model == "planar" else f" model {args.model}"
    print(f"vehicle-sim: ready sysid 1 compid 1{model} speedup {speed}{signed}: {desc}", file=sys.stderr, flush=True)
    vehicle.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
