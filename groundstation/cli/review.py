"""``gcs review TLOG --rrd FILE [--demo DEMO]``: a telemetry log (ours or another ground station's) as a Rerun
recording; with --demo, the demonstration re-learned with the settings the flown mission was learned with."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from groundstation.cli.common import EXIT_OK, UsageError, add_viewer_options, maybe_view
from groundstation.review.flight import review_tlog


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs review``."""
    p.add_argument("tlog", type=Path, metavar="TLOG")
    p.add_argument("--rrd", type=Path, metavar="FILE", required=True, help="recording to write")
    p.add_argument("--demo", type=Path, metavar="DEMO", help="also show this demonstration and its subgoals")
    add_viewer_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``gcs review``."""
    if not args.tlog.is_file():
        raise UsageError(f"{args.tlog}: no such telemetry log")
    summary = review_tlog(args.tlog, args.rrd, demo_path=args.demo)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.tlog}: {summary['positions']} positions, {summary['attitudes']} attitudes, "
              f"{summary['events']} events, mission of {summary['mission_items']} items -> {args.rrd}")
    maybe_view(args, args.rrd)
    return EXIT_OK
