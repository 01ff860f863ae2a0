"""``gcs teach [--connect URL | --demo DEMO.csv | --pose-stdin] [--yes] [--rrd FILE [--spawn | --web]]``.

One command from a person carrying the vehicle to the vehicle flying what it was shown. While the person
demonstrates, the pose stream is recorded (the raw poses flushed as they come to ``OUT.poses.csv``, the session's
tlog), learned as it arrives (:mod:`groundstation.flight.teach`) and, when asked, shown live in Rerun
(:mod:`groundstation.review.live`). At the end of the demonstration (the vehicle set down and still for
``--still-s``, the carried mode's "carry: finished", Enter on the terminal, ``--duration``, the end of
``--pose-stdin``, or no pose for 5 s) the demonstration is written in its frame's CSV format (``--out``), the learned mission is
printed and confirmed (``--yes`` skips the question), uploaded, verified and flown, with ``gcs fly``'s report and
a ``teach`` section (why it ended, the frame, the updates and their lag, whether the streamed mode was the offline
learner's, and the seconds from the end to the mission uploaded and to take-off).

Without ``--connect`` the bundled SITL is started in carried mode on ``--demo`` (the vehicle follows the file as
if carried, says "carry: finished", is set down on the floor under its last position and flies from there).
Pose sources: the vehicle's LOCAL_POSITION_NED with ATTITUDE, a motion-capture bridge's ATT_POS_MOCAP or
VISION_POSITION_ESTIMATE (they outrank the vehicle's estimate once heard), or CSV lines on standard input
(``--pose-stdin``: a header ``t,y,z,theta`` or ``t,x,y,z,yaw[,roll,pitch]``, then one line per sample). Planar or
3-D by the data (``--frame`` forces one). Ctrl-C at any point keeps what was recorded (the raw poses, the
demonstration so far, the tlog) and leaves the vehicle safe (``--on-interrupt`` once it flies), exit 130.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from groundstation.atomic_file import OutputError
from groundstation.cli.common import (
    EXIT_OK,
    Progress,
    RuntimeFailure,
    UsageError,
    add_viewer_options,
    positive_float,
    writable_outputs,
)
from groundstation.cli.fly import flight_outcome, link_facts
from groundstation.cli.learn import learned_mission
from groundstation.cli.options import (
    acceptance_radius_m,
    add_learn_options,
    add_mission_options,
    learn_settings,
    vehicle_limits,
)
from groundstation.cli.report_text import format_fly_report, format_learn_table
from groundstation.cli.session import SessionConfig, add_connection_options, interrupts_raised, vehicle_session
from groundstation.flight import fly as F
from groundstation.flight.poses import BRIDGE_MESSAGES, VEHICLE_MESSAGES, CsvPoses, LinkPoses
from groundstation.flight.report import flight_report
from groundstation.flight.teach import Demonstrated, EndRules, demonstrate
from groundstation.frames import FRAME_NAMES, PLANAR, frame_named
from groundstation.mavlink.mission_client import vehicle_home
from groundstation.mission.validate import MissionRejected
from groundstation.profiles import profile_for
from groundstation.wire.dialect import mavlink
from groundstation.wire.telemetry import statustext_of

if TYPE_CHECKING:
    from groundstation.mavlink.link import Link
    from groundstation.review.live import LiveView

POSE_RATE_HZ = 50.0
"""Rate asked of the vehicle's LOCAL_POSITION_NED and ATTITUDE while demonstrating (a bridge sends at its own)."""
SET_DOWN_TEXT = "carry: set down"
SET_DOWN_TIMEOUT_S = 30.0
"""How long a carried vehicle is waited for to be set down before the flight is attempted anyway."""
CARRY_DELAY_S = 1.0
CARRY_SET_DOWN_S = 0.2
"""The bundled SITL's carried mode: playback starts this long after it is up, the vehicle is set down this long
after the playback ends."""


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs teach``."""
    add_connection_options(p, bundled=True)
    src = p.add_argument_group("demonstration")
    src.add_argument(
        "--demo",
        type=Path,
        metavar="DEMO.csv",
        help="without --connect: the bundled SITL is carried along this demonstration file",
    )
    src.add_argument("--pose-stdin", action="store_true", help="read the poses as CSV lines on standard input")
    src.add_argument(
        "--frame", choices=("auto", *FRAME_NAMES), default="auto", help="planar or 3-D (default auto: by the data)"
    )
    src.add_argument("--duration", type=positive_float, default=None, metavar="S", help="end after S s of poses")
    src.add_argument(
        "--still-s",
        type=float,
        default=2.0,
        metavar="S",
        help="the demonstration ends when the vehicle has been set down and still this long (default %(default)g; "
        "0: never)",
    )
    out = p.add_argument_group("outputs")
    out.add_argument("--out", type=Path, metavar="DEMO.csv", help="the demonstration (default teach-<time>.csv here)")
    out.add_argument("--tlog", type=Path, metavar="FILE", help="telemetry log (default beside --out, .tlog)")
    out.add_argument("--rrd", type=Path, metavar="FILE", help="save the live view to this Rerun recording")
    add_viewer_options(p)
    p.add_argument("--yes", action="store_true", help="fly the learned mission without asking")
    p.add_argument("--on-interrupt", choices=F.INTERRUPT_ACTIONS, default="loiter", help="as gcs fly's")
    p.add_argument("--link-timeout", type=positive_float, default=F.DEFAULT_LINK_TIMEOUT_S, metavar="S")
    p.add_argument("--timeout", type=positive_float, default=None, metavar="S", help="flight time budget (wall s)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON report on stdout")
    add_learn_options(p)
    add_mission_options(p, offline=False)
    p.set_defaults(func=run)


@dataclass(frozen=True)
class Paths:
    """What a teach session writes."""

    demo: Path
    poses: Path
    tlog: Path

    @staticmethod
    def of(args: argparse.Namespace) -> Paths:
        """From ``--out`` / ``--tlog`` (defaults named by the time)."""
        demo = args.out or Path(f"teach-{time.strftime('%Y%m%d-%H%M%S')}.csv")
        return Paths(demo, demo.with_name(demo.stem + ".poses.csv"), args.tlog or demo.with_suffix(".tlog"))

    def as_json(self) -> dict[str, str]:
        """The report's ``files`` entries."""
        return {"demo": str(self.demo), "poses": str(self.poses), "tlog": str(self.tlog)}


