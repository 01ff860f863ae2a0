"""A pymavlink ground station for the vehicle_sim tests: the real SITL as a subprocess, spoken to over loopback UDP."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from tests.subprocesses import stop_process

WAIT_S = 15.0
"""Generous wall-clock bound for any single expected message (2 loaded cores)."""


class Heartbeat:
    """A GCS HEARTBEAT every ``period_s`` from a pymavlink connection (in a daemon thread), as every real ground
    station sends: the SITL streams telemetry only to addresses that heartbeat, and its GCS failsafe watches them."""

    def __init__(self, m, period_s: float = 1.0) -> None:
        self.m = m
        self.period_s = period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.m.mav.heartbeat_send(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
                )
            except (OSError, AttributeError):
                pass
            self._stop.wait(self.period_s)

    def stop(self) -> None:
        """Stop heartbeating (the ground station "goes away" for the vehicle)."""
        self._stop.set()
        self._thread.join(2.0)


_HEARTBEATS: dict[int, Heartbeat] = {}


def _with_heartbeat(m, heartbeat: bool):
    if heartbeat:
        _HEARTBEATS[id(m)] = Heartbeat(m)
        close = m.close

        def close_and_stop() -> None:
            stop_heartbeat(m)
            close()

        m.close = close_and_stop
    return m


def stop_heartbeat(m) -> None:
    """Stop the heartbeat thread of a connection made by gcs_link / gcs_peer (if any)."""
    hb = _HEARTBEATS.pop(id(m), None)
    if hb is not None:
        hb.stop()


def gcs_link(port: int = 0, sysid: int = 255, compid: int = 190, heartbeat: bool = True):
    """A pymavlink ground-station connection listening on an ephemeral loopback port, heartbeating at 1 Hz
    (to whoever it last heard from) unless ``heartbeat`` is False."""
    m = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=compid, dialect="ardupilotmega"
    )
    # a test process starved by a busy machine must not lose telemetry to a 200 kB default buffer
    m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
    return _with_heartbeat(m, heartbeat)


def gcs_peer(port: int, sysid: int = 255, compid: int = 190, heartbeat: bool = True):
    """A pymavlink ground station sending to the SITL's ``udpin`` port, heartbeating at 1 Hz unless told not to."""
    m = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid, dialect="ardupilotmega"
    )
    m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
    return _with_heartbeat(m, heartbeat)


def local_port(m) -> int:
    return m.port.getsockname()[1]


@dataclass
class Sitl:
    """A running SITL subprocess and the ground-station link it talks to."""

    proc: subprocess.Popen
    gcs: object
    port_file: str
    stderr_lines: list[str] = field(default_factory=list)
    stderr_reader: threading.Thread | None = None

    def collect_stderr(self) -> None:
        """Keep the SITL's stderr lines (its "Ignored bad ..." reports of input that made a handler raise)."""
        for line in self.proc.stderr:
            self.stderr_lines.append(line.rstrip())

    def ports(self) -> list[int]:
        with open(self.port_file) as f:
            return json.load(f)["ports"]

    def stop(self) -> int:
        stop_process(self.proc)
        try:
            self.gcs.close()
        except Exception:  # noqa: BLE001
            pass
        if self.stderr_reader is not None:
            self.stderr_reader.join(5.0)
        return self.proc.returncode


