"""The learning and mission option groups of ``gcs learn`` and ``gcs fly``, and the settings they make."""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import TYPE_CHECKING

from groundstation.cli.common import UsageError, positive_float, positive_int
from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.learning import pipeline as L
from groundstation.learning.controller import CONTROLLERS
from groundstation.learning.pipeline import LearnSettings
from groundstation.mission.items import MissionOptions
from groundstation.mission.validate import ArenaLimits
from groundstation.profiles import PROFILES, FrameProfile, profile_for
from vehicle_sim.protocol.geodesy import parse_home

if TYPE_CHECKING:
    from groundstation.mavlink.link import Link

P3 = PROFILES[FRAME_3D.name]
D2, D3 = LearnSettings.for_frame(PLANAR), LearnSettings.for_frame(FRAME_3D)


def home_argument(text: str):
    """argparse type of --home: LAT,LON,ALT."""
    try:
        return parse_home(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_mission_options(p: argparse.ArgumentParser, offline: bool) -> None:
    """How subgoals become mission items, and the arena the mission is checked against."""
    d = MissionOptions()
    g = p.add_argument_group("mission")
    g.add_argument(
        "--hold", type=float, default=d.hold_s, metavar="S", help="hold time at each subgoal (default %(default)s s)"
    )
    g.add_argument(
        "--radius",
        type=positive_float,
        default=None,
        metavar="M",
        help=f"waypoint acceptance radius (default {d.acceptance_radius_m:g} m; "
        f"3-D missions {P3.acceptance_radius_m:g} m, ArduCopter's WPNAV_RADIUS)",
    )
    g.add_argument(
        "--takeoff-alt",
        type=positive_float,
        default=None,
        metavar="M",
        help="takeoff altitude (default: the first subgoal's, at least 0.5 m)",
    )
    g.add_argument(
        "--speed",
        type=positive_float,
        default=None,
        metavar="M/S",
        help="cruise speed (DO_CHANGE_SPEED; default: the vehicle's)",
    )
    g.add_argument(
        "--attitude-threshold",
        type=float,
        default=math.degrees(d.attitude_threshold_rad),
        metavar="DEG",
        help="roll beyond which a subgoal gets NAV_ATTITUDE_TIME (default %(default)g deg)",
    )
    g.add_argument(
        "--attitude-hold",
        type=float,
        default=d.attitude_hold_s,
        metavar="S",
        help="how long to hold a subgoal's roll (default %(default)s s)",
    )
    g.add_argument(
        "--end",
        choices=("land", "hold", "rtl"),
        default="land",
        help="after the last subgoal: land there, hold there, or return to launch (default %(default)s)",
    )
    if offline:
        g.add_argument(
            "--home",
            type=home_argument,
            default=None,
            metavar="LAT,LON,ALT",
            help="home for the mission file (default 42.3601,-71.0942,10)",
        )
    g.add_argument(
        "--fence-radius",
        type=positive_float,
        default=None,
        metavar="M",
        help="arena: max horizontal distance from home (default: the vehicle's FENCE_RADIUS, or 10 m offline)",
    )
    g.add_argument(
        "--fence-alt-max",
        type=positive_float,
        default=None,
        metavar="M",
        help="arena: max height above home (default: the vehicle's FENCE_ALT_MAX, or 6 m offline)",
    )


def acceptance_radius_m(args: argparse.Namespace, profile: FrameProfile) -> float:
    """``--radius``, or the default of the profile's frame."""
    return args.radius if args.radius is not None else profile.acceptance_radius_m


def mission_options(args: argparse.Namespace, profile: FrameProfile) -> MissionOptions:
    """The MissionOptions of the command's options (UsageError if they contradict each other)."""
    try:
        return MissionOptions(
            takeoff_alt_m=args.takeoff_alt,
            hold_s=args.hold,
            acceptance_radius_m=acceptance_radius_m(args, profile),
            attitude_threshold_rad=math.radians(args.attitude_threshold),
            attitude_hold_s=args.attitude_hold,
            end_action=args.end,
            cruise_speed_m_s=args.speed,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def offline_limits(args: argparse.Namespace, profile: FrameProfile) -> ArenaLimits:
    """Arena limits without a vehicle: the bundled vehicle's of the profile's frame, capped by the user's
    ``--fence-radius`` / ``--fence-alt-max`` (the smaller wins)."""
    return profile.offline_arena.capped(args.fence_radius, args.fence_alt_max)


def vehicle_limits(link: Link, args: argparse.Namespace, fallback: ArenaLimits) -> ArenaLimits:
    """The vehicle's fence (ArduPilot FENCE_*, PX4 GF_*; ``fallback`` for what it does not report), capped by the
    user's ``--fence-radius`` / ``--fence-alt-max``."""
    from groundstation.mavlink.mission_client import read_vehicle_limits

    return read_vehicle_limits(link, fallback).capped(args.fence_radius, args.fence_alt_max)


def add_learn_options(p: argparse.ArgumentParser) -> None:
    """The learning settings (alpha, eta, sweeps, seed, controller, rate, back end)."""
    g = p.add_argument_group("learning")
    g.add_argument(
        "--alpha",
        type=positive_float,
        default=None,
        help="likelihood confidence (default: per controller, "
        + ", ".join(f"{name} {LearnSettings.for_frame(PLANAR, name).effective_alpha:g}" for name in CONTROLLERS)
        + ")",
    )
    g.add_argument(
        "--eta",
        type=positive_float,
        default=None,
        help=f"CRP concentration (default {D2.eta:g}; 3-D {D3.eta:g})",
    )
    g.add_argument(
        "--sweeps",
        type=positive_int,
        default=None,
        help=f"Gibbs sweeps (default {L.DEFAULT_SWEEPS}, fewer for long demonstrations)",
    )
    g.add_argument("--seed", type=int, default=0, help="sampler seed (default %(default)s)")
    g.add_argument(
        "--chains",
        type=positive_int,
        default=None,
        help=f"independent chains, the most probable mode kept (default {L.MAX_CHAINS} up to "
        f"{L.CHAIN_BUDGET // (L.MAX_CHAINS * L.DEFAULT_SWEEPS)} observations, else 1)",
    )
    g.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="proportional",
        help="closed-loop controller for action comparison (default %(default)s)",
    )
    g.add_argument(
        "--rate",
        type=positive_float,
        default=None,
        metavar="HZ",
        help=f"learning rate the demonstration is resampled to (default {PLANAR.rate_hz:g} Hz; 3-D "
        f"{FRAME_3D.rate_hz:g} Hz)",
    )
    g.add_argument(
        "--backend",
        choices=("auto", "compiled", "vm"),
        default="auto",
        help="controller evaluation: compiled C (cached) or the CasADi VM (default %(default)s)",
    )
    g.add_argument(
        "--raw", action="store_true", help="subgoals of the posterior mode as sampled, without merging or dropping any"
    )


def learn_settings(args: argparse.Namespace, frame: Frame) -> LearnSettings:
    """The LearnSettings of the command's options in ``frame`` (the frame's defaults where an option is not given)."""
    base = profile_for(frame).learn_settings(controller=args.controller)
    changes: dict = {"seed": args.seed, "chains": args.chains, "backend": args.backend}
    for name, value in (("alpha", args.alpha), ("eta", args.eta), ("sweeps", args.sweeps), ("rate_hz", args.rate)):
        if value is not None:
            changes[name] = value
    if args.raw:
        changes["subgoals"] = base.subgoals.raw()
    return dataclasses.replace(base, **changes)
