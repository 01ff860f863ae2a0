"""``gcs``: the ground station's command line.

Every command that produces a result accepts ``--json`` and then prints exactly
one JSON object on stdout; progress and tables go to stderr / stdout as text
otherwise. Exit status: 0 success, 1 runtime failure, 2 bad usage or input.
Errors are one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from groundstation.cli.options import (
    EXIT_FAILURE,
    EXIT_OK,
    EXIT_USAGE,
    Parser,
    Progress,
    RuntimeFailure,
    UsageError,
    add_learn_options,
    add_mission_options,
    add_viewer_options,
    learn_settings,
    mission_options,
    offline_limits,
    positive_float,
)
from groundstation.cli.report_text import format_fly_report, format_learn_table


def build_mission(result, args: argparse.Namespace, home, limits):
    """Subgoals -> validated mission; a mission outside the limits is refused (exit 2)."""
    from groundstation.mission.items import subgoals_to_mission
    from groundstation.mission.validate import MissionRejected, validate_mission

    if not result.result.sequence:
        raise UsageError(f"{result.demo.source}: no subgoal was visited long enough to make a mission")
    mission = subgoals_to_mission(result.result.subgoals, result.result.sequence, home, mission_options(args))
    try:
        validate_mission(mission, limits)
    except MissionRejected as exc:
        raise UsageError(str(exc)) from None
    return mission


# ---------------------------------------------------------------- learn


def run_learning(args: argparse.Namespace, progress: Progress):
    """Learn from ``args.demo`` with the command's options; bad files raise UsageError."""
    from groundstation.ingest.demonstration import DemoFormatError
    from groundstation.learning.pipeline import learn_file

    settings = learn_settings(args)

    def on_sweep(sweep: int, partitions: int, log_post: float) -> None:
        progress(f"sweep {sweep}/{settings.sweeps}: {partitions} partitions, log posterior {log_post:.1f}")

    try:
        return learn_file(args.demo, settings, progress=on_sweep)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from exc


def cmd_learn(args: argparse.Namespace) -> int:
    progress = Progress(enabled=True)
    result = run_learning(args, progress)
    out: dict = result.as_json()
    if args.out is not None:
        from groundstation.mission.files import MissionFileError, write_mission
        from vehicle_sim.model.geodesy import DEFAULT_HOME

        mission = build_mission(result, args, args.home or DEFAULT_HOME, offline_limits(args))
        try:
            write_mission(args.out, mission)
        except MissionFileError as exc:
            raise UsageError(str(exc)) from None
        out["mission"] = {"path": str(args.out), "items": len(mission)}
    if args.rrd is not None:
        from groundstation.review.rerun_log import write_learn_recording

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
    _maybe_view(args, args.rrd)
    return EXIT_OK


# ---------------------------------------------------------------- vehicle commands

MISSION_SUFFIXES = (".waypoints", ".txt", ".plan")


def _read_mission_file(path: Path):
    from groundstation.mission.files import MissionFileError, read_mission

    try:
        return read_mission(path)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None


def _open_link(args: argparse.Namespace, tlog, timeout_s: float = 15.0):
    from groundstation.mavlink.link import Link, LinkError

    try:
        return Link.connect(args.connect, tlog=tlog, timeout_s=timeout_s)
    except ValueError as exc:
        raise UsageError(f"--connect {args.connect}: {exc}") from None
    except LinkError as exc:
        raise RuntimeFailure(str(exc)) from None


def _runtime_errors():
    """Exceptions of the link and flight layers that mean exit status 1."""
    from groundstation.flight.fly import FlightFailed
    from groundstation.flight.sitl import SitlError
    from groundstation.mavlink.link import LinkError

    return (LinkError, FlightFailed, SitlError, OSError)