@dataclass
class Texts:
    """The STATUSTEXTs heard during the session (a reader thread appends, the flight waits on them)."""

    seen: list[str] = field(default_factory=list)
    changed: threading.Condition = field(default_factory=threading.Condition)

    def add(self, text: str) -> None:
        with self.changed:
            self.seen.append(text)
            self.changed.notify_all()

    def wait_for(self, text: str, timeout_s: float) -> bool:
        """Whether ``text`` was heard (waiting up to ``timeout_s`` for it)."""
        with self.changed:
            return self.changed.wait_for(lambda: text in self.seen, timeout_s)


def _check(args: argparse.Namespace) -> None:
    """The combinations of options that cannot work (UsageError)."""
    sources = [args.connect is not None, args.demo is not None, args.pose_stdin]
    if args.demo is not None and args.connect is not None:
        raise UsageError("gcs teach: --demo carries the bundled SITL; with --connect the vehicle is carried by hand")
    if not any(sources):
        raise UsageError(
            "gcs teach: give --connect URL (a vehicle or a capture bridge), --demo DEMO.csv (the bundled SITL "
            "carried along it) or --pose-stdin"
        )
    if args.pose_stdin and not args.yes:
        raise UsageError("gcs teach --pose-stdin: standard input holds the poses, so add --yes (nothing can be asked)")
    if args.pose_stdin and args.demo is not None:
        raise UsageError("gcs teach: --pose-stdin and --demo are two pose sources; give one")
    if args.demo is not None and not args.demo.is_file():
        raise UsageError(f"{args.demo}: no such demonstration file")
    if not math.isfinite(args.still_s) or args.still_s < 0:
        raise UsageError(f"--still-s must be >= 0, got {args.still_s}")


