"""``gcs learn DEMO... [--frame planar|3d] [--flight N] [--json | --jsonl] [--out MISSION] [--rrd FILE]``.

Subgoals from demonstrations: a planar CSV (``t,y,z,theta``) or a planar vehicle's ``.tlog`` as before, and 3-D
flight logs (``.tlog``, DataFlash ``.bin``, PX4 ``.ulg``) or 3-D CSVs (``t,x,y,z,yaw``: metres north, east, up
of home, yaw radians from north toward east). ``DEMO`` may be several files and directories (every ``.csv``,
``.tlog``, ``.bin``, ``.ulg`` directly in a directory). Without ``--frame`` each file's frame is chosen by
:mod:`groundstation.ingest.frame` (a log whose horizontal motion does not stay on one line is 3-D).

Output: ``--json`` one JSON object (one flight: one file and, for a log of several flights, ``--flight N``);
``--jsonl`` one object per flight, one a line, for every flight of every file, in the order given (3-D objects:
``frame, file, flight, observations, candidates, raw_partitions, home, subgoals [x, y, z, yaw, support, and
lat, lon, alt_m when the log holds a home], sequence, timing_s``; planar lines are the planar ``--json`` object
with ``frame: "planar"``, ``file``, ``flight: 1``). Without either, a table per flight. Files are learned in
``--workers`` local processes (default: one per core, up to the number of files) or, with ``--scheduler
tcp://HOST:PORT``, on that Dask cluster; each finished file is reported on stderr. A file that cannot be
learned gives one line on stderr naming it and the reason; the batch goes on, and the exit status is then 2.
``--out`` and ``--rrd`` take one flight. A mission (``--out``) is written from planar results.

``--joint``: every flight of the files given (or ``--flight N`` of each) is one flight of one route, learned
together (:mod:`groundstation.learning.joint`): one set of subgoals, one visit order, one mission (``--out``), one
recording (``--rrd``). ``--json`` prints the 3-D object of the route (``subgoals``, ``sequence`` the one visit
order, ...) with ``joint: true``, ``files``, ``flights`` (per flight: ``file``, ``flight``, ``observations``, its own
``sequence``, ``edits`` from the route's, ``shared`` share of it assigned to the route's subgoals, ``explained``
share of its motion they explain above the outlier floor, ``fits``, ``reason``, and
``log_mission`` when its log holds a mission) and ``misfits`` (one line per flight that does not fit, also on
stderr). A file that cannot be read is named on stderr and left out (exit status 2); fewer than two flights, or
flights of two frames, are refused.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from groundstation.cli.common import (
    EXIT_OK,
    EXIT_USAGE,
    Progress,
    RuntimeFailure,
    UsageError,
    add_viewer_options,
    maybe_view,
    positive_int,
    writable_outputs,
)
from groundstation.cli.options import (
    add_learn_options,
    add_mission_options,
    learn_settings,
    mission_options,
    offline_limits,
)
from groundstation.cli.report_text import format_learn_table
from groundstation.frames import FRAME_3D, FRAME_NAMES, PLANAR
from groundstation.ingest.errors import DemoFormatError
from groundstation.learning.batch import (
    FileOutcome,
    Learned,
    LearnJob,
    expand_inputs,
    learn_any,
    load_files,
    run_jobs,
)
from groundstation.learning.joint import learn_joint
from groundstation.learning.pipeline import LearnResult
from groundstation.mission.build import NoMission, build_mission
from groundstation.mission.files import MissionFileError, write_mission
from groundstation.mission.items import Mission
from groundstation.mission.validate import MissionRejected
from groundstation.profiles import FrameProfile, profile_for
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, Home

if TYPE_CHECKING:
    from groundstation.frames import Frame
    from groundstation.ingest.track import Demonstration


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs learn``."""
    p.add_argument(
        "demo",
        type=Path,
        nargs="+",
        metavar="DEMO",
        help="demonstration files or directories: planar CSV (t,y,z,theta[,vy,vz,omega]), 3-D CSV "
        "(t,x,y,z,yaw[,roll,pitch][,vx,vy,vz,yaw_rate]), .tlog, DataFlash .bin, PX4 .ulg",
    )
    p.add_argument(
        "--frame",
        choices=FRAME_NAMES,
        default=None,
        help="learn in the planar (east, up, roll) or 3-D (north, east, up, yaw) frame (default: per "
        "file; a log whose horizontal motion does not stay on one line is 3-D)",
    )
    p.add_argument(
        "--flight",
        type=positive_int,
        default=None,
        metavar="N",
        help="learn only flight N (1-based, flights split by arming) of each log (default: every flight)",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="MISSION",
        help="write the mission: QGC WPL 110 (.waypoints, .txt) or QGroundControl .plan",
    )
    p.add_argument("--rrd", type=Path, metavar="FILE", help="write a Rerun recording of the result")
    add_viewer_options(p)
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print one JSON object on stdout (one flight)")
    out.add_argument("--jsonl", action="store_true", help="print one JSON object per flight, one a line")
    p.add_argument(
        "--joint",
        action="store_true",
        help="learn every flight given (of every file, or --flight N of each) as flights of one route: one set "
        "of subgoals, one visit order, one mission; the flights that do not fit are named",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        metavar="N",
        help="local processes for several files (default: one per core, at most one per file)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the files on this Dask (dask.distributed) scheduler instead of local processes",
    )
    add_learn_options(p)
    add_mission_options(p, offline=True)
    p.set_defaults(func=run)


