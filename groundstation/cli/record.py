"""``gcs record --connect URL --out DEMO.csv``: a demonstration from a vehicle's pose stream."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from groundstation.cli.common import EXIT_OK, Progress, positive_float, writable_outputs
from groundstation.cli.session import SessionConfig, add_connection_options, vehicle_session
from groundstation.flight.record import record_demonstration


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs record``."""
    add_connection_options(p, bundled=False)
    p.add_argument("--out", type=Path, metavar="DEMO.csv", required=True)
    p.add_argument(
        "--duration",
        type=positive_float,
        default=None,
        metavar="S",
        help="stop after this many seconds of vehicle time",
    )
    p.add_argument(
        "--no-wait-finish",
        action="store_true",
        help="do not stop on the SITL's 'carry: finished' message (use --duration or Ctrl-C)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``gcs record``."""
    writable_outputs(args.out)
    with vehicle_session(SessionConfig.from_args(args)) as session:
        summary = record_demonstration(
            session.link,
            args.out,
            duration_s=args.duration,
            until_text=None if args.no_wait_finish else "carry: finished",
            progress=Progress(enabled=not args.json, after_s=0.0),
        )
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"recorded {summary['samples']} samples ({summary['duration_s']:.1f} s) to {args.out}")
    return EXIT_OK