def _link_reader(link: Link, items: queue.Queue, texts: Texts, stop: threading.Event) -> None:
    """A thread putting the link's poses into ``items`` and noting its texts (until ``stop``)."""
    poses = LinkPoses()

    vehicle = link.vehicle
    own = None if vehicle is None else (vehicle.system_id, vehicle.component_id)

    def wanted(msg) -> bool:  # a bridge may be any component on the network; the vehicle's own, only its
        return msg.get_type() in BRIDGE_MESSAGES or (msg.get_srcSystem(), msg.get_srcComponent()) == own

    def run() -> None:
        kinds = set(BRIDGE_MESSAGES | VEHICLE_MESSAGES | {"STATUSTEXT"})
        with link.subscribe(kinds, source=None, predicate=wanted) as sub:
            while not stop.is_set():
                msg = sub.get(0.1)
                if msg is None:
                    continue
                if msg.get_type() == "STATUSTEXT":
                    text = statustext_of(msg)
                    texts.add(text)
                    items.put(("text", text))
                elif (pose := poses.add(msg)) is not None:
                    items.put(("pose", pose))

    threading.Thread(target=run, name="teach: link poses", daemon=True).start()


def _stdin_poses(items: queue.Queue) -> None:
    """A thread reading CSV poses from standard input until its end (``--pose-stdin``)."""

    def run() -> None:
        reader = CsvPoses("<stdin>")
        for line in sys.stdin:
            declared = reader.frame
            try:
                pose = reader.add(line)
            except ValueError as exc:
                items.put(("end", f"bad input: {exc}"))
                return
            if declared is None and reader.frame is not None:  # the header: the frame its columns are in
                items.put(("frame", reader.frame))
            if pose is not None:
                items.put(("pose", pose))
        items.put(("end", "end of input"))

    threading.Thread(target=run, name="teach: stdin poses", daemon=True).start()


class Terminal:
    """The terminal's lines, read by one thread: while the demonstration goes on a line (Enter) ends it, after
    it a line answers the question."""

    def __init__(self, items: queue.Queue) -> None:
        self.demonstrating = threading.Event()
        self.demonstrating.set()
        self.answers: queue.Queue = queue.Queue()
        self._items = items
        threading.Thread(target=self._read, name="teach: terminal", daemon=True).start()

    def _read(self) -> None:
        for line in sys.stdin:
            if self.demonstrating.is_set():
                self.demonstrating.clear()
                self._items.put(("end", "enter"))
            else:
                self.answers.put(line)
        self.answers.put("")

    def answer(self) -> str:
        """The next line typed (empty at the end of input)."""
        return self.answers.get()


def _ask_streams(link: Link) -> None:
    for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
        try:
            link.set_message_interval(msg_id, POSE_RATE_HZ)
        except Exception:  # noqa: BLE001 - a vehicle (or bridge) that streams at its own rate is still followed
            pass


def _confirmed(args: argparse.Namespace, terminal: Terminal | None) -> bool:
    if args.yes:
        return True
    print("fly this mission? [y/N] ", end="", file=sys.stderr, flush=True)
    answer = terminal.answer() if terminal is not None else sys.stdin.readline()
    return answer.strip().lower() in ("y", "yes")


def _live_view(args: argparse.Namespace) -> LiveView | None:
    if args.rrd is None and not (args.spawn or args.web):
        return None
    from groundstation.review.live import LiveView  # rerun: imported only when it is used

    frame = PLANAR if args.frame == "auto" else frame_named(args.frame)
    return LiveView(frame, rrd=args.rrd, spawn=args.spawn, web=args.web)


@dataclass
class Session:
    """A demonstration and the threads still reading around it."""

    shown: Demonstrated
    texts: Texts
    stop: threading.Event
    """Set: the link's pose reader stops."""
    terminal: Terminal | None


