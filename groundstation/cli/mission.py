"""``gcs upload MISSION --connect URL`` and ``gcs download --connect URL --out FILE``: mission files to and from
a vehicle (upload checked against the vehicle's arena and verified by reading it back)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from groundstation.cli.common import EXIT_OK, RuntimeFailure, UsageError, positive_float
from groundstation.cli.options import offline_limits
from groundstation.cli.session import SessionConfig, add_connection_options, vehicle_session
from groundstation.flight.fly import read_limits
from groundstation.mavlink.mission_client import download, upload, vehicle_home
from groundstation.mission.files import MissionFileError, mission_format_for, read_mission, write_mission
from groundstation.mission.validate import MissionRejected, validate_mission
from groundstation.profiles import mission_profile


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs upload`` or ``gcs download``."""
    if name == "upload":
        p.add_argument("mission", type=Path, metavar="MISSION", help=".waypoints, .txt or .plan")
        add_connection_options(p, bundled=False)
        p.add_argument("--no-verify", action="store_true", help="do not read the mission back to compare")
        p.add_argument("--fence-radius", type=positive_float, default=None, metavar="M")
        p.add_argument("--fence-alt-max", type=positive_float, default=None, metavar="M")
        p.set_defaults(func=run_upload)
    else:
        add_connection_options(p, bundled=False)
        p.add_argument("--out", type=Path, metavar="FILE", required=True, help=".waypoints, .txt or .plan")
        p.set_defaults(func=run_download)
    p.add_argument("--json", action="store_true")


def run_upload(args: argparse.Namespace) -> int:
    """``gcs upload``."""
    try:
        mission = read_mission(args.mission)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None
    with vehicle_session(SessionConfig.from_args(args)) as session:
        link = session.link
        home = vehicle_home(link)
        try:
            # any command: the vehicle refuses what it cannot do (a mission saved from it may hold servo,
            # camera or ROI items the bundled SITL does not fly)
            profile = mission_profile(mission)
            validate_mission(
                mission, read_limits(link, offline_limits(args, profile)), supported_commands=None, home=home
            )
        except MissionRejected as exc:
            raise UsageError(f"{args.mission}: {exc}") from None
        result = upload(link, mission, verify=not args.no_verify)
    out = {
        "items": result.items,
        "upload_s": result.upload_s,
        "verified": result.verified,
        "vehicle_changes": list(result.vehicle_changes),
    }
    for change in result.vehicle_changes:
        print(f"gcs upload: note: the vehicle keeps {change}", file=sys.stderr)
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"uploaded {result.items} items in {result.upload_s:.3f} s"
            f"{', verified by download' if result.verified else ''}"
        )
    return EXIT_OK


def run_download(args: argparse.Namespace) -> int:
    """``gcs download``."""
    try:
        mission_format_for(args.out)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None
    with vehicle_session(SessionConfig.from_args(args)) as session:
        result = download(session.link)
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
