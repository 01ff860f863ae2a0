"""Soak: missions flown back to back by ``gcs fly`` (a subprocess, as a user runs it) on the bundled SITL, planar
and 3-D, while faults from a seeded schedule are injected. Prints one JSON object.

The ground station talks to the vehicle through a relay (this process) that can lose and duplicate packets in
bursts and cut the link for longer than the vehicle's GCS failsafe (FS_GCS_ENABLE 1, RTL, after FS_GCS_TIMEOUT
2 s). An observer ground station (system 254, so the failsafe does not watch it) listens to the vehicle
directly: its view decides each mission's outcome. Faults, one per mission, drawn from the seed: none, a burst
of loss and duplication, a link cut, a second ground station uploading another mission, a hostile sender
flooding packed frames, ``gcs`` killed (SIGKILL) and resumed with ``gcs fly --resume``, the vehicle restarted.

Outcomes: *completed* (the last ``gcs`` exits 0 with ``completed: true``); *ended safely* (otherwise the vehicle
ends disarmed on the ground, or holding in LOITER / RTL / LAND, which is what the failsafe settings and
``--on-interrupt`` say it should do); *unsafe* (anything else: a fence breach, a disarm in the air, a vehicle
left flying a mission with nobody following it after the wait). Also: exceptions escaped (a ``Traceback`` on
``gcs``'s stderr, ``Ignored bad`` or ``Traceback`` on the SITL's), tlog packets lost beyond the wire (packets
the relay delivered to ``gcs`` before its last tlog record, less the vehicle's packets in that tlog), and the
worst telemetry rate the observer saw (ATTITUDE per wall second over nominal).

    python benchmarks/soak.py [--missions N] [--seed S] [--speedup K]
"""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
M = mavutil.mavlink
PY = sys.executable
FAULTS = ("none", "none", "loss_burst", "link_cut", "second_gcs", "flood", "kill_resume", "vehicle_restart")
MODE_LOITER, MODE_RTL, MODE_LAND, MODE_AUTO = 5, 6, 9, 3
SAFE_HOLD_MODES = frozenset({MODE_LOITER, MODE_RTL, MODE_LAND})
FAILSAFE = ("--param", "FS_GCS_ENABLE=1", "--param", "FS_GCS_TIMEOUT=2")


class Relay:
    """UDP between ``gcs`` and the vehicle: loss and duplication bursts, cuts; counts and stamps deliveries."""

    def __init__(self, vehicle_port: int, rng: random.Random) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.gcs: tuple[str, int] | None = None
        self.rng = rng
        self.loss = self.dup = 0.0
        self.cut = False
        self.delivered: list[float] = []
        """Wall times of the vehicle's packets delivered to ``gcs``."""
        self.stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            if self.cut or self.rng.random() < self.loss:
                continue
            up = addr != self.vehicle
            if up:
                self.gcs = addr
            dest = self.vehicle if up else self.gcs
            if dest is None:
                continue
            for _ in range(2 if self.rng.random() < self.dup else 1):
                try:
                    self.sock.sendto(data, dest)
                except OSError:
                    continue
                if not up:
                    self.delivered.append(time.time())


@dataclass
class Observer:
    """A ground station on the vehicle's own port (sysid 254): heartbeat, mode, position, texts, ATTITUDE rate."""

    port: int
    armed: bool = False
    mode: int = 0
    up_m: float = 0.0
    texts: list[str] = field(default_factory=list)
    disarmed_up_m: list[float] = field(default_factory=list)
    attitude_times: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=254, source_component=190, dialect="ardupilotmega"
        )
        self.stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def retarget(self, port: int) -> None:
        """The vehicle restarted on a new port."""
        self.stop.set()
        time.sleep(0.1)
        self.port = port
        self.__post_init__()

    def _run(self) -> None:
        last_beat = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now - last_beat > 0.5:
                self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_beat = now
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_srcSystem() != 1:
                continue
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                if self.armed and not armed:
                    self.disarmed_up_m.append(self.up_m)
                self.armed, self.mode = armed, msg.custom_mode
            elif kind == "LOCAL_POSITION_NED":
                self.up_m = -msg.z
            elif kind == "ATTITUDE":
                self.attitude_times.append(time.monotonic())
            elif kind == "STATUSTEXT":
                self.texts.append(msg.text)

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)