def learned_mission(
    learned: LearnResult, profile: FrameProfile, args: argparse.Namespace, home: Home, limits
) -> Mission:
    """The validated mission of a learning result under the command's mission options; UsageError (exit 2) when
    none can be made or it leaves the limits."""
    try:
        return build_mission(learned, profile.encoder, home, mission_options(args, profile), limits)
    except (NoMission, MissionRejected, ValueError) as exc:
        raise UsageError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """``gcs learn``: one file in this process (with --out, --rrd), or a batch of jobs (module docstring)."""
    files, refused = expand_inputs(args.demo)
    if args.joint:
        return run_joint(args, files, refused)
    several = len(files) + len(refused) > 1  # a directory holding one file is that file
    if several and (args.json or args.out is not None or args.rrd is not None):
        raise UsageError("--json, --out and --rrd take one file; use --jsonl for several")
    if several or args.jsonl or args.scheduler is not None:
        if args.out is not None or args.rrd is not None:
            raise UsageError("--out and --rrd write one file's result: leave out --jsonl and --scheduler")
        return run_batch(args, files, refused)
    if refused:
        raise UsageError(refused[0])
    return run_one(args, files[0])


def run_joint(args: argparse.Namespace, files: list[Path], refused: list[str]) -> int:
    """``--joint``: every flight of every file learned as one route (:mod:`groundstation.learning.joint`); a file
    that cannot be read is named on stderr, the others are learned, and the exit status is then 2."""
    if args.jsonl or args.scheduler is not None:
        raise UsageError("--joint learns one route and prints one object: leave out --jsonl and --scheduler")
    t0 = time.perf_counter()
    for line in refused:
        print(f"gcs: error: {line}", file=sys.stderr, flush=True)
    jobs = [job_of(args, path) for path in files]
    loaded = load_files(jobs, workers=args.workers or max(1, min(len(jobs), os.cpu_count() or 1)))
    bad = len(refused)
    frames: list[tuple[str, Frame]] = []
    demos: list[Demonstration] = []
    for one in loaded:
        if one.refusal is not None:
            print(f"gcs: error: {one.refusal}", file=sys.stderr, flush=True)
            bad += 1
            continue
        assert one.frame is not None  # a file read without refusal has its frame
        frames.append((one.path, one.frame))
        demos += one.demos
    if len({f.name for _, f in frames}) > 1:
        named = ", ".join(f"{p} ({f.name})" for p, f in frames)
        raise UsageError(f"--joint needs flights of one frame; these files are not: {named} (choose one with --frame)")
    if len(demos) < 2:
        raise UsageError(f"--joint needs two flights or more; {len(demos)} could be read")
    ingest_s = time.perf_counter() - t0
    frame = frames[0][1]
    joint = learn_joint(demos, learn_settings(args, frame))
    out = joint.as_json()
    out["timing_s"] = out["timing_s"] | {"ingest": ingest_s, "total": time.perf_counter() - t0}
    profile = profile_for(frame)
    result = joint.result
    mission = None
    if args.out is not None:
        home = result.demo.home or args.home or DEFAULT_HOME
        mission = learned_mission(result, profile, args, home, offline_limits(args, profile))
    if args.rrd is not None:
        profile.write_learn_recording(args.rrd, result)
        out["rrd"] = str(args.rrd)
    if mission is not None:
        out["mission"] = write_out(args, mission)
    for line in out["misfits"]:
        print(f"learn: does not fit the route: {line}", file=sys.stderr, flush=True)
    table = format_learn_table(result) + "".join(
        f"\n{f['file']} flight {f['flight']}: visits {' -> '.join(map(str, f['sequence'])) or '(none)'}"
        + ("" if f["fits"] else f" (does not fit: {f['reason']})")
        for f in out["flights"]
    )
    report(args, out, table)
    return EXIT_USAGE if bad else EXIT_OK


def job_of(args: argparse.Namespace, path: Path) -> LearnJob:
    """The LearnJob of one file under the command's options."""
    settings = (learn_settings(args, PLANAR), learn_settings(args, FRAME_3D))
    return LearnJob(str(path), frame=args.frame, flight=args.flight, settings=settings)


