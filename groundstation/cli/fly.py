"""``gcs fly DEMO|MISSION``: learn (from a demonstration) or read a mission, upload, fly, land, report.

Planar or 3-D (``--frame auto``, the default, decides by the input: :func:`groundstation.ingest.frame.choose_frame`, for a mission file
:func:`groundstation.mission.items3d.mission_frame`): 3-D data
(a ``t,x,y,z,yaw`` CSV, a tlog whose track leaves a line, a ``.bin`` / ``.ulg``, a mission off the planar
vehicle's axis) is read by :func:`groundstation.ingest.flights3d.load_flights_3d` and learned by
:func:`groundstation.learning.pipeline3d.learn_3d` (``--flight N``: which flight of a log, default the first
learnable one), encoded by
:func:`groundstation.mission.items3d.subgoals3d_to_mission` and flown on ``vehicle-sim --model quad3d``
(``--wind-mps``, ``--gust-mps``, ``--gps-noise-m`` pass on to it); the report has the same keys, its subgoals
``x, y, z, yaw`` (metres north, east, up of home; radians).

Exit status 0 when the flight completed; 1 when it failed after the start (the report is still printed, then
the reason as the last line on stderr); 130 when interrupted (Ctrl-C, SIGTERM) after the vehicle was told what
``--on-interrupt`` says. ``--resume`` attaches to a vehicle already flying a mission. See docs/groundstation.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from groundstation.cli.common import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    Progress,
    RuntimeFailure,
    UsageError,
    add_viewer_options,
    maybe_view,
    positive_float,
)
from groundstation.cli.learn import build_mission, build_mission_3d, run_learning
from groundstation.cli.options import (
    acceptance_radius_m,
    add_learn_options,
    add_mission_options,
    learn_settings,
    learn_settings_3d,
    offline_limits,
)
from groundstation.cli.report_text import format_fly_report
from groundstation.cli.session import VehicleSession, add_connection_options, interrupts_raised, vehicle_session
from groundstation.flight import fly as F
from groundstation.flight.report import FlightReport, flight_report
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.flights3d import load_flights_3d
from groundstation.ingest.frame import FRAME_3D, FRAMES, PLANAR, FrameChoice, choose_frame
from groundstation.learning.pipeline import LearnResult
from groundstation.learning.pipeline3d import Result3D, learn_3d
from groundstation.mavlink.mission_client import storage_model, vehicle_home
from groundstation.mission import provenance
from groundstation.mission.files import MissionFileError, read_mission
from groundstation.mission.items import Mission, mission_differences
from groundstation.mission.items3d import mission_frame
from groundstation.wire.tlog import write_note

MISSION_SUFFIXES = (".waypoints", ".txt", ".plan")
PROVENANCE_TEXT_ID = 0xB1
"""STATUSTEXT id of the provenance note in the tlog."""


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs fly``."""
    p.add_argument(
        "input",
        type=Path,
        metavar="DEMO|MISSION",
        nargs="?",
        default=None,
        help="demonstration (.csv, .tlog) or mission (.waypoints, .txt, .plan); optional with --resume",
    )
    add_connection_options(p, bundled=True)
    p.add_argument("--tlog", type=Path, metavar="FILE", help="telemetry log (default <input>-<time>.tlog here)")
    p.add_argument("--rrd", type=Path, metavar="FILE", help="write a Rerun recording of demonstration and flight")
    add_viewer_options(p)
    p.add_argument(
        "--timeout",
        type=positive_float,
        default=None,
        metavar="S",
        help="give up if the flight is not done after this many wall seconds (default: from the mission)",
    )
    p.add_argument(
        "--link-timeout",
        type=positive_float,
        default=F.DEFAULT_LINK_TIMEOUT_S,
        metavar="S",
        help="a silent link fails the flight after this many wall seconds (default %(default)g); "
        "shorter silences are reported as gaps and the link is re-opened",
    )
    p.add_argument(
        "--on-interrupt",
        choices=F.INTERRUPT_ACTIONS,
        default="loiter",
        help="what the vehicle does on Ctrl-C or SIGTERM (default %(default)s); gcs then exits 130",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="attach to a vehicle already flying a mission (needs --connect): no upload, follow it to "
        "the end and report",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON report on stdout")
    add_learn_options(p)
    add_mission_options(p, offline=False)
    g = p.add_argument_group("3-D")
    g.add_argument(
        "--frame",
        choices=("auto", *FRAMES),
        default="auto",
        help="planar or 3-D learning and vehicle (default auto: by the input, see gcs fly's docs)",
    )
    g.add_argument(
        "--flight",
        type=int,
        default=None,
        metavar="N",
        help="3-D log: learn flight N (1-based; default the first learnable one)",
    )
    for flag, what in (
        ("--wind-mps", "steady wind speed"),
        ("--gust-mps", "gust standard deviation"),
        ("--gps-noise-m", "wandering GPS error, horizontal std"),
    ):
        g.add_argument(flag, type=float, default=0.0, metavar="X", help=f"bundled 3-D SITL: {what} (default 0)")
    p.set_defaults(func=run)


@dataclass
class Plan:
    """What is to be flown: a mission file, or a demonstration learned into one once home and arena are known."""

    mission: Mission | None = None
    learned: LearnResult | None = None
    record: dict | None = None
    """Provenance to note in the tlog."""
    frame: str = PLANAR
    learned3d: Result3D | None = None


def _learn_3d(args: argparse.Namespace, choice: FrameChoice) -> Result3D:
    """The 3-D learning result of the chosen flight (bad files: UsageError)."""
    if args.flight is not None and args.flight < 1:
        raise UsageError(f"--flight must be >= 1, got {args.flight}")
    settings = learn_settings_3d(args)
    try:  # the learnable flights, from the streams the frame choice read if it read them
        demos = load_flights_3d(args.input, settings.ingest, flight=args.flight, streams=choice.streams)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from exc
    return learn_3d(demos[0], settings)


def _disturbances(args: argparse.Namespace) -> tuple[tuple[str, float], ...]:
    """The bundled 3-D SITL's disturbance options, checked (UsageError when one is not a number >= 0)."""
    disturbances = (("--wind-mps", args.wind_mps), ("--gust-mps", args.gust_mps), ("--gps-noise-m", args.gps_noise_m))
    for flag, value in disturbances:
        if not (math.isfinite(value) and value >= 0):
            raise UsageError(f"{flag} must be >= 0, got {value}")
    return disturbances


def _sitl_args(args: argparse.Namespace, frame: str) -> tuple[str, ...]:
    """The bundled SITL's model and disturbance options for this frame."""
    disturbances = _disturbances(args)
    for flag, value in disturbances:
        if value > 0 and frame != FRAME_3D:
            raise UsageError(f"{flag} is an option of the 3-D SITL (the input is planar; --frame 3d forces 3-D)")
    if frame != FRAME_3D:
        return ()
    return ("--model", "quad3d", *(str(v) for pair in disturbances for v in pair))


def _plan(args: argparse.Namespace) -> Plan:
    if args.input is None:
        if not args.resume:
            raise UsageError("gcs fly: the following arguments are required: DEMO|MISSION")
        return Plan()
    if args.input.suffix.lower() in MISSION_SUFFIXES:
        try:
            mission = read_mission(args.input)
        except MissionFileError as exc:
            raise UsageError(str(exc)) from None
        if args.flight is not None:
            raise UsageError(f"{args.input}: --flight chooses a flight of a 3-D log; a mission file has none")
        frame = mission_frame(mission) if args.frame == "auto" else args.frame
        return Plan(mission=mission, record=mission.provenance, frame=frame)
    if args.resume:
        raise UsageError("gcs fly --resume: give a mission file (or nothing), not a demonstration")
    try:
        choice = choose_frame(args.input, None if args.frame == "auto" else args.frame)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from exc
    frame = choice.frame
    if frame == FRAME_3D:
        learned3d = _learn_3d(args, choice)
        # no provenance note for 3-D yet: the planar review re-learns from it with LearnSettings
        return Plan(learned3d=learned3d, frame=frame)
    if args.flight not in (None, 1):  # as gcs learn: a planar demonstration is one flight
        raise UsageError(f"{args.input}: a planar demonstration is one flight; there is no flight {args.flight}")
    settings = learn_settings(args)
    learned = run_learning(args.input, settings, Progress(enabled=not args.quiet))
    return Plan(learned=learned, record=provenance.provenance_record(settings, args.input))


def _fly(session: VehicleSession, args: argparse.Namespace, plan: Plan, options: F.FollowOptions) -> F.FlightResult:
    link = session.link
    F.request_streams(link)
    if args.resume:
        result = F.resume_mission(link, options=options)
        if plan.mission is not None and mission_differences(plan.mission, result.mission, **storage_model(link)):
            result.events.append(f"the vehicle's mission differs from {args.input}; followed the vehicle's")
        return result
    home = vehicle_home(link)
    limits = F.read_limits(link, offline_limits(args, three_d=plan.frame == FRAME_3D))
    mission = plan.mission
    if mission is None and plan.learned3d is not None:
        mission = build_mission_3d(plan.learned3d, args, home, limits)
    if mission is None:
        assert plan.learned is not None
        mission = build_mission(plan.learned, args, home, limits, learn_settings(args))
    return F.fly_mission(link, mission, home=home, limits=limits, options=options)


def _link_facts(session: VehicleSession, result: F.FlightResult, args: argparse.Namespace) -> dict:
    return {
        "gaps": [g.as_json() for g in result.gaps],
        "reopens": result.reopens,
        "timeout_s": args.link_timeout,
        "signing": session.link.signing_stats(),
    }


def run(args: argparse.Namespace) -> int:
    """``gcs fly``."""
    if args.resume and args.connect is None:
        raise UsageError("gcs fly --resume needs --connect (a bundled SITL starts on the ground)")
    t_start = time.perf_counter()
    progress = Progress(enabled=not args.quiet, after_s=0.0)
    _disturbances(args)
    with interrupts_raised():
        plan = _plan(args)
        args.sitl_args = _sitl_args(args, plan.frame)
        learned_result = plan.learned.result if plan.learned is not None else plan.learned3d
        if learned_result is not None:
            progress(
                f"learned {len(learned_result.subgoals)} {plan.frame} subgoals, visits {list(learned_result.sequence)}"
            )
        t_learned = time.perf_counter()
        tlog_path = args.tlog or F.default_tlog_path(args.input.stem if args.input else "resume")
        options = F.FollowOptions(
            progress=progress, timeout_s=args.timeout, link_timeout_s=args.link_timeout, on_interrupt=args.on_interrupt
        )
        with vehicle_session(args, tlog_path=tlog_path, progress=progress) as session:
            if plan.record is not None and session.tlog is not None:
                write_note(
                    session.tlog,
                    provenance.to_text(plan.record),
                    system=session.link.source_system,
                    component=session.link.source_component,
                    text_id=PROVENANCE_TEXT_ID,
                )
            t_connected = time.perf_counter()
            result = _fly(session, args, plan, options)
            link = _link_facts(session, result, args)
            result = F.finish_log(result, session.tlog)
            bundled, url = session.bundled, session.url
    files = {"tlog": str(tlog_path)}
    if args.rrd is not None:
        from groundstation.review.flight import write_flight_recording  # only with --rrd: rerun is slow to import

        write_flight_recording(args.rrd, result.log, result.mission, plan.learned)  # 3-D: flight and mission only
        files["rrd"] = str(args.rrd)
    timing = {"learn": t_learned - t_start, "connect": t_connected - t_learned, "total": time.perf_counter() - t_start}
    report = flight_report(
        result,
        timing_s=timing,
        files=files,
        learned=plan.learned or plan.learned3d,
        radius_m=acceptance_radius_m(args, plan.frame == FRAME_3D),
        roll_threshold_rad=math.radians(args.attitude_threshold),
        link=link,
    )
    print(json.dumps(report.as_json()) if args.json else format_fly_report(report.as_json()))
    maybe_view(args, args.rrd)
    return _outcome(report, args, bundled, url)


def _outcome(report: FlightReport, args: argparse.Namespace, bundled: bool, url: str) -> int:
    """Exit status of a finished, failed or interrupted flight (the report is already printed)."""
    result = report.result
    if result.interrupted is not None:
        if bundled:
            hint = "the bundled SITL stopped with gcs"
        else:
            hint = f"resume with: gcs fly --resume --connect {url}"
        print(f"gcs: {result.failure}; {hint} (telemetry log: {report.files['tlog']})", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.failure is not None:
        raise RuntimeFailure(f"{result.failure} (telemetry log: {report.files['tlog']})")
    return EXIT_OK
