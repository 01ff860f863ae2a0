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

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


class UsageError(Exception):
    """Bad usage or bad input: exit status 2."""


class RuntimeFailure(Exception):
    """The command could not complete (link timeout, vehicle refused...): exit status 1."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


class Progress:
    """Progress lines on stderr, shown only once an operation has run for ``after_s`` seconds."""

    def __init__(self, enabled: bool = True, after_s: float = 1.0) -> None:
        self.enabled = enabled
        self.after_s = after_s
        self.t0 = time.perf_counter()

    def __call__(self, text: str) -> None:
        if self.enabled and time.perf_counter() - self.t0 >= self.after_s:
            print(text, file=sys.stderr, flush=True)


def _home(text: str):
    from groundstation.geo import Home

    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT, got {text!r}")
    try:
        return Home(*(float(p) for p in parts))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


# ---------------------------------------------------------------- missions


def _add_mission_options(p: argparse.ArgumentParser, offline: bool) -> None:
    from groundstation.mission import MissionOptions

    d = MissionOptions()
    g = p.add_argument_group("mission")
    g.add_argument("--hold", type=float, default=d.hold_s, metavar="S",
                   help="hold time at each subgoal (default %(default)s s)")
    g.add_argument("--radius", type=_positive_float, default=d.acceptance_radius_m, metavar="M",
                   help="waypoint acceptance radius (default %(default)s m)")
    g.add_argument("--takeoff-alt", type=_positive_float, default=None, metavar="M",
                   help="takeoff altitude (default: the first subgoal's, at least 0.5 m)")
    g.add_argument("--speed", type=_positive_float, default=None, metavar="M/S",
                   help="cruise speed (DO_CHANGE_SPEED; default: the vehicle's)")
    g.add_argument("--attitude-threshold", type=float, default=math.degrees(d.attitude_threshold_rad), metavar="DEG",
                   help="roll beyond which a subgoal gets NAV_ATTITUDE_TIME (default %(default)g deg)")
    g.add_argument("--attitude-hold", type=float, default=d.attitude_hold_s, metavar="S",
                   help="how long to hold a subgoal's roll (default %(default)s s)")
    g.add_argument("--end", choices=("land", "hold", "rtl"), default="land",
                   help="after the last subgoal: land there, hold there, or return to launch (default %(default)s)")
    if offline:
        g.add_argument("--home", type=_home, default=None, metavar="LAT,LON,ALT",
                       help="home for the mission file (default 42.3601,-71.0942,10)")
    g.add_argument("--fence-radius", type=_positive_float, default=None, metavar="M",
                   help="arena: max horizontal distance from home (default: the vehicle's FENCE_RADIUS, "
                        "or 10 m offline)")
    g.add_argument("--fence-alt-max", type=_positive_float, default=None, metavar="M",
                   help="arena: max height above home (default: the vehicle's FENCE_ALT_MAX, or 6 m offline)")


OFFLINE_FENCE_RADIUS_M = 10.0
OFFLINE_FENCE_ALT_MAX_M = 6.0


def _mission_options(args: argparse.Namespace):
    from groundstation.mission import MissionOptions

    try:
        return MissionOptions(
            takeoff_alt_m=args.takeoff_alt,
            hold_s=args.hold,
            acceptance_radius_m=args.radius,
            attitude_threshold_rad=math.radians(args.attitude_threshold),
            attitude_hold_s=args.attitude_hold,
            end_action=args.end,
            cruise_speed_m_s=args.speed,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def offline_limits(args: argparse.Namespace):
    """Arena limits from the options, with the bundled vehicle's defaults."""
    from groundstation.mission_validate import ArenaLimits

    return ArenaLimits(
        fence_radius_m=args.fence_radius or OFFLINE_FENCE_RADIUS_M,
        alt_max_m=args.fence_alt_max or OFFLINE_FENCE_ALT_MAX_M,
    )


def build_mission(result, args: argparse.Namespace, home, limits):
    """Subgoals -> validated mission; a mission outside the limits is refused (exit 2)."""
    from groundstation.mission import subgoals_to_mission
    from groundstation.mission_validate import MissionRejected, validate_mission

    if not result.result.sequence:
        raise UsageError(f"{result.demo.source}: no subgoal was visited long enough to make a mission")
    mission = subgoals_to_mission(result.result.subgoals, result.result.sequence, home, _mission_options(args))
    try:
        validate_mission(mission, limits)
    except MissionRejected as exc:
        raise UsageError(str(exc)) from None
    return mission


# ---------------------------------------------------------------- learn


