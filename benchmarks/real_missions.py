"""Every collected real Copter mission file (tests/data/missions) flown two ways; prints one JSON object.

1. As a user flies it: ``gcs fly FILE --speedup K --json`` (the bundled SITL started by ``gcs`` at the file's home,
   the vehicle model chosen by the file, the fence and rally points of a .plan uploaded with it); recorded: exit
   status, ``completed`` and ``all_reached`` of its report, the items not reached, wall seconds.
2. Uploaded with ``gcs upload`` to a hand-started ``vehicle-sim --model quad3d`` at the file's home, and flown in
   AUTO to the end by a MAVProxy-like driver (below).

Per file: whether it was read (and its notes), uploaded and verified by read-back, whether the flight completed
(MISSION_CURRENT COMPLETE and disarmed, or parked at a final LOITER_UNLIM with everything before it reached), the
items reported reached (MISSION_ITEM_REACHED) and not, sim and wall seconds. The vehicle is driven as MAVProxy
drives an ArduCopter (``mode AUTO``, ``arm throttle``: AUTO_OPTIONS bit 0 lets it arm in AUTO, bit 1 starts the
mission), by a pymavlink ground station; the upload is the real ``gcs upload`` process.

    python benchmarks/real_missions.py [--speedup K] [FILE ...]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from groundstation.mission.files import MissionFileError, read_mission_file  # noqa: E402
from vehicle_sim.protocol.geodesy import horizontal_distance_m  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "missions"
M = mavutil.mavlink
LOITER_UNLIM, NAV_DELAY = 17, 93
LANDING = frozenset({20, 21})
"""Missions ending with these end disarmed; others end hovering at their last item, as ArduCopter's do."""


def files() -> list[Path]:
    """The collected mission files (not the README)."""
    return sorted(p for p in DATA.rglob("*") if p.is_file() and p.suffix != ".md")


def budget_s(mission) -> float:
    """Generous sim-time budget: the path at 1.5 m/s, holds and delays, ten minutes more."""
    home = mission.home
    pts = [(it.lat_deg, it.lon_deg) for it in mission.items[1:] if it.has_location and it.has_position]
    path = sum(horizontal_distance_m(b[0], b[1], type(home)(a[0], a[1], 0)) for a, b in zip(pts, pts[1:], strict=False))
    holds = sum(max(0.0, it.param1) for it in mission.items[1:] if it.command in (16, 19, 82, NAV_DELAY))
    return 600.0 + path / 1.5 + holds + 200.0 * sum(it.command == 18 for it in mission.items)


