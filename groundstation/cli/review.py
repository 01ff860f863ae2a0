"""``gcs review LOG --rrd FILE [--demo DEMO]``: a telemetry log (ours or another ground station's) as a Rerun
recording; with --demo, the demonstration re-learned with the settings the flown mission was learned with.

A 3-D log (a ``.tlog`` whose horizontal track leaves its line, a DataFlash ``.bin``, a PX4 ``.ulg``; see
:mod:`groundstation.ingest.frame`, ``--frame`` to choose) is shown in 3-D instead: every flight of it learned
with the default 3-D settings, its path coloured by subgoal, the subgoals labelled, the vehicle's pose over
time and the home (:mod:`groundstation.review.world`). ``--json`` then prints ``frame: "3d"``, ``file``,
``rrd`` and ``flights``: the ``gcs learn --jsonl`` object of each flight."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from groundstation.cli.common import EXIT_OK, UsageError, add_viewer_options, maybe_view, writable_outputs
from groundstation.review.plane import review_tlog


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs review``."""
    p.add_argument("tlog", type=Path, metavar="LOG", help="telemetry log (.tlog), or a 3-D .bin / .ulg")
    p.add_argument(
        "--frame",
        choices=("planar", "3d"),
        default=None,
        help="show the log in the planar or the 3-D view (default: by the log's horizontal motion)",
    )
    p.add_argument("--rrd", type=Path, metavar="FILE", required=True, help="recording to write")
    p.add_argument("--demo", type=Path, metavar="DEMO", help="also show this demonstration and its subgoals")
    add_viewer_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``gcs review``."""
    if not args.tlog.is_file():
        raise UsageError(f"{args.tlog}: no such telemetry log")
    writable_outputs(args.rrd)
    from groundstation.ingest.errors import DemoFormatError
    from groundstation.ingest.frame import choose_frame, csv_is_planar
    from groundstation.profiles import profile_for

    if args.tlog.suffix.lower() == ".csv" and csv_is_planar(args.tlog):  # a 3-D CSV is reviewed in 3-D
        raise UsageError(
            f"{args.tlog}: a demonstration, not a telemetry log (review a flight's log with "
            f"--demo {args.tlog.name} to show it beside the flight)"
        )
    try:
        choice = choose_frame(args.tlog, args.frame)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from None
    profile = profile_for(choice.frame)
    if profile.learns_logs:
        return run_learned(args, profile, choice.streams)
    if args.demo is not None and not args.demo.is_file():
        raise UsageError(f"{args.demo}: no such demonstration")
    try:
        summary = review_tlog(args.tlog, args.rrd, demo_path=args.demo)
    except DemoFormatError as exc:  # the --demo file (the log itself was read above)
        raise UsageError(str(exc)) from None
    return report(
        args,
        summary,
        f"{args.tlog}: {summary['positions']} positions, {summary['attitudes']} attitudes, "
        f"{summary['events']} events, mission of {summary['mission_items']} items -> {args.rrd}",
    )


def report(args: argparse.Namespace, summary: dict, text: str) -> int:
    """The summary as JSON (--json) or ``text``, then the viewer if asked for."""
    print(json.dumps(summary) if args.json else text)
    maybe_view(args, args.rrd)
    return EXIT_OK


def run_learned(args: argparse.Namespace, profile, streams) -> int:
    """``gcs review`` of a log whose flights are learned from it (3-D): each flight learned and drawn."""
    from groundstation.ingest.errors import DemoFormatError
    from groundstation.learning.pipeline import learn_file

    if args.demo is not None:
        raise UsageError(f"{args.tlog}: --demo is for planar flights (a 3-D log is learned from itself)")
    try:
        results = learn_file(args.tlog, profile.learn_settings(), streams=streams)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from None
    summary = profile.write_log_recording(args.rrd, results, str(args.tlog))
    return report(
        args,
        summary,
        f"{args.tlog}: {len(results)} flight(s) in {profile.frame.name}, "
        f"{sum(len(r.subgoals) for r in results)} subgoals learned -> {args.rrd}",
    )