def start_sitl(tmp_path, *extra: str, speedup: str = "10", connect_gcs: bool = True) -> Sitl:
    """Start ``python -m vehicle_sim`` sending to a fresh GCS socket; wait for its first heartbeat."""
    gcs = gcs_link()
    port_file = str(tmp_path / f"ports-{time.monotonic_ns()}.json")
    args = [sys.executable, "-m", "vehicle_sim", "--speedup", speedup, "--port-file", port_file]
    if connect_gcs:
        args += ["--connect", f"udpout:127.0.0.1:{local_port(gcs)}"]
    args += list(extra)
    proc = subprocess.Popen(
        args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    line = proc.stderr.readline()
    if "ready" not in line:
        proc.kill()
        raise RuntimeError(f"SITL did not start: {line}{proc.stderr.read()}")
    s = Sitl(proc, gcs, port_file)
    s.stderr_reader = threading.Thread(target=s.collect_stderr, daemon=True)  # a full pipe would block the SITL
    s.stderr_reader.start()
    if connect_gcs:
        hb = recv(gcs, "HEARTBEAT")
        assert hb is not None, "no heartbeat from the SITL"
        gcs.target_system, gcs.target_component = 1, 1
    return s


def recv(m, types, cond=None, timeout: float = WAIT_S):
    """First message of ``types`` (str or list) satisfying ``cond``, or None after ``timeout`` wall seconds."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        msg = m.recv_match(type=types, blocking=True, timeout=min(left, 0.5))
        if msg is None:
            continue
        if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
            continue
        if cond is None or cond(msg):
            return msg


def drain(m) -> None:
    """Discard everything already received."""
    while m.recv_match(blocking=False) is not None:
        pass


def command(m, cmd: int, *params: float, timeout: float = WAIT_S):
    """COMMAND_LONG to 1/1; returns its COMMAND_ACK (or None)."""
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(1, 1, cmd, 0, *p)
    return recv(m, "COMMAND_ACK", lambda a: a.command == cmd, timeout)


def command_retrying(m, cmd: int, *params: float, attempts: int = 5, timeout: float = 3.0):
    """command() as a ground station sends it: resent until a COMMAND_ACK comes (UDP may drop either way)."""
    for _ in range(attempts):
        ack = command(m, cmd, *params, timeout=timeout)
        if ack is not None:
            return ack
    return None


QUIET_STREAMS = (
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    mavlink.MAVLINK_MSG_ID_VFR_HUD,
)
"""Streams a test that reads the rest one message at a time turns off (fewer packets to fall behind on)."""


def quiet_streams(m, ids=QUIET_STREAMS) -> None:
    """Stop the streams a test does not read (SET_MESSAGE_INTERVAL -1), each acknowledged."""
    for mid in ids:
        ack = command(m, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, mid


class MissionProgress:
    """Which items a mission got through, from MISSION_ITEM_REACHED (one-shot, may be lost on UDP) and from
    MISSION_CURRENT (streamed): an item counts as done when it was reported reached or when the current item
    moved on from it to the next one."""

    def __init__(self) -> None:
        self.reached: list[int] = []
        self.currents: list[int] = []
        self.complete = False

    def add(self, msg) -> None:
        t = msg.get_type()
        if t == "MISSION_ITEM_REACHED":
            if not self.reached or self.reached[-1] != msg.seq:
                self.reached.append(int(msg.seq))
        elif t == "MISSION_CURRENT":
            if not self.currents or self.currents[-1] != msg.seq:
                self.currents.append(int(msg.seq))
            self.complete = self.complete or msg.mission_state == mavlink.MISSION_STATE_COMPLETE

    def done(self) -> set[int]:
        passed = {
            a for a, b in zip(self.currents, self.currents[1:], strict=False) if b == a + 1 and a >= 1
        }  # 0 is home
        if self.complete and self.currents:
            passed.add(self.currents[-1])
        return set(self.reached) | passed


def set_param(m, name: str, value: float, ptype: int = mavlink.MAV_PARAM_TYPE_REAL32):
    m.mav.param_set_send(1, 1, name.encode(), value, ptype)
    return recv(m, "PARAM_VALUE", lambda v: v.param_id == name)


def item(
    seq: int,
    command: int,
    frame: int = 6,
    p1=0.0,
    p2=0.0,
    p3=0.0,
    p4=0.0,
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
    current: int = 0,
    mission_type: int = 0,
):
    """A MISSION_ITEM_INT message to 1/1."""
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, frame, command, current, 1, p1, p2, p3, p4, x, y, z, mission_type
    )


HOME_LAT, HOME_LON, HOME_ALT = 42.3601, -71.0942, 10.0


def lon_of_y(y_m: float) -> float:
    """The architecture's tangent-plane formula, written independently of vehicle_sim.protocol.geodesy."""
    import math

    a, e2 = 6378137.0, 6.69437999014e-3
    s = math.sin(math.radians(HOME_LAT))
    r_e = a / math.sqrt(1 - e2 * s * s)
    return HOME_LON + math.degrees(y_m / (r_e * math.cos(math.radians(HOME_LAT))))


def wp(seq: int, y_m: float, z_m: float, hold_s: float = 0.0, radius_m: float = 0.0, command: int = 16, frame: int = 6):
    """A location item at planar (y, z)."""
    return item(
        seq,
        command,
        frame,
        p1=hold_s,
        p2=radius_m,
        x=int(round(HOME_LAT * 1e7)),
        y=int(round(lon_of_y(y_m) * 1e7)),
        z=z_m,
    )


def home_item0():
    """Seq 0 as QGC / MAVProxy upload it (home, frame GLOBAL)."""
    return item(0, 16, 0, x=int(HOME_LAT * 1e7), y=int(HOME_LON * 1e7), z=HOME_ALT, current=1)


def upload(m, items, mission_type: int = 0, timeout: float = WAIT_S):
    """Upload ``items`` serving MISSION_REQUEST(_INT) for any seq; returns the final MISSION_ACK."""
    m.mav.mission_count_send(1, 1, len(items), mission_type)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = recv(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout=deadline - time.monotonic())
        if msg is None:
            return None
        if msg.get_type() == "MISSION_ACK":
            return msg
        m.mav.send(items[msg.seq])
    return None


def download(m, mission_type: int = 0, timeout: float = WAIT_S):
    """Download the mission; list of MISSION_ITEM_INT (seq order) or None."""
    m.mav.mission_request_list_send(1, 1, mission_type)
    cnt = recv(m, "MISSION_COUNT", timeout=timeout)
    if cnt is None:
        return None
    out = []
    for seq in range(cnt.count):
        m.mav.mission_request_int_send(1, 1, seq, mission_type)
        it = recv(m, "MISSION_ITEM_INT", lambda i, s=seq: i.seq == s, timeout=timeout)
        if it is None:
            return None
        out.append(it)
    m.mav.mission_ack_send(1, 1, 0, mission_type)
    return out


def raw_spoofing_socket():
    """A raw IPv4 socket that can forge UDP datagrams from any loopback port, or None without the privilege."""
    try:
        return socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
    except OSError:
        return None


def send_spoofed(raw, payload: bytes, src_port: int, dst_port: int) -> None:
    """One UDP datagram 127.0.0.1:src_port -> 127.0.0.1:dst_port that ``src_port`` never sent (a forged source)."""
    import struct

    udp = struct.pack("!HHHH", src_port, dst_port, 8 + len(payload), 0) + payload  # checksum 0: none (IPv4)
    lo = socket.inet_aton("127.0.0.1")
    # version/IHL, TOS, total length, id, flags/fragment, TTL, protocol UDP, checksum (kernel fills it), src, dst
    ip = struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, socket.IPPROTO_UDP, 0, lo, lo)
    raw.sendto(ip + udp, ("127.0.0.1", 0))


def packet(msg, sysid: int = 255, compid: int = 190) -> bytes:
    """The MAVLink 2 bytes of ``msg`` from sysid/compid."""
    return msg.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid))
