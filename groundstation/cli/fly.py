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

from groundstation.atomic_file import OutputError
from groundstation.cli.common import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    Progress,
    RuntimeFailure,
    UsageError,
    add_viewer_options,
    maybe_view,
    positive_float,
    writable_outputs,
)
from groundstation.cli.learn import learned_mission
from groundstation.cli.mission import is_plan_file, upload_fence_and_rally
from groundstation.cli.options import (
    acceptance_radius_m,
    add_learn_options,
    add_mission_options,
    home_argument,
    learn_settings,
    vehicle_limits,
)
from groundstation.cli.report_text import format_fly_report
from groundstation.cli.session import (
    SessionConfig,
    VehicleSession,
    add_connection_options,
    interrupts_raised,
    vehicle_session,
)
from groundstation.flight import fly as F
from groundstation.flight.report import FlightReport, flight_report
from groundstation.frames import FRAME_3D, FRAME_NAMES, PLANAR
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.frame import choose_frame
from groundstation.learning.pipeline import LearnResult, learn_file
from groundstation.mavlink.mission_client import storage_model, vehicle_home
from groundstation.mission import provenance
from groundstation.mission.files import MissionFile, MissionFileError, read_mission_file
from groundstation.mission.items import Mission, mission_differences
from groundstation.profiles import FrameProfile, mission_profile, profile_for
from groundstation.wire.tlog import write_note
from vehicle_sim.protocol.geodesy import Home, horizontal_distance_m

