"""The vehicle session every ``gcs`` command that talks to a vehicle runs in: the bundled SITL started and
stopped when there is no ``--connect``, the tlog, the link (signed with ``--signing-key``), and the mapping of
errors to exit statuses (bad usage or input: 2; link, vehicle or SITL failures: 1). Written once here, used by
``fly``, ``upload``, ``download`` and ``record``.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

from groundstation.cli.common import Progress, RuntimeFailure, UsageError, positive_float
from groundstation.flight.fly import FlightFailed, Interrupted
from groundstation.flight.sitl import BundledSitl, SitlError
from groundstation.mavlink.link import Link, LinkError
from groundstation.mission.validate import MissionRejected
from groundstation.wire.tlog import TlogWriter
from vehicle_sim.protocol.signing import Signing, SigningKeyError, parse_signing_key

CONNECT_TIMEOUT_S = 15.0
RUNTIME_ERRORS = (LinkError, FlightFailed, SitlError, OSError)
"""Exceptions that mean exit status 1."""


def add_connection_options(p: argparse.ArgumentParser, *, bundled: bool) -> None:
    """--connect (required unless the command can start the bundled SITL), --signing-key, and --speedup of the
    bundled SITL."""
    if bundled:
        p.add_argument(
            "--connect",
            metavar="URL",
            default=None,
            help="vehicle connection (pymavlink string: udpin:, udpout:, tcp:, serial); default: start "
            "the bundled SITL",
        )
        p.add_argument("--speedup", type=positive_float, default=1.0, help="bundled SITL speed-up (default 1)")
    else:
        p.add_argument("--connect", metavar="URL", required=True, help="vehicle connection (pymavlink string)")
    p.add_argument(
        "--signing-key",
        metavar="PASSPHRASE|@KEYFILE",
        default=None,
        help="sign the link with MAVLink 2 signing: the key is SHA-256 of the passphrase (as MAVProxy's "
        "'signing setup'), or read from a key file written by 'gcs signing-key'; unsigned packets "
        "from the vehicle are then dropped",
    )


def signing_config(value: str | None) -> Signing | None:
    """The signing of a ``--signing-key`` value, or None (UsageError for a bad passphrase or key file)."""
    if value is None:
        return None
    try:
        return Signing(parse_signing_key(value))
    except SigningKeyError as exc:
        raise UsageError(f"--signing-key: {exc}") from None


@dataclass(frozen=True)
class SessionConfig:
    """How a command reaches its vehicle: a connection string, or the bundled SITL started with these
    arguments; the link's signing key; the telemetry log."""

    connect: str | None
    """pymavlink connection string; None: start the bundled SITL."""
    signing_key: str | None = None
    """``--signing-key`` as given (passphrase or @KEYFILE)."""
    speedup: float = 1.0
    seed: int = 0
    sitl_args: tuple[str, ...] = ()
    """More ``vehicle-sim`` arguments for the bundled SITL (its model and disturbances)."""
    tlog_path: Path | None = None

    @staticmethod
    def from_args(
        args: argparse.Namespace, *, sitl_args: tuple[str, ...] = (), tlog_path: Path | None = None
    ) -> SessionConfig:
        """The session of a command's connection options."""
        return SessionConfig(
            connect=args.connect,
            signing_key=getattr(args, "signing_key", None),
            speedup=getattr(args, "speedup", 1.0),
            seed=getattr(args, "seed", 0),
            sitl_args=sitl_args,
            tlog_path=tlog_path,
        )


@dataclass
class VehicleSession:
    """What a command has while it talks to the vehicle."""

    link: Link
    url: str
    sitl: BundledSitl | None
    tlog: TlogWriter | None

    tlog_error_taken: bool = False

    def take_tlog_error(self) -> str | None:
        """The tlog's write failure (a full disk), for a command that reports it beside its own result; one that
        does not take it gets it from :func:`vehicle_session` as a RuntimeFailure once the session is over."""
        self.tlog_error_taken = True
        return None if self.tlog is None or self.tlog.error is None else str(self.tlog.error)

    @property
    def bundled(self) -> bool:
        """The vehicle is the bundled SITL (it stops when the command ends)."""
        return self.sitl is not None


def _open_link(url: str, tlog: TlogWriter | None, signing: Signing | None, timeout_s: float) -> Link:
    try:
        return Link.connect(url, tlog=tlog, timeout_s=timeout_s, signing=signing)
    except ValueError as exc:
        raise UsageError(f"--connect {url}: {exc}") from None


@contextlib.contextmanager
def vehicle_session(
    config: SessionConfig,
    *,
    progress: Callable[[str], None] = Progress(enabled=False),
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
) -> Iterator[VehicleSession]:
    """Start the bundled SITL if ``config.connect`` is None, open the tlog (if a path is given) and the link;
    close them all however the block ends. Link, flight and SITL errors leave it as RuntimeFailure (exit 1, the
    tlog named), a mission the vehicle's arena refuses as UsageError (exit 2); a command refused that way leaves
    no tlog behind (unless the file was there before). A tlog the disk could not take never stops the session:
    it is a RuntimeFailure naming the file once the block is over (:meth:`VehicleSession.take_tlog_error`)."""
    signing = signing_config(config.signing_key)
    tlog_path = config.tlog_path
    suffix = f" (telemetry log: {tlog_path})" if tlog_path is not None else ""
    new_tlog = tlog_path is not None and not tlog_path.exists()
    refused = False
    sitl: BundledSitl | None = None
    tlog: TlogWriter | None = None
    link: Link | None = None
    session: VehicleSession | None = None
    try:
        url = config.connect
        if url is None:
            # (signing is set exactly when the key is)
            extra = ("--signing-key", config.signing_key) if config.signing_key is not None else ()
            sitl = BundledSitl(speedup=config.speedup, seed=config.seed, extra_args=extra + config.sitl_args)
            url = sitl.start()
            progress(f"bundled SITL started (speedup {config.speedup:g}) on {url}")
        if tlog_path is not None:
            tlog = TlogWriter(tlog_path)
        link = _open_link(url, tlog, signing, connect_timeout_s)
        session = VehicleSession(link, url, sitl, tlog)
        yield session
    except MissionRejected as exc:
        refused = True
        raise UsageError(str(exc)) from None
    except UsageError:
        refused = True
        raise
    except RUNTIME_ERRORS as exc:
        raise RuntimeFailure(f"{exc}{suffix}") from None
    finally:
        try:
            if link is not None:
                link.close()
        finally:
            try:
                if tlog is not None:
                    tlog.close()
                    if refused and new_tlog and tlog_path is not None:  # refused before anything flew
                        tlog_path.unlink(missing_ok=True)
            finally:
                if sitl is not None:  # stopped whatever failed before it
                    sitl.stop()
    if session is not None and not session.tlog_error_taken and tlog is not None and tlog.error is not None:
        raise RuntimeFailure(str(tlog.error))


@contextlib.contextmanager
def interrupts_raised() -> Iterator[None]:
    """While inside: SIGINT and SIGTERM raise :class:`Interrupted` (with the signal's name) in the main thread,
    so a flight can be brought to a safe state, the tlog closed and the command ended with status 130."""
    if sys.platform == "win32":  # pragma: no cover - SIGTERM cannot be caught there
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Interrupted(signal.Signals(signum).name)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
