"""SITL benchmark: real-time factor at maximum speed-up, and flight accuracy. Prints one JSON object.

Real-time factor: the SITL runs as a subprocess (one process = one core) flying
a mission with the default telemetry, while this process drains the UDP stream
with pymavlink (on the other core); the figure is sim time advanced over wall
time between arming at SIM_SPEEDUP=0 (max) and MISSION_CURRENT COMPLETE.
Also the in-process cost of one 20 ms tick (autopilot + 8 physics steps).
``--model quad3d``: the same for the 3-D vehicle, flying a three-lap 3-D mission (a slanted climb, a level, a
vertical and a descending leg, 60-85 m each), landing at home.

``--packed-flood [--compare-with CHECKOUT]``: the SITL at speed-up 1 on one udpin port while one source sends
175 datagrams (58 a second, issue #23's flood), each packed with 2,000-2,900 frames: a stranger's GCS
heartbeats (valid: the source becomes a stream peer, the worst case) or bad-CRC frames; a heartbeating GCS
measures its ATTITUDE rate and the real-time ratio before and during the flood and sends a COMMAND_LONG every
0.25 s, counting those answered within 1.5 s.

``--peer-flood [--compare-with CHECKOUT]``: instead, the SITL at speed-up 1 on one udpin port, a heartbeating pymavlink GCS measuring
its ATTITUDE rate and the real-time ratio for 5 s, then 1,500 one-heartbeat sources (distinct ports, kept open)
and 2,000 garbage datagrams from distinct ports, then the same 5 s measurement ("before" / "after", plus the
SITL's resident memory). Without the peer table's bound and expiry, every one of those sources got the full
telemetry stream.

Flight accuracy: the autopilot's guidance + inner loops + physics (the same
code the SITL runs), from hover at the default speed limits: 1 m horizontal
step, 1 m vertical step, and upright-to-inverted (CMD_NAV_ATTITUDE_TIME roll 180,
altitude held).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from vehicle_sim.autopilot.guidance import ATT, POS, Goal, Guidance  # noqa: E402
from vehicle_sim.model.planar import hover_state  # noqa: E402
from vehicle_sim.plant.physics import Plant  # noqa: E402
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, east_to_lon_deg, global_from_offsets  # noqa: E402

TOL_M = 0.05
TOL_DEG = 5.0


def settle_time(t: np.ndarray, err: np.ndarray, tol: float) -> float:
    """First time after which |err| stays within tol."""
    bad = np.nonzero(np.abs(err) > tol)[0]
    return 0.0 if len(bad) == 0 else float(t[min(bad[-1] + 1, len(t) - 1)])


def simulate(goal: Goal, x0: np.ndarray, seconds: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    plant, g = Plant(x0), Guidance()
    xs = []
    for _ in range(int(round(seconds / 0.02))):
        xs.append(plant.advance(g.update(goal, plant.state, 0.02)).copy())
    return np.arange(1, len(xs) + 1) * 0.02, np.array(xs)


def accuracy() -> dict:
    speeds = dict(v_h_m_s=1.5, v_up_m_s=1.0, v_dn_m_s=0.75)
    out = {}
    t, xs = simulate(Goal(POS, y_m=1.0, z_m=2.0, **speeds), hover_state(0.0, 2.0))
    out["step_1m_horizontal"] = {
        "overshoot_m": round(float(max(0.0, xs[:, 0].max() - 1.0)), 4),
        "settling_s": round(settle_time(t, xs[:, 0] - 1.0, TOL_M), 3),
        "max_alt_dev_m": round(float(np.abs(xs[:, 1] - 2.0).max()), 4),
    }
    t, xs = simulate(Goal(POS, y_m=0.0, z_m=3.0, **speeds), hover_state(0.0, 2.0))
    out["step_1m_vertical"] = {
        "overshoot_m": round(float(max(0.0, xs[:, 1].max() - 3.0)), 4),
        "settling_s": round(settle_time(t, xs[:, 1] - 3.0, TOL_M), 3),
    }
    t, xs = simulate(Goal(ATT, z_m=2.0, roll_rad=math.pi, **speeds), hover_state(0.0, 2.0), 5.0)
    roll_err = np.degrees(np.array([math.remainder(th - math.pi, 2 * math.pi) for th in xs[:, 2]]))
    out["upright_to_inverted"] = {
        "roll_overshoot_deg": round(float(max(0.0, np.degrees(xs[:, 2].max() - math.pi))), 3),
        "roll_settling_s": round(settle_time(t, roll_err, TOL_DEG), 3),
        "altitude_lost_m": round(float(2.0 - xs[:, 1].min()), 4),
        "alt_settling_s": round(settle_time(t, xs[:, 1] - 2.0, TOL_M), 3),
    }
    return out


def tick_cost_us(model: str = "planar") -> float:
    """In-process cost of one tick (autopilot guidance + 8-step physics block), microseconds."""
    from vehicle_sim.autopilot.autopilot import Autopilot
    from vehicle_sim.autopilot.guidance3d import Guidance3D
    from vehicle_sim.autopilot.kinematics import QUAD3D
    from vehicle_sim.autopilot.params import QUAD3D_DEFAULTS, ParamStore
    from vehicle_sim.plant.physics3d import Plant3D

    if model == "quad3d":
        ap = Autopilot(ParamStore(QUAD3D_DEFAULTS), DEFAULT_HOME, kinematics=QUAD3D, guidance=Guidance3D())
        plant = Plant3D()
    else:
        ap = Autopilot(ParamStore(), DEFAULT_HOME)
        plant = Plant(hover_state(0.0, 0.0))
    ap.set_mode(4)
    ap.on_ground, ap.x = True, plant.state
    ap.arm()
    ap.takeoff(2.0)
    n = 5000
    t0 = time.perf_counter()
    for k in range(n):
        x = plant.state
        plant.advance(ap.tick(k * 0.02, x, plant.on_ground, 0.02))
    return (time.perf_counter() - t0) / n * 1e6


def _planar_mission(home) -> list:
    lat = int(round(home.lat_deg * 1e7))

    def it(seq, cmd, frame=6, p1=0.0, p2=0.0, y=None, z=0.0):
        lon = 0 if y is None else int(round(east_to_lon_deg(y, home) * 1e7))
        return mavutil.mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, 0, lat if y is not None else 0, lon, z, 0
        )

    return [
        it(0, 16, 0, y=0.0, z=home.alt_m),
        it(1, 22, z=2.0),
        it(2, 16, y=2.0, z=2.0),
        it(3, 16, y=2.0, z=3.0),
        it(4, 16, y=-2.0, z=3.0),
        it(5, 16, y=-2.0, z=2.0),
        it(6, 42703, 2, p1=2.0, p2=180.0),
        it(7, 177, 2, p1=2, p2=8),
        it(8, 21),
    ]


def _quad3d_mission(home) -> list:
    """Take-off to 10 m, a slanted climb, a level leg, a vertical leg, a descent, 3 laps (DO_JUMP), land at home."""

    def it(seq, cmd, frame=6, p1=0.0, p2=0.0, ne=None, z=0.0):
        lat, lon = (0, 0) if ne is None else (int(round(float(v) * 1e7)) for v in global_from_offsets(*ne, home))
        return mavutil.mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, math.nan, lat, lon, z, 0
        )

    return [
        it(0, 16, 0, ne=(0.0, 0.0), z=home.alt_m),
        it(1, 22, z=10.0),
        it(2, 16, ne=(60.0, 0.0), z=20.0),
        it(3, 16, ne=(60.0, 60.0), z=20.0),
        it(4, 16, ne=(60.0, 60.0), z=40.0),
        it(5, 16, ne=(0.0, 80.0), z=30.0),
        it(6, 177, 2, p1=2, p2=2),
        it(7, 21, ne=(0.0, 0.0)),
    ]


def realtime_factor(model: str = "planar") -> dict:
    home = DEFAULT_HOME
    gcs = mavutil.mavlink_connection(
        "udpin:127.0.0.1:0", source_system=255, source_component=190, dialect="ardupilotmega"
    )
    port = gcs.port.getsockname()[1]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vehicle_sim",
            "--connect",
            f"udpout:127.0.0.1:{port}",
            "--speedup",
            "1",
            "--param",
            "DISARM_DELAY=0",
            "--model",
            model,
        ],
        stderr=subprocess.DEVNULL,
    )
    try:
        gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        m = gcs.mav
        items = _quad3d_mission(home) if model == "quad3d" else _planar_mission(home)
        m.mission_count_send(1, 1, len(items), 0)
        while True:
            r = gcs.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=10)
            if r is None or r.get_type() == "MISSION_ACK":
                break
            m.send(items[r.seq])
        m.command_long_send(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0)
        gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=10)
        m.param_set_send(1, 1, b"SIM_SPEEDUP", 0.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
        m.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        t_sim0 = None
        n_msgs = 0
        w0 = time.perf_counter()
        while True:
            msg = gcs.recv_match(blocking=True, timeout=30)
            if msg is None:
                raise RuntimeError("SITL went silent")
            n_msgs += 1
            if t_sim0 is None and hasattr(msg, "time_boot_ms"):
                t_sim0, w0 = msg.time_boot_ms / 1000.0, time.perf_counter()
            if msg.get_type() == "MISSION_CURRENT" and msg.mission_state == 5:
                break
            if hasattr(msg, "time_boot_ms"):
                t_sim = msg.time_boot_ms / 1000.0
        wall = time.perf_counter() - w0
        sim = t_sim - t_sim0
        return {
            "model": model,
            "sim_s": round(sim, 2),
            "wall_s": round(wall, 3),
            "realtime_factor": round(sim / wall, 1),
            "messages_received": n_msgs,
            "messages_per_sim_s": round(n_msgs / sim, 1),
        }
    finally:
        proc.terminate()
        proc.wait(10)
        gcs.close()


def _window(gcs, seconds: float, speedup: float, sources: list) -> dict:
    """A well-behaved GCS's view over ``seconds`` of wall time (ATTITUDE rate; sim time / wall time / speed-up),
    and how many datagrams the flood's sources received meanwhile (none of them should get a stream)."""
    while gcs.recv_match(blocking=False) is not None:  # what queued up before the window does not count
        pass
    for s in sources:
        _drain_socket(s)
    first = last = None
    n = 0
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        msg = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
        if msg is None:
            continue
        now = time.perf_counter()
        n += 1
        first = first or (now, msg.time_boot_ms)
        last = (now, msg.time_boot_ms)
    ratio = None if first is None or last is first else (last[1] - first[1]) / 1000.0 / (last[0] - first[0]) / speedup
    got = [_drain_socket(s) for s in sources]
    return {
        "attitude_hz": round(n / seconds, 2),
        "realtime_ratio": None if ratio is None else round(ratio, 3),
        "flood_sources_receiving": sum(1 for g in got if g),
        "datagrams_to_flood_sources": sum(got),
    }