class Vehicle:
    """The SITL subprocess (restartable), its stderr kept."""

    def __init__(self, extra: tuple[str, ...], speedup: float, work: Path) -> None:
        self.extra, self.speedup, self.work = extra, speedup, work
        self.stderr: list[str] = []
        self.restarts = 0
        self.start()

    def start(self) -> None:
        pf = self.work / f"ports-{time.monotonic_ns()}.json"
        args = [PY, "-m", "vehicle_sim", "--connect", "udpin:127.0.0.1:0", "--port-file", str(pf)]
        self.proc = subprocess.Popen(
            [*args, "--speedup", str(self.speedup), *FAILSAFE, *self.extra],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        threading.Thread(target=lambda p=self.proc: self.stderr.extend(p.stderr), daemon=True).start()
        while not pf.exists():
            time.sleep(0.02)
        self.port = json.loads(pf.read_text())["ports"][0]

    def restart(self) -> None:
        self.proc.kill()
        self.proc.wait(10)
        self.restarts += 1
        self.start()

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


def _packed_flood(port: int, seconds: float) -> None:
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(M.MAVLink(None, srcSystem=200, srcComponent=190))
    data = bytes(hb) * 2500
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            s.sendto(data, ("127.0.0.1", port))
            time.sleep(1 / 58)


def _second_gcs_upload(port: int, mission_file: Path) -> None:
    """Another ground station (255/190 too, as QGroundControl defaults) uploads the same mission file (MAVProxy's
    loader), mid-flight, on its own socket."""
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    loader.load(str(mission_file))
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    conn.mav.mission_count_send(1, 1, loader.count())
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=1)
        if msg is None:
            break
        if msg.get_type() == "MISSION_ACK":
            break
        wp = loader.wp(msg.seq)
        conn.mav.mission_item_int_send(
            1, 1, msg.seq, wp.frame, wp.command, wp.current, wp.autocontinue, wp.param1, wp.param2, wp.param3,
            wp.param4, int(wp.x * 1e7) if wp.command != 20 else 0, int(wp.y * 1e7) if wp.command != 20 else 0, wp.z,
        )  # fmt: skip
    conn.close()


