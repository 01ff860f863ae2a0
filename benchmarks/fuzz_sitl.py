"""Fuzz campaign against the SITL subprocess while a well-behaved ground station flies a mission. One JSON object.

    python benchmarks/fuzz_sitl.py --packets 100000 [--seed N] [--rate PKT_S] [--sources N] [--speedup K]

Traffic (seeded, so a run can be repeated): valid MAVLink 2 frames of every message id of the ardupilotmega
dialect with random field values (NaN, +-inf, extremes, subnormals, out-of-range enums, random strings and
parameter names), frames of the messages the vehicle handles (commands, mission protocol, parameters, guided
targets, modes, heartbeats, signing), payload mutations with the CRC recomputed, bad CRCs, truncated frames,
MAVLink 1 frames, several frames in one datagram, bad incompatibility flags and plain garbage, each datagram from
one of ``--sources`` sockets (distinct ports) with random system/component ids. Meanwhile a pymavlink ground
station (sysid 255/190, 1 Hz heartbeat, its own port) uploads a mission and flies it in AUTO.

A valid frame that a real vehicle should *obey* (a mode change, arm/disarm, land, RTL, mission start or set-current,
a mission upload, a parameter set of a real parameter, stream rates, SETUP_SIGNING, DO_REPOSITION with a usable
target) would legitimately take the vehicle away from the ground station; such frames are re-addressed to another
system id (``readdressed``) so they still exercise parsing and the target filter. Everything else is addressed to
the vehicle (or broadcast) most of the time.

Fields: ``packets_sent``, ``frames_by_kind``, ``message_ids_sent`` (of ``dialect_message_ids``),
``exceptions_escaped`` (the SITL's "Ignored bad ..." reports and tracebacks on its stderr, plus a crash),
``commands_sent`` / ``commands_unanswered`` (COMMAND_LONG/INT and SET_MODE addressed to the vehicle without
their COMMAND_ACK on the sending socket), ``unexpected_acks`` (ACKs nothing asked for: should be 0), ``mission_completed``, ``realtime_ratio_during_flood`` (sim time over wall time from the
ground station's telemetry; also ``..._before_flood``, 4 s of the same flight just before), the ground station's
ATTITUDE rate (10 Hz nominal at speed-up 1), ``mission_still_flying_when_flood_ended`` (the mission is sized to
outlast the flood), ``achieved_rate_pkt_s``, ``flood_wall_s``. The datagrams are generated before the SITL starts.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import selectors
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402

from vehicle_sim.autopilot.params import PARAM_DEFS  # noqa: E402
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, east_to_lon_deg  # noqa: E402

PARAM_NAMES = [d.name.encode() for d in PARAM_DEFS]
HANDLED = [
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_MODE",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_CLEAR_ALL",
    "MISSION_ACK",
    "MISSION_SET_CURRENT",
    "PARAM_REQUEST_LIST",
    "PARAM_REQUEST_READ",
    "PARAM_SET",
    "REQUEST_DATA_STREAM",
    "SET_POSITION_TARGET_LOCAL_NED",
    "SET_POSITION_TARGET_GLOBAL_INT",
    "TIMESYNC",
    "HEARTBEAT",
    "SETUP_SIGNING",
    "MISSION_WRITE_PARTIAL_LIST",
    "MISSION_REQUEST_PARTIAL_LIST",
    "RADIO_STATUS",
]
CLASS_OF = {cls.msgname: cls for cls in M.mavlink_map.values()}
INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}
FLOAT_SPECIALS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 3.4e38, -3.4e38, 1e-45, 2.0**31, 21196.0)
BASELINE_S = 4.0
"""Wall seconds the ground station measures the vehicle before the flood starts."""
OBEYED_ALWAYS = {
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_SET_MISSION_CURRENT,
}
OBEYED_IF_FINITE = {
    M.MAV_CMD_DO_SET_MODE: (0, 1),
    M.MAV_CMD_COMPONENT_ARM_DISARM: (0,),
    M.MAV_CMD_SET_MESSAGE_INTERVAL: (0, 1),
    M.MAV_CMD_DO_CHANGE_SPEED: (1,),
    M.MAV_CMD_DO_REPOSITION: (1, 4, 5, 6),
}
"""Commands a vehicle would carry out (with these parameters finite): re-addressed, see the module docstring."""


# ----- values and frames --------------------------------------------------------------------------------------------


def field_value(rng: np.random.Generator, ftype: str):
    """A hostile value of one MAVLink field type."""
    if ftype in ("float", "double"):
        if rng.random() < 0.5:
            return FLOAT_SPECIALS[rng.integers(len(FLOAT_SPECIALS))]
        return float(rng.choice([rng.uniform(-1e6, 1e6), float(rng.integers(-5, 40)), rng.uniform(-200, 200)]))
    lo, hi = INT_RANGES[ftype]
    r = rng.random()
    if r < 0.3:
        return int(rng.integers(0, min(hi, 40) + 1))
    if r < 0.5:
        return int(rng.choice([lo, hi, 0, 1]))
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if ftype == "uint64_t" else np.int64))


def random_message(rng: np.random.Generator, cls):
    """An instance of message class ``cls`` with hostile field values (arrays and strings at random lengths)."""
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char":
            n = max(1, length)
            if name == "param_id" and rng.random() < 0.5:
                args.append(PARAM_NAMES[rng.integers(len(PARAM_NAMES))])
            else:
                args.append(bytes(rng.integers(0, 256, int(rng.integers(0, n + 1)), dtype=np.uint8)))
        elif length:
            args.append([field_value(rng, ftype) for _ in range(length)])
        else:
            args.append(field_value(rng, ftype))
    msg = cls(*args)
    for t in ("target_system", "target_component"):
        if hasattr(msg, t) and rng.random() < 0.8:
            setattr(msg, t, int(rng.choice([1, 1, 1, 0])))
    return msg


def takes_over(msg) -> bool:
    """Whether a vehicle should obey ``msg`` in a way that takes it away from the well-behaved ground station."""
    t = msg.get_type()
    if t in ("SETUP_SIGNING", "MISSION_SET_CURRENT", "REQUEST_DATA_STREAM"):
        return True
    if t == "SET_MODE":
        return bool(msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if t == "MISSION_COUNT":
        return 0 < msg.count <= 1000
    if t == "PARAM_SET":
        return msg.param_id.split(b"\0")[0] in PARAM_NAMES if isinstance(msg.param_id, bytes) else True
    if t in ("COMMAND_LONG", "COMMAND_INT"):
        if msg.command in OBEYED_ALWAYS:
            return True
        need = OBEYED_IF_FINITE.get(msg.command)
        if need is not None:
            p = command_params(msg)
            return all(math.isfinite(p[i]) for i in need)
    return False


def command_params(msg) -> tuple[float, ...]:
    """param1..7 of a COMMAND_LONG / COMMAND_INT (x, y as numbers)."""
    if msg.get_type() == "COMMAND_INT":
        return (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
    return (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)


def addressed_to_vehicle(msg) -> bool:
    """What the SITL treats as its own: target 0/1 (system) and 0/1 (component), not from 1/1 itself."""
    if (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1):
        return False
    return getattr(msg, "target_system", 0) in (0, 1) and getattr(msg, "target_component", 0) in (0, 1)


class FrameMaker:
    """Seeded generator of fuzz datagrams; ``decoded`` holds what the SITL will parse out of the last one."""

    KINDS = (
        "valid_any_id",
        "valid_handled",
        "mutated_recrc",
        "bad_crc",
        "truncated",
        "mavlink1",
        "multi",
        "bad_flags",
        "garbage",
    )
    WEIGHTS = (0.30, 0.22, 0.14, 0.08, 0.08, 0.05, 0.05, 0.03, 0.05)

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.ids = sorted(M.mavlink_map)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.readdressed = 0
        self.ids_sent: set[int] = set()

    def _encoder(self):
        rng = self.rng
        sysid = int(rng.choice([255, int(rng.integers(0, 256)), 1]))
        return M.MAVLink(None, srcSystem=sysid, srcComponent=int(rng.integers(0, 256)))

    def _valid_message(self, handled: bool):
        if handled:
            cls = CLASS_OF[HANDLED[self.rng.integers(len(HANDLED))]]
        else:
            cls = M.mavlink_map[self.ids[self.rng.integers(len(self.ids))]]
        msg = random_message(self.rng, cls)
        if takes_over(msg):
            self.readdressed += 1
            msg.target_system = 42
        return msg

    def _frame(self, handled: bool, mavlink1: bool = False) -> bytes:
        for _ in range(20):
            msg = self._valid_message(handled)
            try:
                buf = msg.pack(self._encoder(), force_mavlink1=mavlink1)
            except Exception:  # noqa: BLE001 - a value pymavlink cannot pack (MAVLink 1 and a 24-bit id...)
                continue
            self.ids_sent.add(type(msg).id)  # (an instance's "id" may be one of its fields)
            return bytes(buf)
        return b""

    def _mutated(self) -> bytes:
        buf = bytearray(self._frame(handled=self.rng.random() < 0.5))
        if len(buf) < 14:
            return bytes(buf)
        for _ in range(int(self.rng.integers(1, 4))):
            buf[10 + int(self.rng.integers(0, max(1, len(buf) - 12)))] = int(self.rng.integers(0, 256))
        crc = M.x25crc(bytes(buf[1:-2]))
        msgid = buf[7] | buf[8] << 8 | buf[9] << 16
        cls = M.mavlink_map.get(msgid)
        if cls is not None:
            crc.accumulate(bytes([cls.crc_extra]))
        buf[-2:] = crc.crc.to_bytes(2, "little")
        return bytes(buf)

    def datagram(self) -> tuple[str, bytes]:
        """(kind, bytes) of the next datagram."""
        rng = self.rng
        kind = self.KINDS[int(rng.choice(len(self.KINDS), p=self.WEIGHTS))]
        if kind in ("valid_any_id", "valid_handled"):
            data = self._frame(handled=kind == "valid_handled")
        elif kind == "mutated_recrc":
            data = self._mutated()
        elif kind == "bad_crc":
            buf = bytearray(self._frame(handled=True))
            buf[-1] ^= 1 + int(rng.integers(0, 255))
            data = bytes(buf)
        elif kind == "truncated":
            buf = self._frame(handled=rng.random() < 0.5)
            data = buf[: int(rng.integers(1, max(2, len(buf))))]
        elif kind == "mavlink1":
            data = self._frame(handled=True, mavlink1=True)
        elif kind == "multi":
            data = b"".join(self._frame(handled=rng.random() < 0.7) for _ in range(int(rng.integers(2, 5))))
        elif kind == "bad_flags":
            buf = bytearray(self._frame(handled=True))
            buf[2] |= 0x02 | int(rng.integers(0, 256)) & 0xFE
            data = bytes(buf)
        else:
            data = bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
        return kind, data

    def decode(self, data: bytes) -> list:
        """The messages the SITL will see in ``data`` (parsed the way it parses: one datagram on its own)."""
        return [m for m in parse_datagram(self.parser, data) if m.get_type() not in ("BAD_DATA", "UNKNOWN")]


def parse_datagram(parser, data: bytes) -> list:
    """Every message in one datagram, nothing carried over from the previous one."""
    parser.buf, parser.buf_index = bytearray(), 0
    parser.expected_length, parser.have_prefix_error = M.HEADER_LEN_V1 + 2, False
    try:
        return parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - robust parsing should not raise; count nothing if it does
        return []


# ----- the well-behaved ground station ------------------------------------------------------------------------------


def mission_items(laps: int) -> list:
    """Takeoff, a square (repeated ``laps`` times by a DO_JUMP), land."""
    home = DEFAULT_HOME
    lat = int(round(home.lat_deg * 1e7))

    def it(seq, cmd, frame=6, p1=0.0, p2=0.0, y=None, z=0.0):
        lon = 0 if y is None else int(round(east_to_lon_deg(y, home) * 1e7))
        return M.MAVLink_mission_item_int_message(
            1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, 0, lat if y is not None else 0, lon, z, 0
        )

    return [
        it(0, 16, 0, y=0.0, z=home.alt_m),
        it(1, 22, z=2.0),
        it(2, 16, y=2.0, z=2.0, p1=1.0),
        it(3, 16, y=2.0, z=3.0),
        it(4, 16, y=-2.0, z=3.0),
        it(5, 16, y=-2.0, z=2.0, p1=1.0),
        it(6, 177, 2, p1=2, p2=laps - 1),
        it(7, 21),
    ]


class WellBehavedGcs:
    """pymavlink ground station: heartbeats at 1 Hz, uploads and flies the mission, records telemetry times."""

    def __init__(self, port: int) -> None:
        self.m = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="ardupilotmega"
        )
        self.m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        self.lock = threading.Lock()
        self.attitude: list[tuple[float, int]] = []  # (wall, time_boot_ms)
        self.complete = False
        self.texts: list[str] = []
        self.stop = threading.Event()

    def send(self, msg) -> None:
        with self.lock:
            self.m.mav.send(msg)

    def recv(self, types, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.m.recv_match(type=types, blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcSystem() == 1:
                return msg
        return None

    def command(self, cmd: int, *p: float) -> bool:
        params = list(p) + [0.0] * (7 - len(p))
        for _ in range(5):
            self.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *params))
            ack = self.recv("COMMAND_ACK", 2.0)
            if ack is not None and ack.command == cmd:
                return ack.result == M.MAV_RESULT_ACCEPTED
        return False

    def start(self, laps: int) -> None:
        """Heartbeat, upload, AUTO, arm: the mission is flying when this returns."""
        threading.Thread(target=self._heartbeats, daemon=True).start()
        if self.recv("HEARTBEAT", 30.0) is None:
            raise RuntimeError("no heartbeat from the SITL")
        items = mission_items(laps)
        self.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
        while True:
            r = self.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 10.0)
            if r is None or r.get_type() == "MISSION_ACK":
                break
            self.send(items[r.seq])
        if r is None or r.type != M.MAV_MISSION_ACCEPTED:
            raise RuntimeError(f"mission upload failed: {r}")
        if not (self.command(M.MAV_CMD_DO_SET_MODE, 1, 3) and self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)):
            raise RuntimeError("could not start the mission")
        threading.Thread(target=self._watch, daemon=True).start()

    def _heartbeats(self) -> None:
        while not self.stop.is_set():
            self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
            self.stop.wait(1.0)

    def _watch(self) -> None:
        while not self.stop.is_set():
            msg = self.m.recv_match(blocking=True, timeout=0.2)
            if msg is None or msg.get_srcSystem() != 1:
                continue
            t = msg.get_type()
            if t == "ATTITUDE":
                self.attitude.append((time.monotonic(), msg.time_boot_ms))
            elif t == "MISSION_CURRENT" and msg.mission_state == M.MISSION_STATE_COMPLETE:
                self.complete = True
            elif t == "STATUSTEXT":
                self.texts.append(msg.text)

    def ratio_and_rate(self, t0: float, t1: float) -> tuple[float | None, float | None]:
        pts = [(w, s) for w, s in self.attitude if t0 <= w <= t1]
        if len(pts) < 2:
            return None, None
        (w0, s0), (w1, s1) = pts[0], pts[-1]
        return (s1 - s0) / 1000.0 / (w1 - w0), len(pts) / (t1 - t0)


# ----- the flood -----------------------------------------------------------------------------------------------------


def expected_acks(msgs: list) -> list[tuple[int, int, int]]:
    """(command, sysid, compid) of each COMMAND_ACK the vehicle owes for these parsed messages: COMMAND_LONG/INT
    and SET_MODE (ArduPilot answers SET_MODE with a COMMAND_ACK too) addressed to it."""
    out = []
    for m in msgs:
        if not addressed_to_vehicle(m):
            continue
        t = m.get_type()
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            out.append((m.command, m.get_srcSystem(), m.get_srcComponent()))
        elif t == "SET_MODE":
            out.append((M.MAVLINK_MSG_ID_SET_MODE, m.get_srcSystem(), m.get_srcComponent()))
    return out


class Flood:
    """The fuzz sockets, and the COMMAND_ACKs each still owes."""

    def __init__(self, n_sources: int) -> None:
        self.socks = []
        self.sel = selectors.DefaultSelector()
        for i in range(n_sources):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.socks.append(s)
            self.sel.register(s, selectors.EVENT_READ, i)
        self.pending: Counter = Counter()
        self.commands_sent = 0
        self.unexpected_acks = 0
        self.send_errors = 0
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True

    def send(self, i: int, data: bytes, acks: list[tuple[int, int, int]], port: int) -> None:
        """One datagram from socket ``i``; the ACKs it should bring back are owed from now on."""
        for key in acks:
            self.pending[(i, *key)] += 1
        self.commands_sent += len(acks)
        try:
            self.socks[i].sendto(data, ("127.0.0.1", port))
        except OSError:
            self.send_errors += 1

    def drain(self, timeout_s: float = 0.0) -> None:
        """Read every reply that has arrived, settling the owed ACKs."""
        for key, _ in self.sel.select(timeout_s):
            s = key.fileobj
            while True:
                try:
                    data = s.recv(65535)
                except BlockingIOError:
                    break
                for m in parse_datagram(self.parser, data):
                    if m.get_type() == "COMMAND_ACK":
                        k = (key.data, m.command, m.target_system, m.target_component)
                        if self.pending[k] > 0:
                            self.pending[k] -= 1
                        else:
                            self.unexpected_acks += 1

    def run(self, plan: list, port: int, rate: float) -> tuple[float, float]:
        """Send the planned datagrams at ``rate`` per wall second, then wait 3 s for late replies; (start, end)."""
        t0 = time.monotonic()
        for n, (i, data, acks) in enumerate(plan):
            self.send(i, data, acks, port)
            due = t0 + (n + 1) / rate
            self.drain(0.0)
            while time.monotonic() < due:  # replies wake select early: wait out the rest
                self.drain(due - time.monotonic())
        t1 = time.monotonic()
        while time.monotonic() < t1 + 3.0:
            self.drain(0.1)
        return t0, t1

    def close(self) -> None:
        for s in self.socks:
            s.close()


def plan_traffic(args: argparse.Namespace) -> tuple[list, FrameMaker, Counter]:
    """Every datagram of the campaign, generated before the SITL starts (its cost is not part of the flood)."""
    maker = FrameMaker(args.seed)
    kinds: Counter = Counter()
    plan = []
    for _ in range(args.packets):
        kind, data = maker.datagram()
        plan.append((int(maker.rng.integers(args.sources)), data, expected_acks(maker.decode(data))))
        kinds[kind] += 1
    return plan, maker, kinds


def start_sitl(args: argparse.Namespace, work: Path) -> tuple[subprocess.Popen, int, Path]:
    """The SITL on one udpin port, its stderr to a file; (process, port, stderr path)."""
    port_file, err_path = work / "ports.json", work / "stderr.txt"
    with open(err_path, "w") as err:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "vehicle_sim",
                "--connect",
                "udpin:127.0.0.1:0",
                "--speedup",
                str(args.speedup),
                "--param",
                "DISARM_DELAY=0",
                "--port-file",
                str(port_file),
                "--seed",
                str(args.seed),
            ],
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    deadline = time.monotonic() + 60
    while not port_file.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError("SITL did not start: " + err_path.read_text())
        time.sleep(0.05)
    return proc, json.loads(port_file.read_text())["ports"][0], err_path


def stop(proc: subprocess.Popen) -> None:
    """Terminate the SITL (kill it if it lingers)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def run(args: argparse.Namespace) -> dict:
    """The whole campaign; the JSON report."""
    plan, maker, kinds = plan_traffic(args)
    proc, port, err_path = start_sitl(args, Path(tempfile.mkdtemp(prefix="fuzz-sitl-")))
    gcs, flood = WellBehavedGcs(port), Flood(args.sources)
    try:
        lap_s = 16.0  # sim seconds per lap of the square, about
        gcs.start(laps=max(1, int(math.ceil(1.3 * args.packets / args.rate * args.speedup / lap_s))))
        b0 = time.monotonic()
        time.sleep(BASELINE_S)
        base_ratio, base_hz = gcs.ratio_and_rate(b0, time.monotonic())
        t0, t1 = flood.run(plan, port, args.rate)
        flying_at_end = not gcs.complete
        ratio, att_hz = gcs.ratio_and_rate(t0, t1)
        finish = time.monotonic() + args.finish_timeout
        while not gcs.complete and time.monotonic() < finish and proc.poll() is None:
            time.sleep(0.2)
        alive = proc.poll() is None
    finally:
        gcs.stop.set()
        stop(proc)
        flood.close()
    stderr = err_path.read_text(errors="replace")

    def per_speedup(r):
        return None if r is None else round(r / args.speedup, 3)

    return {
        "packets_sent": args.packets,
        "seed": args.seed,
        "rate_pkt_s": args.rate,
        "achieved_rate_pkt_s": round(args.packets / (t1 - t0), 1),
        "sources": args.sources,
        "speedup": args.speedup,
        "frames_by_kind": dict(sorted(kinds.items())),
        "message_ids_sent": len(maker.ids_sent),
        "dialect_message_ids": len(M.mavlink_map),
        "readdressed": maker.readdressed,
        "exceptions_escaped": stderr.count("Ignored bad") + stderr.count("Traceback") + (0 if alive else 1),
        "sitl_alive": alive,
        "commands_sent": flood.commands_sent,
        "commands_unanswered": sum(flood.pending.values()),
        "unexpected_acks": flood.unexpected_acks,
        "send_errors": flood.send_errors,
        "mission_completed": gcs.complete,
        "mission_still_flying_when_flood_ended": flying_at_end,
        "realtime_ratio_before_flood": per_speedup(base_ratio),
        "realtime_ratio_during_flood": per_speedup(ratio),
        "gcs_attitude_hz_before_flood": None if base_hz is None else round(base_hz, 1),
        "gcs_attitude_hz_during_flood": None if att_hz is None else round(att_hz, 1),
        "flood_wall_s": round(t1 - t0, 2),
    }


def main(argv: list[str] | None = None) -> int:
    """Command line; prints the JSON report; exit 2 on bad usage."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--packets", type=int, default=100_000, help="datagrams to send (default 100000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the traffic (default 0)")
    p.add_argument("--rate", type=float, default=1500.0, help="datagrams per wall second (default 1500)")
    p.add_argument("--sources", type=int, default=64, help="fuzzing sockets, each its own port (default 64)")
    p.add_argument("--speedup", type=float, default=1.0, help="SITL speed-up (default 1: real time)")
    p.add_argument("--finish-timeout", type=float, default=120.0, help="wall s to wait for the mission to end")
    args = p.parse_args(argv)
    if args.packets < 1 or args.rate <= 0 or args.sources < 1 or args.speedup <= 0:
        print("fuzz_sitl: error: --packets, --rate, --sources and --speedup must be positive", file=sys.stderr)
        return 2
    print(json.dumps(run(args)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