def _add_learn_options(p: argparse.ArgumentParser) -> None:
    from groundstation import learn as L
    from groundstation.controller import CONTROLLERS

    g = p.add_argument_group("learning")
    g.add_argument("--alpha", type=_positive_float, default=None,
                   help="likelihood confidence (default: per controller, %s)" %
                   ", ".join(f"{k} {v:g}" for k, v in L.DEFAULT_ALPHA.items()))
    g.add_argument("--eta", type=_positive_float, default=L.DEFAULT_ETA,
                   help="CRP concentration (default %(default)s)")
    g.add_argument("--sweeps", type=_positive_int, default=L.DEFAULT_SWEEPS,
                   help="Gibbs sweeps (default %(default)s)")
    g.add_argument("--seed", type=int, default=0, help="sampler seed (default %(default)s)")
    g.add_argument("--controller", choices=CONTROLLERS, default="proportional",
                   help="closed-loop controller for action comparison (default %(default)s)")
    g.add_argument("--rate", type=_positive_float, default=L.DEFAULT_RATE_HZ, metavar="HZ",
                   help="learning rate the demonstration is resampled to (default %(default)s Hz)")
    g.add_argument("--backend", choices=("auto", "compiled", "vm"), default="auto",
                   help="controller evaluation: compiled C (cached) or the CasADi VM (default %(default)s)")


def _learn_settings(args: argparse.Namespace):
    from groundstation.controller import ControllerSpec
    from groundstation.learn import LearnSettings

    return LearnSettings(
        alpha=args.alpha,
        eta=args.eta,
        sweeps=args.sweeps,
        seed=args.seed,
        controller=ControllerSpec(name=args.controller),
        rate_hz=args.rate,
        backend=args.backend,
    )


def run_learning(args: argparse.Namespace, progress: Progress):
    """Learn from ``args.demo`` with the command's options; bad files raise UsageError."""
    from groundstation.demonstration import DemoFormatError
    from groundstation.learn import learn_file

    settings = _learn_settings(args)

    def on_sweep(sweep: int, partitions: int, log_post: float) -> None:
        progress(f"sweep {sweep}/{settings.sweeps}: {partitions} partitions, log posterior {log_post:.1f}")

    try:
        return learn_file(args.demo, settings, progress=on_sweep)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from exc


def format_learn_table(result) -> str:
    """Human-readable summary of a learning run."""
    lines = [
        f"{result.demo.source}: {result.demo.n} observations at {result.demo.rate_hz:g} Hz, "
        f"{result.candidates.g} candidate subgoals, {len(result.result.subgoals)} subgoals learned "
        f"in {result.timing_s['total']:.3f} s",
        "   #    y [m]    z [m]  roll [deg]  support",
    ]
    for k, s in enumerate(result.result.subgoals):
        lines.append(
            f"  {k:2d}  {s.y_m:7.3f}  {s.z_m:7.3f}  {math.degrees(s.theta_rad):10.1f}  {s.support:7.1%}"
        )
    seq = " -> ".join(str(k) for k in result.result.sequence) or "(none)"
    lines.append(f"visit sequence: {seq}")
    return "\n".join(lines)


def cmd_learn(args: argparse.Namespace) -> int:
    progress = Progress(enabled=True)
    result = run_learning(args, progress)
    out: dict = result.as_json()
    if args.out is not None:
        from groundstation.geo import DEFAULT_HOME
        from groundstation.mission_files import MissionFileError, write_mission

        mission = build_mission(result, args, args.home or DEFAULT_HOME, offline_limits(args))
        try:
            write_mission(args.out, mission)
        except MissionFileError as exc:
            raise UsageError(str(exc)) from None
        out["mission"] = {"path": str(args.out), "items": len(mission)}
    if args.rrd is not None:
        from groundstation.rerun_log import write_learn_recording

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
    return EXIT_OK


# ---------------------------------------------------------------- parser and main


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gcs", description="Learn subgoals from a demonstration and fly them over MAVLink.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("learn", help="learn subgoals from a demonstration file")
    p.add_argument("demo", type=Path, metavar="DEMO", help="demonstration CSV (t,y,z,theta[,vy,vz,omega])")
    p.add_argument("--out", type=Path, metavar="MISSION",
                   help="write the mission: QGC WPL 110 (.waypoints, .txt) or QGroundControl .plan")
    p.add_argument("--rrd", type=Path, metavar="FILE", help="write a Rerun recording of the result")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    _add_learn_options(p)
    _add_mission_options(p, offline=True)
    p.set_defaults(func=cmd_learn)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gcs`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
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
