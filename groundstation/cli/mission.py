"""``gcs upload MISSION --connect URL`` and ``gcs download --connect URL --out FILE``: mission files to and from
a vehicle, with a .plan's geofence and rally points as MISSION_TYPE_FENCE and _RALLY (upload checked against the
vehicle's fence and verified by reading every part back)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from groundstation.cli.common import EXIT_OK, RuntimeFailure, UsageError, positive_float, writable_outputs
from groundstation.cli.options import vehicle_limits
from groundstation.cli.session import SessionConfig, add_connection_options, vehicle_session
from groundstation.mavlink.link import Link
from groundstation.mavlink.mission_client import (
    MissionRejectedByVehicle,
    MissionTransferError,
    download,
    download_fence,
    download_rally,
    upload,
    upload_fence,
    upload_rally,
    vehicle_home,
)
from groundstation.mission.files import (
    MissionFile,
    MissionFileError,
    mission_format_for,
    read_mission_file,
    write_mission,
)
from groundstation.mission.validate import ArenaLimits, MissionRejected, validate_mission
from vehicle_sim.protocol.geofence import Fence, RallyPoint

UNSUPPORTED = 3
"""MAV_MISSION_UNSUPPORTED: a vehicle without fence or rally storage answers an upload of them so."""


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs upload`` or ``gcs download``."""
    if name == "upload":
        p.add_argument("mission", type=Path, metavar="MISSION", help=".waypoints, .txt, .plan or an old .mission")
        add_connection_options(p, bundled=False)
        p.add_argument("--no-verify", action="store_true", help="do not read the mission back to compare")
        p.add_argument(
            "--fence-radius",
            type=positive_float,
            default=None,
            metavar="M",
            help="your own limit on the distance from home, checked with the vehicle's fence (the smaller wins)",
        )
        p.add_argument(
            "--fence-alt-max",
            type=positive_float,
            default=None,
            metavar="M",
            help="your own ceiling above home, checked with the vehicle's (the smaller wins)",
        )
        p.set_defaults(func=run_upload)
    else:
        add_connection_options(p, bundled=False)
        p.add_argument("--out", type=Path, metavar="FILE", required=True, help=".waypoints, .txt or .plan")
        p.set_defaults(func=run_download)
    p.add_argument("--json", action="store_true")


def _note(lines: list[str] | tuple[str, ...], command: str) -> None:
    for line in lines:
        print(f"gcs {command}: {line}", file=sys.stderr)


def run_upload(args: argparse.Namespace) -> int:
    """``gcs upload``."""
    try:
        plan = read_mission_file(args.mission)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None
    _note(plan.notes, "upload")
    with vehicle_session(SessionConfig.from_args(args)) as session:
        link = session.link
        home = vehicle_home(link)
        limits = vehicle_limits(link, args, ArenaLimits())
        try:
            # any command: the vehicle refuses what it cannot do (a mission saved from it may hold servo,
            # camera or ROI items the bundled SITL does not fly)
            validate_mission(plan.mission, limits.with_zones(plan.fence), supported_commands=None, home=home)
        except MissionRejected as exc:
            raise UsageError(f"{args.mission}: {exc}") from None
        result = upload(link, plan.mission, verify=not args.no_verify)
        parts = upload_fence_and_rally(link, plan, verify=not args.no_verify) if is_plan_file(args.mission) else {}
    out = {
        "items": result.items,
        "upload_s": result.upload_s,
        "verified": result.verified,
        "vehicle_changes": list(result.vehicle_changes),
        "fence_items": parts.get("fence", 0),
        "rally_points": parts.get("rally", 0),
        "notes": list(plan.notes),
    }
    for change in result.vehicle_changes:
        print(f"gcs upload: note: the vehicle keeps {change}", file=sys.stderr)
    if args.json:
        print(json.dumps(out))
    else:
        extra = f", {out['fence_items']} fence items, {out['rally_points']} rally points" if parts else ""
        print(
            f"uploaded {result.items} items{extra} in {result.upload_s:.3f} s"
            f"{', verified by download' if result.verified else ''}"
        )
    return EXIT_OK


def is_plan_file(path: Path) -> bool:
    """Whether the file is a JSON plan (its fence and rally points go up with it, empty ones clearing the
    vehicle's, as QGroundControl uploads a plan)."""
    return path.suffix.lower() in (".plan", ".mission")


def upload_fence_and_rally(link: Link, plan: MissionFile, *, verify: bool = True) -> dict[str, int]:
    """MISSION_TYPE_FENCE and _RALLY of a plan; a vehicle without them may refuse empty ones (nothing to clear)."""
    done: dict[str, int] = {}
    kinds: tuple[tuple[str, Fence | tuple[RallyPoint, ...], Callable[..., Any]], ...] = (
        ("fence", plan.fence, upload_fence),
        ("rally", plan.rally, upload_rally),
    )
    for name, items_of, send in kinds:
        empty = items_of.empty if isinstance(items_of, Fence) else not items_of
        try:
            done[name] = send(link, items_of, verify=verify).items
        except MissionRejectedByVehicle as exc:
            if empty and exc.result == UNSUPPORTED:
                done[name] = 0
                continue
            raise
    return done


def run_download(args: argparse.Namespace) -> int:
    """``gcs download``: the mission, and the fence and rally points where the vehicle has them."""
    try:
        mission_format_for(args.out)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None
    writable_outputs(args.out)  # before the vehicle is asked anything
    notes: list[str] = []
    with vehicle_session(SessionConfig.from_args(args)) as session:
        link = session.link
        result = download(link)
        fence = Fence()
        rally: tuple[RallyPoint, ...] = ()
        try:
            fence = download_fence(link)
            rally = download_rally(link, result.mission.home.alt_m)
        except MissionTransferError as exc:
            notes.append(f"note: no fence or rally points read ({exc})")
    try:
        notes += write_mission(args.out, result.mission, fence, rally)
    except MissionFileError as exc:
        raise RuntimeFailure(str(exc)) from None
    _note(notes, "download")
    n_fence = len(fence.polygons) + len(fence.circles)
    out = {
        "items": len(result.mission),
        "fence_zones": n_fence,
        "rally_points": len(rally),
        "download_s": result.download_s,
        "path": str(args.out),
        "notes": notes,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"downloaded {len(result.mission)} items, {n_fence} fence zones, {len(rally)} rally points in "
            f"{result.download_s:.3f} s to {args.out}"
        )
    return EXIT_OK