def cmd_fly(args: argparse.Namespace) -> int:
    from groundstation.flight import fly as F
    from groundstation.flight.report import (
        item_reports,
        path_deviation,
        subgoal_reports,
    )
    from groundstation.flight.sitl import BundledSitl
    from groundstation.mavlink.tlog import TlogWriter
    from groundstation.mission.validate import MissionRejected

    t_start = time.perf_counter()
    progress = Progress(enabled=not args.quiet, after_s=0.0)
    learned = None
    mission_in = None
    if args.input.suffix.lower() in MISSION_SUFFIXES:
        mission_in = _read_mission_file(args.input)
    else:
        args.demo = args.input
        learned = run_learning(args, Progress(enabled=not args.quiet))
        progress(f"learned {len(learned.result.subgoals)} subgoals, visits {list(learned.result.sequence)}")
    t_learned = time.perf_counter()
    tlog_path = args.tlog or F.default_tlog_path(args.input.stem)
    sitl = None
    runtime = _runtime_errors()
    try:
        if args.connect is None:
            sitl = BundledSitl(speedup=args.speedup, seed=args.seed)
            args.connect = sitl.start()
            progress(f"bundled SITL started (speedup {args.speedup:g}) on {args.connect}")
        with TlogWriter(tlog_path) as tlog:
            link = _open_link(args, tlog)
            try:
                t_connected = time.perf_counter()
                F.request_streams(link)
                home = link.request_home()
                limits = F.read_limits(link, offline_limits(args))
                mission = mission_in if mission_in is not None else build_mission(learned, args, home, limits)
                try:
                    result = F.fly_mission(link, mission, speedup=args.speedup if sitl else 1.0, progress=progress,
                                           limits_fallback=offline_limits(args), timeout_s=args.timeout,
                                           prepared=(home, limits))
                except MissionRejected as exc:
                    raise UsageError(str(exc)) from None
            finally:
                link.close()
            result = F.finish_log(result, tlog)
    except runtime as exc:
        raise RuntimeFailure(f"{exc} (telemetry log: {tlog_path})") from None
    finally:
        if sitl is not None:
            sitl.stop()
    t_end = time.perf_counter()
    items = item_reports(result.log, result.mission)
    out: dict = {
        "completed": result.completed,
        "mission_items": len(result.mission),
        "upload_s": result.upload.upload_s,
        "verified": result.upload.verified,
        "flight_s": result.flight_s,
        "vehicle_flight_s": result.vehicle_flight_s,
        "waypoints": [r.as_json() for r in items],
        "all_reached": all(r.reached for r in items),
        "timing_s": {"learn": t_learned - t_start, "connect": t_connected - t_learned,
                     "total": t_end - t_start},
        "files": {"tlog": str(tlog_path)},
    }
    if learned is not None:
        radius = args.radius
        out["learn"] = learned.as_json()
        out["subgoals"] = subgoal_reports(result.log, learned.result.subgoals, radius,
                                          math.radians(args.attitude_threshold))
        out["path_deviation"] = path_deviation(result.log, learned.demo.pose, result.mission)
    if args.rrd is not None:
        from groundstation.review.flight import write_flight_recording

        write_flight_recording(args.rrd, result.log, result.mission, learned)
        out["files"]["rrd"] = str(args.rrd)
    if args.json:
        print(json.dumps(out))
    else:
        print(format_fly_report(out))
    _maybe_view(args, args.rrd)
    return EXIT_OK


def cmd_upload(args: argparse.Namespace) -> int:
    from groundstation.flight.fly import read_limits
    from groundstation.mavlink.mission_client import upload
    from groundstation.mission.validate import MissionRejected, validate_mission

    mission = _read_mission_file(args.mission)
    try:
        link = _open_link(args, None)
        try:
            home = link.request_home()
            try:
                validate_mission(mission, read_limits(link, offline_limits(args)), home=home)
            except MissionRejected as exc:
                raise UsageError(f"{args.mission}: {exc}") from None
            result = upload(link, mission, verify=not args.no_verify)
        finally:
            link.close()
    except _runtime_errors() as exc:
        raise RuntimeFailure(str(exc)) from None
    out = {"items": result.items, "upload_s": result.upload_s, "verified": result.verified}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"uploaded {result.items} items in {result.upload_s:.3f} s"
              f"{', verified by download' if result.verified else ''}")
    return EXIT_OK


def cmd_download(args: argparse.Namespace) -> int:
    from groundstation.mavlink.mission_client import download
    from groundstation.mission.files import (
        MissionFileError,
        mission_format_for,
        write_mission,
    )

    try:
        mission_format_for(args.out)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None
    try:
        link = _open_link(args, None)
        try:
            result = download(link)
        finally:
            link.close()
    except _runtime_errors() as exc:
        raise RuntimeFailure(str(exc)) from None
    try:
        write_mission(args.out, result.mission)
    except MissionFileError as exc:
        raise RuntimeFailure(str(exc)) from None
    out = {"items": len(result.mission), "download_s": result.download_s, "path": str(args.out)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"downloaded {len(result.mission)} items in {result.download_s:.3f} s to {args.out}")
    return EXIT_OK


def cmd_review(args: argparse.Namespace) -> int:
    from groundstation.review.flight import review_tlog

    if not args.tlog.is_file():
        raise UsageError(f"{args.tlog}: no such telemetry log")
    summary = review_tlog(args.tlog, args.rrd, demo_path=args.demo)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.tlog}: {summary['positions']} positions, {summary['attitudes']} attitudes, "
              f"{summary['events']} events, mission of {summary['mission_items']} items -> {args.rrd}")
    _maybe_view(args, args.rrd)
    return EXIT_OK


def _maybe_view(args: argparse.Namespace, rrd: Path | None) -> None:
    if not (getattr(args, "spawn", False) or getattr(args, "web", False)) or rrd is None:
        return
    from groundstation.review.rerun_log import open_viewer

    sys.stdout.flush()
    open_viewer(rrd, web=args.web)