def _drain_socket(s) -> int:
    n = 0
    while True:
        try:
            s.recv(65535)
        except BlockingIOError:
            return n
        n += 1


def _rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS"))


def peer_flood(
    n_sources: int = 1500, n_garbage: int = 2000, window_s: float = 5.0, speedup: float = 1.0, tree: str | None = None
) -> dict:
    """Real-time ratio and a heartbeating GCS's ATTITUDE rate (10 Hz x speed-up nominal) before and after
    ``n_sources`` sockets (distinct ports, kept open and read) each send one GCS heartbeat and ``n_garbage``
    datagrams of garbage come from distinct ports; the SITL on one udpin port (``tree``: that checkout's code)."""
    import socket
    import tempfile
    import threading

    work = tempfile.mkdtemp(prefix="bench-flood-")
    proc, port = _start_udpin_sitl(tree, speedup, work)  # "python -m" puts the working directory first on the path
    sources: list[socket.socket] = []
    stop = threading.Event()
    try:
        gcs = _heartbeating_gcs(port, stop)
        before = _window(gcs, window_s, speedup, []) | {"rss_kb": _rss_kb(proc.pid)}
        hb = mavutil.mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(
            mavutil.mavlink.MAVLink(None, srcSystem=200, srcComponent=190)
        )
        t0 = time.perf_counter()
        for _ in range(n_sources):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setblocking(False)
            s.sendto(hb, ("127.0.0.1", port))
            sources.append(s)
        for _ in range(n_garbage):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as g:
                g.sendto(b"\xfd\x09garbage, not MAVLink", ("127.0.0.1", port))
        sent_s = time.perf_counter() - t0
        after = _window(gcs, window_s, speedup, sources) | {"rss_kb": _rss_kb(proc.pid)}
        return {
            "speedup": speedup,
            "one_heartbeat_sources": n_sources,
            "garbage_datagrams": n_garbage,
            "send_wall_s": round(sent_s, 3),
            "window_s": window_s,
            "before": before,
            "after": after,
        }
    finally:
        stop.set()
        proc.terminate()
        proc.wait(10)
        for s in sources:
            s.close()


