"""``gcs learn DEMO [--out MISSION] [--rrd FILE] [--json]``: subgoals from a demonstration, optionally as a
mission file (carrying the learning settings, see :mod:`groundstation.mission.provenance`) and a recording."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from groundstation.cli.common import EXIT_OK, Progress, UsageError, add_viewer_options, maybe_view
from groundstation.cli.options import (
    add_learn_options,
    add_mission_options,
    learn_settings,
    mission_options,
    offline_limits,
)
from groundstation.cli.report_text import format_learn_table
from groundstation.ingest.demonstration import DemoFormatError
from groundstation.learning.pipeline import LearnResult, LearnSettings, learn_file
from groundstation.mission.files import MissionFileError, write_mission
from groundstation.mission.items import Mission, subgoals_to_mission
from groundstation.mission.provenance import provenance_record
from groundstation.mission.validate import ArenaLimits, MissionRejected, validate_mission
from vehicle_sim.model.geodesy import DEFAULT_HOME, Home


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs learn``."""
    p.add_argument("demo", type=Path, metavar="DEMO", help="demonstration CSV (t,y,z,theta[,vy,vz,omega])")
    p.add_argument("--out", type=Path, metavar="MISSION",
                   help="write the mission: QGC WPL 110 (.waypoints, .txt) or QGroundControl .plan")
    p.add_argument("--rrd", type=Path, metavar="FILE", help="write a Rerun recording of the result")
    add_viewer_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_learn_options(p)
    add_mission_options(p, offline=True)
    p.set_defaults(func=run)


def run_learning(demo: Path, settings: LearnSettings, progress: Progress) -> LearnResult:
    """Learn from ``demo`` with these settings; bad files raise UsageError."""
    def on_sweep(sweep: int, partitions: int, log_post: float) -> None:
        progress(f"sweep {sweep}/{settings.sweeps or 'auto'}: {partitions} partitions, log posterior {log_post:.1f}")

    try:
        return learn_file(demo, settings, progress=on_sweep)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from exc


def build_mission(learned: LearnResult, args: argparse.Namespace, home: Home, limits: ArenaLimits,
                  settings: LearnSettings) -> Mission:
    """Subgoals -> validated mission that records how it was learned; outside the limits: UsageError (exit 2)."""
    if not learned.result.sequence:
        raise UsageError(f"{learned.demo.source}: no subgoal was visited long enough to make a mission")
    mission = subgoals_to_mission(learned.result.subgoals, learned.result.sequence, home, mission_options(args))
    try:
        validate_mission(mission, limits)
    except MissionRejected as exc:
        raise UsageError(str(exc)) from None
    return dataclasses.replace(mission, provenance=provenance_record(settings, learned.demo.source))


def run(args: argparse.Namespace) -> int:
    """``gcs learn``."""
    settings = learn_settings(args)
    result = run_learning(args.demo, settings, Progress(enabled=True))
    out: dict = result.as_json()
    if args.out is not None:
        mission = build_mission(result, args, args.home or DEFAULT_HOME, offline_limits(args), settings)
        try:
            write_mission(args.out, mission)
        except MissionFileError as exc:
            raise UsageError(str(exc)) from None
        out["mission"] = {"path": str(args.out), "items": len(mission)}
    if args.rrd is not None:
        from groundstation.review.rerun_log import write_learn_recording  # only with --rrd: rerun is slow to import

        write_learn_recording(args.rrd, result)
        out["rrd"] = str(args.rrd)
    if args.json:
        print(json.dumps(out))
    else:
        print(format_learn_table(result))
        if args.out is not None:
            print(f"mission: {args.out} ({out['mission']['items']} items)")
        if args.rrd is not None:
            print(f"recording: {args.rrd}")
    maybe_view(args, args.rrd)
    return EXIT_OK