def _gcs(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([PY, "-m", "groundstation.cli.main", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)  # fmt: skip


def _tlog_vehicle_records(path: Path) -> list[float]:
    if not path.exists():
        return []
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while True:
        msg = log.recv_match()
        if msg is None:
            return out
        if msg.get_srcSystem() == 1 and msg.get_type() != "BAD_DATA":
            out.append(getattr(msg, "_timestamp", 0.0))


def _wait_settled(obs: Observer, budget_s: float) -> None:
    """Wait until the vehicle is disarmed, or holding in a safe mode, or the budget is spent."""
    t_end = time.monotonic() + budget_s
    while time.monotonic() < t_end:
        if not obs.armed:
            return
        time.sleep(0.1)


def fly_one(k: int, fault: str, rng: random.Random, vehicle: Vehicle, relay: Relay, obs: Observer, mission: Path,
            work: Path) -> dict:  # fmt: skip
    """One mission with one fault; its outcome from the observer's view."""
    tlog = work / f"m{k}.tlog"
    relay.gcs = None  # the previous gcs process is gone: nothing goes to its port any more
    relay.delivered.clear()
    obs.command(M.MAV_CMD_DO_SET_MODE, 1, MODE_LOITER)  # between missions, as a user leaves the vehicle
    time.sleep(0.3)
    obs.texts.clear()
    obs.disarmed_up_m.clear()
    args = ("fly", str(mission), "--connect", f"udpout:127.0.0.1:{relay.port}", "--tlog", str(tlog), "--json")
    t0 = time.monotonic()
    proc = _gcs(*args, "--quiet")
    delay = rng.uniform(1.5, 3.0)
    stderr, stdout, final = "", "", proc
    time.sleep(delay)
    killed = restarted = False
    if fault == "loss_burst":
        relay.loss, relay.dup = 0.3, 0.2
        time.sleep(rng.uniform(0.5, 2.0))
        relay.loss = relay.dup = 0.0
    elif fault == "link_cut":
        relay.cut = True
        time.sleep(rng.uniform(3.0, 5.0))  # longer than FS_GCS_TIMEOUT 2 s
        relay.cut = False
    elif fault == "second_gcs":
        _second_gcs_upload(vehicle.port, mission)
    elif fault == "flood":
        _packed_flood(vehicle.port, rng.uniform(1.0, 2.5))
    elif fault == "kill_resume" and proc.poll() is None:
        proc.kill()
        killed = True
        out, err = proc.communicate()
        stderr += err
        time.sleep(rng.uniform(0.2, 1.0))
        final = _gcs("fly", "--resume", str(mission), "--connect", f"udpout:127.0.0.1:{relay.port}", "--tlog",
                     str(work / f"m{k}-resume.tlog"), "--json", "--quiet")  # fmt: skip
    elif fault == "vehicle_restart":
        vehicle.restart()
        relay.vehicle = ("127.0.0.1", vehicle.port)
        obs.retarget(vehicle.port)
        restarted = True
    try:
        out, err = final.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        final.kill()
        out, err = final.communicate()
    stdout, stderr = out, stderr + err
    if final is not proc and proc.poll() is None:
        proc.kill()
    report = {}
    try:
        report = json.loads(stdout) if stdout.strip() else {}
    except json.JSONDecodeError:
        pass
    completed = final.returncode == 0 and bool(report.get("completed"))
    if not completed:
        _wait_settled(obs, 90.0)
    breaches = [t for t in obs.texts if t.startswith("Fence breach")]
    air_disarms = [u for u in obs.disarmed_up_m if u > 0.3]
    stranded = obs.armed and obs.mode not in SAFE_HOLD_MODES
    safe = not breaches and not air_disarms and not stranded
    lost = None
    if fault in ("none", "loss_burst", "flood", "second_gcs"):  # a cut re-opens gcs's socket (a new port)
        records = _tlog_vehicle_records(tlog)
        if records:  # a packet is in the tlog within 0.25 s of its delivery; the last second is not judged
            horizon = max(records) - 1.0
            lost = sum(t <= horizon for t in relay.delivered) - sum(t <= horizon + 0.25 for t in records)
    if obs.armed:  # leave the vehicle on the ground for the next mission
        obs.command(M.MAV_CMD_DO_SET_MODE, 1, MODE_LAND)
        _wait_settled(obs, 60.0)
    return {
        "fault": fault,
        "completed": completed,
        "safe": safe,
        "exit": final.returncode,
        "traceback": "Traceback" in stderr,
        "failure": report.get("failure") if report else (stderr.strip().splitlines() or [""])[-1][:120],
        "fence_breaches": len(breaches),
        "disarmed_in_air": len(air_disarms),
        "stranded": stranded,
        "tlog_lost": lost,
        "attitude_worst": _worst_rate([t for t in obs.attitude_times if t >= t0], 10.0 * vehicle.speedup),
        "wall_s": round(time.monotonic() - t0, 1),
        "killed": killed,
        "restarted": restarted,
    }


def _worst_rate(times: list[float], nominal_hz: float) -> float | None:
    """The worst whole wall second's ATTITUDE count over the run's median second (the ground station sets the
    stream rates, so the median is the nominal rate); None for a run under three seconds."""
    del nominal_hz
    if len(times) < 10 or times[-1] - times[0] < 3.0:
        return None
    t0 = times[0]
    seconds = int(times[-1] - t0)
    counts = Counter(int(t - t0) for t in times)
    per_s = sorted(counts.get(s, 0) for s in range(seconds))
    median = per_s[len(per_s) // 2]
    return round(per_s[0] / median, 3) if median else 0.0


def soak(n_missions: int, seed: int, speedup: float) -> dict:
    rng = random.Random(seed)
    work = Path(tempfile.mkdtemp(prefix="soak-"))
    planar = work / "square.waypoints"
    learned = subprocess.run([PY, "-m", "groundstation.cli.main", "learn", str(ROOT / "missions/square.csv"), "--out",
                              str(planar)], capture_output=True, text=True, cwd=ROOT)  # fmt: skip
    if learned.returncode != 0:
        raise SystemExit(f"gcs learn failed: {learned.stderr}")
    three_d = ROOT / "tests/data/missions/ardupilot/copter_glitch_mission.txt"
    runs = []
    for model, mission, extra in (
        ("planar", planar, ()),
        ("quad3d", three_d, ("--model", "quad3d", "--home=-35.362881,149.165222,582.0")),
    ):
        vehicle = Vehicle(extra, speedup, work)
        relay = Relay(vehicle.port, random.Random(rng.random()))
        obs = Observer(vehicle.port)
        time.sleep(1.0)
        for _ in range(n_missions // 2):
            fault = rng.choice(FAULTS)
            result = fly_one(len(runs), fault, rng, vehicle, relay, obs, mission, work) | {"model": model}
            obs.attitude_times.clear()
            runs.append(result)
            print(json.dumps(result), file=sys.stderr, flush=True)
        rates = [r["attitude_worst"] for r in runs if r.get("model") == model and not r["restarted"]]
        worst = min((x for x in rates if x is not None), default=None)
        runs.append({"model": model, "worst_attitude_rate_over_nominal": worst, "summary": True})
        obs.stop.set()
        relay.stop.set()
        vehicle.stop()
        sitl_escaped = [line for line in vehicle.stderr if "Ignored bad" in line or "Traceback" in line]
        runs[-1]["sitl_exceptions"] = len(sitl_escaped)
    flights = [r for r in runs if not r.get("summary")]
    summaries = [r for r in runs if r.get("summary")]
    lost = [r["tlog_lost"] for r in flights if r["tlog_lost"] is not None]
    return {
        "missions": len(flights),
        "seed": seed,
        "speedup": speedup,
        "faults": dict(Counter(r["fault"] for r in flights)),
        "missions_completed": sum(r["completed"] for r in flights),
        "missions_ended_safely": sum((not r["completed"]) and r["safe"] for r in flights),
        "unsafe_outcomes": sum(not r["safe"] for r in flights),
        "exceptions_escaped": sum(r["traceback"] for r in flights) + sum(s["sitl_exceptions"] for s in summaries),
        "tlog_packets_lost_beyond_wire": sum(max(0, x) for x in lost),
        "tlog_checked_runs": len(lost),
        "worst_telemetry_rate_over_nominal": {s["model"]: s["worst_attitude_rate_over_nominal"] for s in summaries},
        "unsafe": [r for r in flights if not r["safe"]],
        "not_completed": [
            {k: r[k] for k in ("fault", "model", "exit", "failure")} for r in flights if not r["completed"]
        ],
    }


def main() -> None:
    args = sys.argv[1:]

    def option(name: str, default: str) -> str:
        return args[args.index(name) + 1] if name in args else default

    signal.signal(signal.SIGINT, signal.default_int_handler)
    print(
        json.dumps(soak(int(option("--missions", "100")), int(option("--seed", "0")), float(option("--speedup", "10"))))
    )


if __name__ == "__main__":
    main()