def cmd_record(args: argparse.Namespace) -> int:
    from groundstation.ingest.record import record_demonstration

    try:
        link = _open_link(args, None)
        try:
            summary = record_demonstration(link, args.out, duration_s=args.duration,
                                           until_text=None if args.no_wait_finish else "carry: finished",
                                           progress=Progress(enabled=not args.json, after_s=0.0))
        finally:
            link.close()
    except _runtime_errors() as exc:
        raise RuntimeFailure(str(exc)) from None
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"recorded {summary['samples']} samples ({summary['duration_s']:.1f} s) to {args.out}")
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from bnirl.gridworld import fig3

    return fig3.main(list(args.rest))


# ---------------------------------------------------------------- parser and main


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="gcs", description="Learn subgoals from a demonstration and fly them over MAVLink.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    p = sub.add_parser("learn", help="learn subgoals from a demonstration file")
    p.add_argument("demo", type=Path, metavar="DEMO", help="demonstration CSV (t,y,z,theta[,vy,vz,omega])")
    p.add_argument("--out", type=Path, metavar="MISSION",
                   help="write the mission: QGC WPL 110 (.waypoints, .txt) or QGroundControl .plan")
    p.add_argument("--rrd", type=Path, metavar="FILE", help="write a Rerun recording of the result")
    add_viewer_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_learn_options(p)
    add_mission_options(p, offline=True)
    p.set_defaults(func=cmd_learn)

    p = sub.add_parser("fly", help="learn (from a demonstration) or read a mission, upload, fly, land, report")
    p.add_argument("input", type=Path, metavar="DEMO|MISSION",
                   help="demonstration (.csv, .tlog) or mission (.waypoints, .txt, .plan)")
    p.add_argument("--connect", metavar="URL", default=None,
                   help="vehicle connection (pymavlink string: udpin:, udpout:, tcp:, serial); default: start the "
                        "bundled SITL")
    p.add_argument("--speedup", type=positive_float, default=1.0, help="bundled SITL speed-up (default 1)")
    p.add_argument("--tlog", type=Path, metavar="FILE", help="telemetry log (default <input>-<time>.tlog here)")
    p.add_argument("--rrd", type=Path, metavar="FILE", help="write a Rerun recording of demonstration and flight")
    add_viewer_options(p)
    p.add_argument("--timeout", type=positive_float, default=None, metavar="S",
                   help="give up if the flight is not done after this many wall seconds (default: from the mission)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON report on stdout")
    add_learn_options(p)
    add_mission_options(p, offline=False)
    p.set_defaults(func=cmd_fly)

    p = sub.add_parser("upload", help="upload a mission file to a vehicle and verify it")
    p.add_argument("mission", type=Path, metavar="MISSION", help=".waypoints, .txt or .plan")
    p.add_argument("--connect", metavar="URL", required=True, help="vehicle connection (pymavlink string)")
    p.add_argument("--no-verify", action="store_true", help="do not read the mission back to compare")
    p.add_argument("--fence-radius", type=positive_float, default=None, metavar="M")
    p.add_argument("--fence-alt-max", type=positive_float, default=None, metavar="M")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_upload)

    p = sub.add_parser("download", help="download the vehicle's mission to a file")
    p.add_argument("--connect", metavar="URL", required=True, help="vehicle connection (pymavlink string)")
    p.add_argument("--out", type=Path, metavar="FILE", required=True, help=".waypoints, .txt or .plan")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_download)

    p = sub.add_parser("review", help="turn a telemetry log (ours or another GCS's) into a Rerun recording")
    p.add_argument("tlog", type=Path, metavar="TLOG")
    p.add_argument("--rrd", type=Path, metavar="FILE", required=True, help="recording to write")
    p.add_argument("--demo", type=Path, metavar="DEMO", help="also show this demonstration and its subgoals")
    add_viewer_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_review)

    p = sub.add_parser("record", help="record a demonstration from a vehicle's pose stream to CSV")
    p.add_argument("--connect", metavar="URL", required=True, help="vehicle connection (pymavlink string)")
    p.add_argument("--out", type=Path, metavar="DEMO.csv", required=True)
    p.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="stop after this many seconds of vehicle time")
    p.add_argument("--no-wait-finish", action="store_true",
                   help="do not stop on the SITL's 'carry: finished' message (use --duration or Ctrl-C)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("bench", help="benchmarks of the method: `gcs bench gridworld --help` (the paper's Fig. 3)")
    p.add_argument("suite", choices=("gridworld",))
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options of the suite")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gcs`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if (getattr(args, "spawn", False) or getattr(args, "web", False)) and getattr(args, "rrd", None) is None:
            raise UsageError(f"gcs {args.command}: --spawn and --web need --rrd FILE")
        func: Callable[[argparse.Namespace], int] = args.func
        return func(args)
    except UsageError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeFailure as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