def fly(path: Path, speedup: float) -> dict:
    out: dict = {"file": str(path.relative_to(ROOT))}
    try:
        mf = read_mission_file(path)
    except MissionFileError as exc:
        return out | {"read": False, "error": str(exc)}
    out |= {"read": True, "notes": len(mf.notes), "items": len(mf.mission), "vehicle": mf.vehicle}
    home = mf.home
    work = Path(tempfile.mkdtemp(prefix="real-missions-"))
    port_file = work / "ports.json"
    sitl = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vehicle_sim",
            "--model",
            "quad3d",
            f"--home={home.lat_deg},{home.lon_deg},{home.alt_m}",  # "=": a southern latitude starts with "-"
        ]
        + ["--connect", "udpin:127.0.0.1:0", "--port-file", str(port_file), "--speedup", str(speedup)],
        stdout=subprocess.DEVNULL,
        stderr=open(work / "sitl.log", "w"),
        cwd=ROOT,
    )
    stop = threading.Event()
    t0 = time.monotonic()
    try:
        while not port_file.exists():
            if sitl.poll() is not None:
                return out | {"uploaded": False, "error": f"vehicle-sim exited with {sitl.returncode}"}
            time.sleep(0.05)
        port = json.loads(port_file.read_text())["ports"][0]
        url = f"udpout:127.0.0.1:{port}"
        up = subprocess.run(
            [sys.executable, "-m", "groundstation.cli.main", "upload", str(path), "--connect", url, "--json"],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        if up.returncode != 0:
            return out | {"uploaded": False, "error": up.stderr.strip().splitlines()[-1] if up.stderr else ""}
        out |= {"uploaded": True, "verified": json.loads(up.stdout)["verified"]}
        out |= _follow(url, mf.mission, budget_s(mf.mission), stop)
    finally:
        stop.set()
        sitl.terminate()
        sitl.wait(10)
        out["wall_s"] = round(time.monotonic() - t0, 1)
    return out


def gcs_fly(path: Path, speedup: float) -> dict:
    """``gcs fly FILE`` as a user runs it: its exit status and what its JSON report says."""
    work = Path(tempfile.mkdtemp(prefix="real-missions-fly-"))
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "groundstation.cli.main", "fly", str(path), "--speedup", str(speedup), "--json"]
        + ["--tlog", str(work / "flight.tlog"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=work,
    )
    out: dict = {"status": proc.returncode, "wall_s": round(time.monotonic() - t0, 1)}
    try:
        report = json.loads(proc.stdout)
    except ValueError:
        return out | {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "no report"}
    if "error" in report:
        return out | {"error": report["error"]}
    items = report.get("waypoints", [])
    return out | {
        "completed": bool(report.get("completed")),
        "all_reached": bool(report.get("all_reached")),
        "not_reached": [w["seq"] for w in items if not w.get("reached")],
        "vehicle_flight_s": report.get("vehicle_flight_s"),
    }


def _follow(url: str, mission, budget: float, stop: threading.Event) -> dict:
    gcs = mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect="ardupilotmega")

    def beat() -> None:
        while not stop.is_set():
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            stop.wait(1.0)

    threading.Thread(target=beat, daemon=True).start()
    gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
    for cmd, params in ((176, (1, 3)), (400, (1,))):  # mode AUTO, arm (AUTO starts the mission on arming)
        for _ in range(5):
            p = list(params) + [0] * (7 - len(params))
            gcs.mav.command_long_send(1, 1, cmd, 0, *p)
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
            if ack is not None and ack.command == cmd:
                break
        if ack is None or ack.result != 0:
            return {"completed": False, "error": f"command {cmd} answered {None if ack is None else ack.result}"}
    reached: set[int] = set()
    last = len(mission) - 1
    ends_parked = mission.items[-1].command == LOITER_UNLIM
    t_boot = 0.0
    armed, state, current = True, 0, 0
    while t_boot < budget:
        msg = gcs.recv_match(
            type=["MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT", "ATTITUDE"], blocking=True, timeout=5
        )
        if msg is None or msg.get_srcSystem() != 1:
            if msg is None:
                break
            continue
        kind = msg.get_type()
        if kind == "MISSION_ITEM_REACHED":
            reached.add(int(msg.seq))
        elif kind == "MISSION_CURRENT":
            state, current = msg.mission_state, msg.seq
        elif kind == "HEARTBEAT":
            armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        else:
            t_boot = msg.time_boot_ms / 1000.0
        parked = ends_parked and current == last and set(range(1, last)) <= reached
        landed = not armed or mission.items[-1].command not in LANDING
        if (state == M.MISSION_STATE_COMPLETE and landed) or parked:
            break
    wanted = set(range(1, last + (0 if ends_parked else 1)))
    landed = not armed or mission.items[-1].command not in LANDING
    complete = (state == M.MISSION_STATE_COMPLETE and landed) or (ends_parked and current == last)
    return {
        "completed": bool(complete and wanted <= reached),
        "reached": len(reached & wanted),
        "of": len(wanted),
        "not_reached": sorted(wanted - reached),
        "sim_s": round(t_boot, 1),
        "parked_at_loiter_unlim": ends_parked,
    }


def main() -> None:
    args = sys.argv[1:]
    speedup = 30.0
    if "--speedup" in args:
        i = args.index("--speedup")
        speedup = float(args[i + 1])
        del args[i : i + 2]
    chosen = [Path(a).resolve() for a in args] or files()
    results = [fly(p, speedup) | {"gcs_fly": gcs_fly(p, speedup)} for p in chosen]
    flown = [r for r in results if r.get("vehicle") in (None, "copter")]
    by_gcs_fly = [r["gcs_fly"] for r in flown]
    print(
        json.dumps(
            {
                "speedup": speedup,
                "files": len(results),
                "uploaded_verified": sum(bool(r.get("verified")) for r in results),
                "completed_every_item_reached": sum(bool(r.get("completed")) for r in flown),
                "gcs_fly_copter_files": len(flown),
                "gcs_fly_completed_every_item_reached": sum(
                    r.get("status") == 0 and bool(r.get("completed")) and bool(r.get("all_reached")) for r in by_gcs_fly
                ),
                "results": results,
            }
        )
    )


if __name__ == "__main__":
    main()