def _heartbeating_gcs(port: int, stop):
    """A pymavlink ground station on the SITL's port, heartbeating at 1 Hz until ``stop``; after its first HEARTBEAT."""
    import socket
    import threading

    gcs = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="ardupilotmega"
    )
    gcs.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)

    def beat() -> None:
        while not stop.is_set():
            gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
            stop.wait(1.0)

    threading.Thread(target=beat, daemon=True).start()
    gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
    return gcs


def _start_udpin_sitl(tree: str | None, speedup: float, work: str) -> tuple[subprocess.Popen, int]:
    port_file = os.path.join(work, "ports.json")
    env = dict(os.environ, PYTHONPATH=tree) if tree else None
    proc = subprocess.Popen(
        [sys.executable, "-m", "vehicle_sim", "--connect", "udpin:127.0.0.1:0", "--speedup", str(speedup)]
        + ["--port-file", port_file],
        stderr=subprocess.DEVNULL,
        env=env,
        cwd=tree,
    )
    while not os.path.exists(port_file):
        time.sleep(0.05)
    with open(port_file) as f:
        return proc, json.load(f)["ports"][0]


def packed_frames(kind: str, n: int, rng: np.random.Generator) -> bytes:
    """One datagram of ``n`` frames: GCS heartbeats of system 200, or the same with their CRC broken."""
    enc = mavutil.mavlink.MAVLink(None, srcSystem=200, srcComponent=190)
    hb = bytearray(mavutil.mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(enc))
    if kind == "bad_crc":
        hb[-1] ^= 0xFF
    del rng
    return bytes(hb) * n