MISSION_SUFFIXES = (".waypoints", ".txt", ".plan", ".mission")
PLANNED_HOME_TOLERANCE_M = 1000.0
"""How far a mission file's planned home (item 0, plannedHomePosition) may be from the vehicle's home."""
NOT_MULTIROTOR = ("plane", "rover")
"""Vehicle kinds of a .plan that ``gcs fly`` does not fly (the bundled vehicles and the follower are multirotor)."""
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
        help="demonstration (.csv, .tlog, .bin, .ulg) or mission (.waypoints, .txt, .plan, .mission); optional "
        "with --resume",
    )
    p.add_argument(
        "--home",
        type=home_argument,
        default=None,
        metavar="LAT,LON,ALT",
        help="where the bundled SITL starts (deg, deg, m AMSL; default: a mission file's home, item 0 or "
        "plannedHomePosition, else 42.3601,-71.0942,10)",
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
        choices=("auto", *FRAME_NAMES),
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
    """What is to be flown, in which frame: a mission file, or a demonstration learned into one once home and arena
    are known."""

    profile: FrameProfile = profile_for(PLANAR)
    mission: Mission | None = None
    learned: LearnResult | None = None
    record: dict | None = None
    """Provenance to note in the tlog."""
    file: MissionFile | None = None
    """The mission file flown (its fence and rally points go up with it; its home places the bundled SITL)."""


def _learn(args: argparse.Namespace, path: Path, progress: Progress) -> LearnResult:
    """The learning result of a demonstration file in its frame (bad files: UsageError); in a log of several
    flights, ``--flight N`` or the first learnable one."""
    if args.flight is not None and args.flight < 1:
        raise UsageError(f"--flight must be >= 1, got {args.flight}")
    try:
        choice = choose_frame(path, None if args.frame == "auto" else args.frame)
        settings = learn_settings(args, choice.frame)

        def on_sweep(sweep: int, partitions: int, log_post: float) -> None:
            progress(
                f"sweep {sweep}/{settings.sweeps or 'auto'}: {partitions} partitions, log posterior {log_post:.1f}"
            )

        results = learn_file(path, settings, progress=on_sweep, flight=args.flight, streams=choice.streams)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from exc
    return results[0]


def _disturbances(args: argparse.Namespace) -> tuple[tuple[str, float], ...]:
    """The bundled 3-D SITL's disturbance options, checked (UsageError when one is not a number >= 0)."""
    disturbances = (("--wind-mps", args.wind_mps), ("--gust-mps", args.gust_mps), ("--gps-noise-m", args.gps_noise_m))
    for flag, value in disturbances:
        if not (math.isfinite(value) and value >= 0):
            raise UsageError(f"{flag} must be >= 0, got {value}")
    return disturbances


def _sitl_args(args: argparse.Namespace, profile: FrameProfile) -> tuple[str, ...]:
    """The bundled SITL's model and disturbance options for this frame."""
    disturbances = [(flag, value) for flag, value in _disturbances(args) if value > 0]
    if disturbances and profile.frame is not FRAME_3D:
        raise UsageError(
            f"{disturbances[0][0]} is an option of the 3-D SITL (the input is planar; --frame 3d forces 3-D)"
        )
    return profile.sitl_args + tuple(str(v) for pair in disturbances for v in pair)


def _plan(args: argparse.Namespace, progress: Progress) -> Plan:
    if args.input is None:
        if not args.resume:
            raise UsageError("gcs fly: the following arguments are required: DEMO|MISSION")
        return Plan()
    if args.input.suffix.lower() in MISSION_SUFFIXES:
        try:
            file = read_mission_file(args.input)
        except MissionFileError as exc:
            raise UsageError(str(exc)) from None
        if args.flight is not None:
            raise UsageError(f"{args.input}: --flight chooses a flight of a 3-D log; a mission file has none")
        if file.vehicle in NOT_MULTIROTOR:
            raise UsageError(
                f"{args.input}: a {file.vehicle} mission (its vehicleType): gcs fly flies multirotor missions; "
                f"gcs upload sends it to a {file.vehicle}"
            )
        for note in file.notes:
            print(f"gcs fly: {note}", file=sys.stderr)
        profile = profile_for(args.frame) if args.frame != "auto" else mission_file_profile(file)
        return Plan(profile=profile, mission=file.mission, record=file.mission.provenance, file=file)
    if args.resume:
        raise UsageError("gcs fly --resume: give a mission file (or nothing), not a demonstration")
    learned = _learn(args, args.input, progress)
    return Plan(
        profile=profile_for(learned.frame),
        learned=learned,
        record=provenance.provenance_record(learned.settings, args.input),
    )


def mission_file_profile(file: MissionFile) -> FrameProfile:
    """The bundled vehicle of a mission file: the 3-D multirotor for a file planned for a multirotor (a .plan's
    vehicleType) or one whose items leave the planar vehicle's axis; the planar vehicle for the rest (our planar
    missions, hand-written ones on its axis)."""
    if file.vehicle == "copter" and not _learned_planar(file.mission):
        return profile_for(FRAME_3D)
    return mission_profile(file.mission)


def _learned_planar(mission: Mission) -> bool:
    """The mission was learned here from a planar demonstration (its provenance says so)."""
    if mission.provenance is None:
        return False
    try:
        return provenance.settings_from_record(mission.provenance).frame is PLANAR
    except provenance.ProvenanceError:  # a record we cannot read says nothing of the frame
        return False


def sitl_home(args: argparse.Namespace, plan: Plan) -> tuple[str, ...]:
    """``--home`` of the bundled SITL: the user's, else a mission file's home (when it has one: lat, lon not 0)."""
    home = args.home
    if home is None and plan.file is not None:
        item = plan.file.mission.items[0]
        home = plan.file.home if item.has_position else None
    if home is None:
        return ()
    return (f"--home={home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r}",)  # "=": a southern latitude starts "-"


def check_planned_home(path: Path, file: MissionFile, home: Home) -> None:
    """UsageError when the file was planned for a home more than PLANNED_HOME_TOLERANCE_M from the vehicle's (its
    items, in absolute coordinates, would be flown from somewhere else: ArduPilot replaces item 0 on upload)."""
    item = file.mission.items[0]
    if not item.has_position:
        return
    away_m = horizontal_distance_m(item.lat_deg, item.lon_deg, home)
    if away_m > PLANNED_HOME_TOLERANCE_M:
        raise UsageError(
            f"{path}: planned for a home {away_m / 1000:,.1f} km from the vehicle's "
            f"({home.lat_deg:.6f}, {home.lon_deg:.6f}); fly it where it was planned (without --connect and "
            "--home the bundled SITL starts at the file's home)"
        )


def _fly(session: VehicleSession, args: argparse.Namespace, plan: Plan, options: F.FollowOptions) -> F.FlightResult:
    link = session.link
    F.request_streams(link)
    if args.resume:
        result = F.resume_mission(link, options=options)
        if plan.mission is not None and mission_differences(plan.mission, result.mission, **storage_model(link)):
            result.events.append(f"the vehicle's mission differs from {args.input}; followed the vehicle's")
        return result
    home = vehicle_home(link)
    limits = vehicle_limits(link, args, plan.profile.offline_arena)
    mission = plan.mission
    if mission is None:
        assert plan.learned is not None
        mission = learned_mission(plan.learned, plan.profile, args, home, limits)
    elif plan.file is not None:
        check_planned_home(args.input, plan.file, home)
        limits = limits.with_zones(plan.file.fence)
        if is_plan_file(args.input):  # a plan's fence and rally points go up with it, as QGroundControl sends them
            parts = upload_fence_and_rally(link, plan.file, verify=True)
            options.progress(f"uploaded {parts.get('fence', 0)} fence items, {parts.get('rally', 0)} rally points")
    return F.fly_mission(link, mission, home=home, limits=limits, options=options)


def link_facts(session: VehicleSession, result: F.FlightResult, args: argparse.Namespace) -> dict:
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
    if args.home is not None and args.connect is not None:
        raise UsageError("gcs fly --home places the bundled SITL; a connected vehicle flies from its own home")
    t_start = time.perf_counter()
    progress = Progress(enabled=not args.quiet, after_s=0.0)
    _disturbances(args)
    tlog_path = args.tlog or F.default_tlog_path(args.input.stem if args.input else "resume")
    writable_outputs(tlog_path, args.rrd)
    with interrupts_raised():
        plan = _plan(args, progress)
        profile = plan.profile
        if plan.learned is not None:
            progress(
                f"learned {len(plan.learned.subgoals)} {profile.frame.name} subgoals, visits {list(plan.learned.sequence)}"
            )
        t_learned = time.perf_counter()
        options = F.FollowOptions(
            progress=progress, timeout_s=args.timeout, link_timeout_s=args.link_timeout, on_interrupt=args.on_interrupt
        )
        sitl_args = _sitl_args(args, profile) + sitl_home(args, plan)
        config = SessionConfig.from_args(args, sitl_args=sitl_args, tlog_path=tlog_path)
        with vehicle_session(config, progress=progress) as session:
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
            link = link_facts(session, result, args)
            assert session.tlog is not None  # gcs fly always records one (tlog_path above)
            result = F.finish_log(result, session.tlog)
            tlog_error = session.take_tlog_error()
            bundled, url = session.bundled, session.url
    files = {"tlog": str(tlog_path)}
    output_errors = [] if tlog_error is None else [tlog_error]
    if args.rrd is not None:
        try:
            assert result.log is not None  # finish_log read it back
            profile.write_flight_recording(args.rrd, result.log, result.mission, plan.learned)  # imports rerun
            files["rrd"] = str(args.rrd)
        except OutputError as exc:  # the flight flew: its report is still printed, the failure after it
            output_errors.append(str(exc))
    timing = {"learn": t_learned - t_start, "connect": t_connected - t_learned, "total": time.perf_counter() - t_start}
    report = flight_report(
        result,
        timing_s=timing,
        files=files,
        frame=profile.frame,
        learned=plan.learned,
        radius_m=acceptance_radius_m(args, profile),
        roll_threshold_rad=math.radians(args.attitude_threshold),
        link=link,
    )
    out = report.as_json() | ({"output_errors": output_errors} if output_errors else {})
    print(json.dumps(out) if args.json else format_fly_report(out), flush=True)
    if not output_errors:
        maybe_view(args, args.rrd)
    status = flight_outcome(report, args, bundled, url)
    if output_errors and status == EXIT_OK:
        raise RuntimeFailure(output_errors[0], reported=True)
    return status


def flight_outcome(report: FlightReport, args: argparse.Namespace, bundled: bool, url: str) -> int:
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
        raise RuntimeFailure(f"{result.failure} (telemetry log: {report.files['tlog']})", reported=True)
    return EXIT_OK