def run_batch(args: argparse.Namespace, files: list[Path], refused: list[str]) -> int:
    """Every flight of every file as JSON lines (or tables), progress and refusals on stderr; exit 2 if any
    file was refused."""
    for line in refused:
        print(f"gcs: error: {line}", file=sys.stderr, flush=True)
    jobs = [job_of(args, f) for f in files]
    workers = args.workers or max(1, min(len(jobs), os.cpu_count() or 1))
    count = {"done": 0}
    pending: dict[int, FileOutcome] = {}

    def on_done(index: int, outcome: FileOutcome) -> None:
        count["done"] += 1
        status = outcome.refusal and "refused" or f"{len(outcome.lines)} flight(s), {outcome.observations} observations"
        print(
            f"learn: [{count['done']}/{len(jobs)}] {outcome.path}: {status} ({outcome.wall_s:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
        pending[index] = outcome
        while count.setdefault("printed", 0) in pending:  # stdout in the order given, as soon as it can be
            emit(args, pending.pop(count["printed"]))
            count["printed"] += 1

    try:
        outcomes = run_jobs(jobs, workers=workers, scheduler=args.scheduler, on_done=on_done)
    except OSError as exc:
        raise RuntimeFailure(str(exc)) from None
    bad = len(refused) + sum(o.refusal is not None for o in outcomes)
    if bad:
        print(f"learn: {bad} of {len(refused) + len(jobs)} file(s) refused", file=sys.stderr, flush=True)
    return EXIT_USAGE if bad else EXIT_OK


def emit(args: argparse.Namespace, outcome: FileOutcome) -> None:
    """One file's flights on stdout (JSON lines, or a short table each), or its refusal on stderr."""
    if outcome.refusal is not None:
        print(f"gcs: error: {outcome.refusal}", file=sys.stderr, flush=True)
        return
    for line in outcome.lines:
        if args.jsonl:
            print(json.dumps(line), flush=True)
        else:
            subgoals = " ".join(
                f"({s['x']:.1f}, {s['y']:.1f}, {s['z']:.1f})" if "x" in s else f"({s['y']:.2f}, {s['z']:.2f})"
                for s in line["subgoals"]
            )
            print(
                f"{line['file']} flight {line['flight']} [{line['frame']}]: {len(line['subgoals'])} subgoals "
                f"{subgoals}; visits {' -> '.join(map(str, line['sequence'])) or '(none)'}"
            )


def run_one(args: argparse.Namespace, path: Path) -> int:
    """One file learned in this process; one flight (or a table per flight) with the mission and recording."""
    writable_outputs(args.out, args.rrd)
    job = job_of(args, path)
    progress = Progress(enabled=True)

    def on_sweep(sweep: int, partitions: int, log_post: float) -> None:
        progress(f"sweep {sweep}: {partitions} partitions, log posterior {log_post:.1f}")

    try:
        learned = learn_any(job, progress=on_sweep)
    except DemoFormatError as exc:
        raise UsageError(str(exc)) from exc
    return finish(args, learned)


def report(args: argparse.Namespace, out: dict, table: str) -> int:
    """Print the result (``--json``: the object; else the table, then the files written) and open the viewer."""
    if args.json:
        print(json.dumps(out))
    else:
        print(table)
        if args.out is not None:
            print(f"mission: {args.out} ({out['mission']['items']} items)")
        if args.rrd is not None:
            print(f"recording: {args.rrd}")
    maybe_view(args, args.rrd)
    return EXIT_OK


def write_out(args: argparse.Namespace, mission: Mission) -> dict:
    """Write ``--out`` (atomically); the ``mission`` object of the JSON output."""
    try:
        write_mission(args.out, mission)
    except MissionFileError as exc:
        raise UsageError(str(exc)) from None
    return {"path": str(args.out), "items": len(mission)}


def finish(args: argparse.Namespace, learned: Learned) -> int:
    """The result of one file: one JSON object (one flight) or a table per flight, the mission and the recording of
    one flight."""
    results = learned.results
    profile = profile_for(learned.frame)
    if (args.json or args.rrd is not None or args.out is not None) and len(results) > 1:
        raise UsageError(
            f"{results[0].demo.source}: {len(results)} flights; --json, --out and --rrd take one (--flight N), "
            "--jsonl gives them all"
        )
    result = results[0]
    out: dict = result.as_json()
    mission = None
    if args.out is not None:  # built and checked before anything is written
        home = result.demo.home or args.home or DEFAULT_HOME  # a log's home, as the vehicle's would be
        mission = learned_mission(result, profile, args, home, offline_limits(args, profile))
    if args.rrd is not None:
        profile.write_learn_recording(args.rrd, result)  # rerun is imported only here: it is slow to import
        out["rrd"] = str(args.rrd)
    if mission is not None:  # last: a recording that fails leaves no mission behind
        out["mission"] = write_out(args, mission)
    return report(args, out, "\n".join(format_learn_table(r) for r in results))