def _demonstrate(args: argparse.Namespace, link: Link | None, paths: Paths, view: LiveView | None, progress) -> Session:
    """Record and learn the demonstration from the chosen source until it ends."""
    frame = None if args.frame == "auto" else frame_named(args.frame)
    items: queue.Queue = queue.Queue()
    texts, stop = Texts(), threading.Event()
    terminal = None
    if args.pose_stdin:
        _stdin_poses(items)
    else:
        assert link is not None
        _ask_streams(link)
        _link_reader(link, items, texts, stop)
        if sys.stdin is not None and sys.stdin.isatty():
            terminal = Terminal(items)
    progress("demonstrate now: it ends when the vehicle is set down and still, or on Enter")

    def on_update(state, lag_s: float) -> None:
        if view is not None:
            view.mode(state.result, lag_s)
        subgoals = len(state.result.subgoals)
        progress(f"{state.samples} poses, {subgoals} subgoal{'s' * (subgoals != 1)} (lag {lag_s:.2f} s)")

    def on_restart(source: str) -> None:
        progress(f"poses from {source} now: the demonstration starts again")
        if view is not None:
            view.restart()

    shown = demonstrate(
        items,
        settings_for=lambda f: learn_settings(args, f),
        demo_path=paths.demo,
        raw_path=paths.poses,
        rules=EndRules(duration_s=args.duration, still_s=args.still_s),
        frame=frame,
        on_sample=view.sample if view is not None else None,
        on_update=on_update,
        on_restart=on_restart,
    )
    if terminal is not None:
        terminal.demonstrating.clear()
    return Session(shown, texts, stop, terminal)


def _learned(shown: Demonstrated, paths: Paths):
    if shown.finished is None:
        if shown.problem is not None:
            raise RuntimeFailure(f"{shown.problem} (ended by: {shown.end_reason}; every pose is in {paths.poses})")
        raise RuntimeFailure(f"{paths.poses}: no pose was received ({shown.end_reason})")
    return shown.finished.result


def teach_facts(shown: Demonstrated, marks: dict[str, float]) -> dict:
    """The report's ``teach`` section."""
    assert shown.finished is not None
    worst = [oldest for oldest, _ in shown.lags_s]
    last = shown.lags_s[-10:]

    def since_end(name: str) -> float | None:
        return marks[name] - shown.end_wall_s if name in marks else None

    return {
        "end_reason": shown.end_reason,
        "frame": shown.frame.name,
        "samples": shown.samples,
        "restarts": shown.restarts,
        "updates": len(shown.updates),
        "streamed_is_offline": shown.finished.agreed,
        "offline_pass": not shown.finished.agreed,
        "lag_max_s": max(worst) if worst else None,
        "lag_end_s": max(oldest for oldest, _ in last) if last else None,
        "end_to_learned_s": since_end("learned"),
        "end_to_uploaded_s": since_end("uploaded"),
        "end_to_takeoff_s": since_end("started"),
    }


def _sitl_args(args: argparse.Namespace) -> tuple[str, ...]:
    """The bundled SITL's arguments when it is carried along ``--demo``."""
    if args.connect is not None or args.demo is None:
        return ()
    return (
        "--carry",
        str(args.demo),
        "--carry-delay",
        str(CARRY_DELAY_S),
        "--carry-set-down",
        str(CARRY_SET_DOWN_S),
    )


def run(args: argparse.Namespace) -> int:
    """``gcs teach``; a command that fails leaves no part of its recording behind, an interrupted one keeps what
    was recorded so far."""
    views: list[LiveView] = []
    try:
        return _run(args, views)
    except BaseException as exc:
        for view in views:
            view.abandon(keep=isinstance(exc, KeyboardInterrupt))
        raise