def packed_flood(kind: str, tree: str | None = None, speedup: float = 1.0, window_s: float = 3.0) -> dict:
    """The GCS's ATTITUDE rate, the real-time ratio and commands answered, before and during the packed flood."""
    import socket
    import tempfile
    import threading

    work = tempfile.mkdtemp(prefix="bench-packed-")
    proc, port = _start_udpin_sitl(tree, speedup, work)
    stop = threading.Event()
    try:
        gcs = _heartbeating_gcs(port, stop)
        before = _measure(gcs, window_s, speedup)
        rng = np.random.default_rng(0)
        datagrams = [packed_frames(kind, int(rng.integers(2000, 2901)), rng) for _ in range(175)]
        sent = {"bytes": 0, "frames": 0}

        def flood() -> None:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as f:
                f.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
                t0 = time.perf_counter()
                for k, d in enumerate(datagrams):
                    while time.perf_counter() < t0 + k / 58.0:
                        time.sleep(0.001)
                    f.sendto(d, ("127.0.0.1", port))
                    sent["bytes"] += len(d)

        flooder = threading.Thread(target=flood, daemon=True)
        flooder.start()
        during = _measure(gcs, 175 / 58.0, speedup)
        flooder.join()
        after = _measure(gcs, window_s, speedup)
        return {
            "kind": kind,
            "datagrams": len(datagrams),
            "bytes_sent": sent["bytes"],
            "frames_sent": sum(len(d) // 21 for d in datagrams),
            "before": before,
            "during": during,
            "after": after,
            "attitude_rate_during_over_before": round(during["attitude_hz"] / max(before["attitude_hz"], 1e-9), 3),
        }
    finally:
        stop.set()
        proc.terminate()
        proc.wait(10)


def _measure(gcs, seconds: float, speedup: float) -> dict:
    """ATTITUDE rate and real-time ratio over ``seconds``, with a COMMAND_LONG (REQUEST_MESSAGE HEARTBEAT) every
    0.25 s whose COMMAND_ACK must come within 1.5 s."""
    while gcs.recv_match(blocking=False) is not None:
        pass
    first = last = None
    n = 0
    pending: dict[int, float] = {}
    answered = sent = 0
    t_start = time.perf_counter()
    t_end = t_start + seconds
    next_cmd = t_start
    confirmation = 0
    while time.perf_counter() < t_end + (1.5 if pending else 0.0):
        now = time.perf_counter()
        if now < t_end and now >= next_cmd:
            confirmation = (confirmation + 1) % 256
            gcs.mav.command_long_send(1, 1, 512, confirmation, 0, 0, 0, 0, 0, 0, 0)  # REQUEST_MESSAGE HEARTBEAT
            pending[confirmation] = now
            sent += 1
            next_cmd += 0.25
        msg = gcs.recv_match(type=["ATTITUDE", "COMMAND_ACK"], blocking=True, timeout=0.05)
        if msg is None:
            continue
        now = time.perf_counter()
        if msg.get_type() == "COMMAND_ACK":
            # the ACK carries no confirmation: the oldest pending command is the one answered
            if pending:
                oldest = min(pending, key=pending.get)
                if now - pending.pop(oldest) <= 1.5:
                    answered += 1
            continue
        if now > t_end:
            continue
        n += 1
        first = first or (now, msg.time_boot_ms)
        last = (now, msg.time_boot_ms)
    ratio = None if first is None or last is first else (last[1] - first[1]) / 1000.0 / (last[0] - first[0]) / speedup
    return {
        "attitude_hz": round(n / seconds, 2),
        "realtime_ratio": None if ratio is None else round(ratio, 3),
        "commands_sent": sent,
        "commands_answered": answered,
    }


def main() -> None:
    args = sys.argv[1:]
    if "--packed-flood" in args:
        tree = args[args.index("--compare-with") + 1] if "--compare-with" in args else None
        out = {}
        for kind in ("heartbeats", "bad_crc"):
            out[kind] = {"this": packed_flood(kind)}
            if tree:
                out[kind][os.path.basename(os.path.normpath(tree))] = packed_flood(kind, tree)
        print(json.dumps({"packed_flood": out}))
        return
    if "--peer-flood" in args:
        tree = args[args.index("--compare-with") + 1] if "--compare-with" in args else None
        out = {}
        for k in (1.0, 10.0):
            out[f"speedup_{k:g}"] = {"this": peer_flood(speedup=k)}
            if tree:  # the same measurement on another checkout (e.g. main), in the same run
                out[f"speedup_{k:g}"][os.path.basename(os.path.normpath(tree))] = peer_flood(speedup=k, tree=tree)
        print(json.dumps({"peer_flood": out}))
        return
    if "--model" in args and args[args.index("--model") + 1] == "quad3d":
        print(json.dumps({"realtime": realtime_factor("quad3d"), "tick_cost_us": round(tick_cost_us("quad3d"), 1)}))
        return
    out = {
        "realtime": realtime_factor(),
        "tick_cost_us": round(tick_cost_us(), 1),
        "accuracy": accuracy(),
        "settling_tolerance": {"position_m": TOL_M, "roll_deg": TOL_DEG},
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