def _run(args: argparse.Namespace, views: list[LiveView]) -> int:
    _check(args)
    paths = Paths.of(args)
    writable_outputs(paths.demo, paths.poses, paths.tlog, args.rrd)
    progress = Progress(enabled=not args.quiet, after_s=0.0)
    marks: dict[str, float] = {}
    with interrupts_raised():
        from groundstation.learning.streaming import warm_up

        warm_up(learn_settings(args, PLANAR if args.frame == "auto" else frame_named(args.frame)))  # before it starts
        view = _live_view(args)
        views.extend([view] if view is not None else [])
        taught: Session | None = None
        config = SessionConfig.from_args(args, sitl_args=_sitl_args(args), tlog_path=paths.tlog)
        if args.connect is None and args.pose_stdin:  # the bundled SITL of the frame the poses turn out to be in
            taught = _demonstrate(args, None, paths, view, progress)
            frame = _learned(taught.shown, paths).frame
            config = SessionConfig.from_args(args, sitl_args=profile_for(frame).sitl_args, tlog_path=paths.tlog)
        with vehicle_session(config, progress=progress) as session:
            link = session.link
            if taught is None:
                taught = _demonstrate(args, link, paths, view, progress)
            shown, texts, stop = taught.shown, taught.texts, taught.stop
            try:
                learned = _learned(shown, paths)
                marks["learned"] = time.perf_counter()
                profile = profile_for(learned.frame)
                home = vehicle_home(link)
                limits = vehicle_limits(link, args, profile.offline_arena)
                mission = learned_mission(learned, profile, args, home, limits)
            except (UsageError, MissionRejected) as exc:  # the demonstration is kept: not a refused command
                raise RuntimeFailure(f"{exc} (the demonstration is in {paths.demo})") from None
            agreed = shown.finished is not None and shown.finished.agreed
            note = "" if agreed else " (the streamed mode was not the offline one: the offline pass is used)"
            progress(f"demonstration over ({shown.end_reason}): {shown.samples} poses{note}")
            table = format_learn_table(learned)
            print(table, file=sys.stderr, flush=True)
            if view is not None:
                view.mission(table.splitlines())
            if not _confirmed(args, taught.terminal):
                stop.set()
                if view is not None:
                    view.close()
                print(json.dumps({"flown": False, "files": paths.as_json()}) if args.json else "not flown")
                return EXIT_OK
            if "carry: started" in texts.seen and not texts.wait_for(SET_DOWN_TEXT, 0.0):
                progress("waiting for the vehicle to be set down...")
                texts.wait_for(SET_DOWN_TEXT, SET_DOWN_TIMEOUT_S)
            stop.set()
            F.request_streams(link)
            options = F.FollowOptions(
                progress=progress,
                timeout_s=args.timeout,
                link_timeout_s=args.link_timeout,
                on_interrupt=args.on_interrupt,
                milestone=lambda name: marks.setdefault(name, time.perf_counter()),
                confirm_by_heartbeat=False,
            )
            result = F.fly_mission(link, mission, home=home, limits=limits, options=options)
            facts = link_facts(session, result, args)
            assert session.tlog is not None  # a teach session always records one (paths.tlog)
            result = F.finish_log(result, session.tlog)
            tlog_error = session.take_tlog_error()
            bundled, url = session.bundled, session.url
    files = paths.as_json()
    output_errors = [e for e in (shown.raw_error, tlog_error) if e is not None]
    if view is not None:
        try:
            assert result.log is not None  # finish_log read it back
            view.flight(result.log)
            view.close()
            if args.rrd is not None:
                files["rrd"] = str(args.rrd)
        except OutputError as exc:
            output_errors.append(str(exc))
    report = flight_report(
        result,
        timing_s={},
        files=files,
        frame=profile.frame,
        learned=learned,
        radius_m=acceptance_radius_m(args, profile),
        roll_threshold_rad=math.radians(args.attitude_threshold),
        link=facts,
    )
    out = report.as_json() | {"teach": teach_facts(shown, marks)}
    if output_errors:
        out["output_errors"] = output_errors
    print(json.dumps(out) if args.json else format_fly_report(out), flush=True)
    status = flight_outcome(report, args, bundled, url)
    if output_errors and status == EXIT_OK:
        raise RuntimeFailure(output_errors[0], reported=True)
    return status
