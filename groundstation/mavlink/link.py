"""MAVLink link from the ground station to one vehicle: connection, discovery, 1 Hz GCS heartbeat, a receiver
thread that records every packet (both directions) to a tlog and fans messages out to subscriptions, commands
with COMMAND_ACK and retries, parameters and home position, optional MAVLink 2 signing, and re-opening the
connection after a drop (:meth:`Link.reopen`). Nothing here depends on a particular vehicle.
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import select
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING, Any

from groundstation.wire.dialect import enum_name, mavlink, mavutil
from groundstation.wire.telemetry import is_vehicle_heartbeat, known_modes, mode_number
from groundstation.wire.tlog import TlogWriter
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.intake import FrameBucket, scan_frames

if TYPE_CHECKING:
    from vehicle_sim.protocol.signing import Signing

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190
AUTOPILOT_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1

DEFAULT_TIMEOUT_S = 1.5
"""MAVLink mission/command protocol default timeout."""
DEFAULT_RETRIES = 5
"""MAVLink protocol default maximum retries."""
FORCE_ARM_MAGIC = 2989
"""COMPONENT_ARM_DISARM param2 that arms without the pre-arm checks (ArduPilot's magic number for arming)."""
FORCE_DISARM_MAGIC = 21196
"""COMPONENT_ARM_DISARM param2 that disarms even in the air (MAVLink spec; ArduPilot takes it for disarming only)."""

_STREAMED_URL_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")
_LOG_SUFFIXES = (".tlog", ".log", ".bin", ".mavlink", ".raw", ".csv")


class LinkError(Exception):
    """A runtime failure of the link (timeouts, refusals); its message is one line."""


class BadConnectionString(LinkError, ValueError):
    """The connection string is not one pymavlink can open as a live link (bad usage)."""


class LinkTimeout(LinkError):
    """The vehicle did not answer in time, after the retries."""


class CommandFailed(LinkError):
    """The vehicle answered a command with a COMMAND_ACK other than ACCEPTED."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


class ParamError(LinkError):
    """A parameter could not be read or set."""


class HomeUnavailable(LinkTimeout):
    """The vehicle gave no HOME_POSITION by any of the ways asked; the message lists what was tried."""


def parse_connection(url: str) -> tuple[str, int]:
    """(pymavlink device, baud) for udpin:/udpout:/udp:/udpbcast:/tcp:/tcpin: URLs, serial 'DEVICE[,BAUD]' or
    'serial:DEVICE[:BAUD]'; raise BadConnectionString for anything else (notably log files)."""
    url = url.strip()
    if not url:
        raise BadConnectionString("empty connection string")
    if url.startswith(_STREAMED_URL_PREFIXES):
        host_port = url.split(":", 1)[1]
        host, _, port = host_port.rpartition(":")
        if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise BadConnectionString(f"connection string '{url}' must be PREFIX:HOST:PORT")
        return url, 0
    device, baud = url, 57600
    if url.startswith("serial:"):
        device = url[len("serial:") :]
        head, sep, tail = device.rpartition(":")
        if sep and tail.isdigit() and head:
            device, baud = head, int(tail)
    elif "," in url:
        head, _, tail = url.rpartition(",")
        if not tail.isdigit():
            raise BadConnectionString(f"connection string '{url}': baud '{tail}' is not a number")
        device, baud = head, int(tail)
    if device.lower().endswith(_LOG_SUFFIXES) or os.path.isfile(device):
        raise BadConnectionString(f"connection string '{url}' names a file, not a live link")
    if ":" in device and not device.startswith("/"):
        raise BadConnectionString(f"connection string '{url}': unknown scheme (use udpin:, udpout:, tcp:, serial)")
    return device, baud


RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
"""Socket receive buffer asked for on UDP/TCP links (the kernel may cap it at net.core.rmem_max): a
vehicle at a high speed-up, or a receiver thread starved by a busy machine, must not overflow 200 kB."""


def _enlarge_receive_buffer(conn: Any) -> None:
    """Best effort: a larger kernel receive buffer on the connection's socket, if it has one."""
    sock = getattr(conn, "port", None)
    if isinstance(sock, socket.socket):
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        except OSError:
            pass


@dataclass(frozen=True)
class Vehicle:
    """The autopilot we talk to, as discovered from its HEARTBEAT."""

    system_id: int
    component_id: int
    mav_type: int
    autopilot: int
    address: tuple[str, int] | None = None
    """The UDP address its heartbeat came from (None on serial and TCP links): packets claiming its ids from
    anywhere else are dropped."""

    @property
    def is_ardupilot(self) -> bool:
        """ArduPilot conventions apply (mission seq 0 is home, ArduPilot mode numbers)."""
        return self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def is_px4(self) -> bool:
        """PX4 conventions apply (main/sub custom modes, bytewise integer params)."""
        return self.autopilot == mavlink.MAV_AUTOPILOT_PX4


PX4_EQUIVALENT = {"GUIDED": "LOITER", "AUTO": "MISSION"}
"""ArduPilot mode names the ground station flies with, as PX4 names them: GUIDED (arm and wait for commands)
is Hold (AUTO.LOITER), AUTO is Mission."""


class Subscription:
    """A queue of received messages of some types (optionally from one source) for one consumer thread."""

    def __init__(
        self, link: Link, types: frozenset[str], source: tuple[int, int] | None, predicate: Callable[[Any], bool] | None
    ) -> None:
        self._link = link
        self.types = types
        self.source = source
        self.predicate = predicate
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()

    def offer(self, msg: Any) -> None:
        """Called by the receiver thread for every message."""
        if msg.get_type() not in self.types:
            return
        if self.source is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != self.source:
            return
        if self.predicate is not None and not self.predicate(msg):
            return
        self._queue.put(msg)

    def get(self, timeout_s: float) -> Any | None:
        """Next matching message, waiting at most timeout_s; None on timeout."""
        try:
            if timeout_s <= 0:
                return self._queue.get_nowait()
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def close(self) -> None:
        """Stop receiving."""
        self._link._unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


MAX_FRAMES_PER_DATAGRAM = 256
"""Frames parsed from one datagram at most (no MAVLink sender packs more than a handful; a hostile one packs
thousands, and parsing costs per frame)."""
FOREIGN_RATE_HZ = 2000.0
"""Frames per second parsed from one address that is not the vehicle's (the vehicle's own are not limited)."""
FOREIGN_BURST = 2000.0
REBIND_AFTER_S = 3.0
"""Silence from the vehicle's address after which its heartbeat from a new address is believed."""
MAX_SOURCES = 64
"""Heartbeats of at most this many (sysid, compid) sources are kept for discovery (a flood of spoofed sources
must not grow memory without bound)."""


class Link:
    """One MAVLink connection (sysid 255, compid 190, MAVLink 2, ardupilotmega) to one vehicle."""

    def __init__(
        self,
        url: str,
        *,
        tlog: TlogWriter | None = None,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        heartbeat_hz: float = 1.0,
        signing: Signing | None = None,
    ) -> None:
        self._device, self._baud = parse_connection(url)
        self.url = url
        self.tlog = tlog
        self.source_system = source_system
        self.source_component = source_component
        self.signing = signing
        self._send_lock = threading.Lock()
        self._conn = self._open()
        self._subs_lock = threading.Lock()
        self._subs: list[Subscription] = []
        self._heartbeats: dict[tuple[int, int], Any] = {}
        self._latest: dict[str, Any] = {}
        self.vehicle: Vehicle | None = None
        self.rx_packets = 0
        self.rx_from_vehicle = 0
        """Packets received from the discovered vehicle (a liveness counter for retry logic)."""
        self.last_vehicle_rx_s = time.monotonic()
        """Monotonic time of the last packet from the vehicle (of discovery, before any)."""
        self.tx_packets = 0
        self.rx_bad = 0
        """Datagrams or frames that were not valid MAVLink (bad CRC, truncated, bad or missing signature)."""
        self.rx_spoofed = 0
        """Packets with the vehicle's ids from another address (dropped)."""
        self.rx_errors = 0
        """Exceptions the receiver thread caught (port errors; a hostile packet that raised would count here)."""
        self.last_rx_error: str | None = None
        self.reopens = 0
        """How often the connection was re-opened after a drop."""
        self.rx_frames_dropped = 0
        """Frames from addresses other than the vehicle's left unparsed: over their address's frame budget
        (FOREIGN_RATE_HZ) or beyond MAX_FRAMES_PER_DATAGRAM (counted by their headers, a lower bound)."""
        self._budgets: dict[tuple[str, int], FrameBucket] = {}
        self._overflow_budget = FrameBucket(FOREIGN_RATE_HZ, FOREIGN_BURST)
        self._closed = False
        self._stop = threading.Event()
        self._rx_thread = threading.Thread(target=self._rx_loop, name=f"mavlink-rx {url}", daemon=True)
        self._rx_thread.start()
        self._hb_thread: threading.Thread | None = None
        if heartbeat_hz > 0:
            self._hb_thread = threading.Thread(
                target=self._heartbeat_loop, args=(1.0 / heartbeat_hz,), name=f"mavlink-hb {url}", daemon=True
            )
            self._hb_thread.start()

    def _open(self) -> Any:
        try:
            conn = mavutil.mavlink_connection(
                self._device,
                baud=self._baud,
                source_system=self.source_system,
                source_component=self.source_component,
                dialect="ardupilotmega",
                autoreconnect=False,
                retries=1,
            )
        except Exception as exc:  # pymavlink raises OSError, serial.SerialException, ValueError...
            raise LinkError(f"cannot open {self.url}: {exc}") from None
        _enlarge_receive_buffer(conn)
        conn.mav.set_send_callback(self._on_sent)
        if self.signing is not None:
            self.signing.install(conn.mav)
        return conn

    # ------------------------------------------------------------------------------------------ lifecycle

    @classmethod
    def connect(
        cls,
        url: str,
        *,
        timeout_s: float = 10.0,
        tlog: TlogWriter | None = None,
        system_id: int | None = None,
        **kwargs: Any,
    ) -> Link:
        """Open the link and discover the vehicle (raises LinkTimeout if no vehicle heartbeat in timeout_s)."""
        link = cls(url, tlog=tlog, **kwargs)
        try:
            link.discover(timeout_s=timeout_s, system_id=system_id)
        except BaseException:
            link.close()
            raise
        return link

    def reopen(self) -> None:
        """Close and re-open the connection (same URL, same signing streams, same targets), for a link that went
        silent: a TCP peer that dropped us, a serial adapter that came back, a UDP socket in an error state.
        LinkError if it cannot be opened now (the old connection stays closed; try again later)."""
        with self._send_lock:
            if self._closed:
                raise LinkError(f"link {self.url} is closed")
            old = self._conn
            try:
                old.close()
            except Exception:  # noqa: BLE001 - a dead port may fail to close; the new one matters
                pass
            new = self._open()
            new.mav.seq = old.mav.seq
            new.target_system, new.target_component = old.target_system, old.target_component
            self._conn = new
            # a listening (udpin) socket learns where to send from what it receives, but the receive thread
            # reads it past pymavlink: without this the new socket would send nowhere until the vehicle moved
            self._direct_replies(self.vehicle.address if self.vehicle is not None else None)
            self.reopens += 1

    def close(self) -> None:
        """Stop the threads and close the connection (the tlog stays open: its owner closes it)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        for thread in (self._rx_thread, self._hb_thread):
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=2.0)
        with self._send_lock:
            try:
                self._conn.close()
            except Exception:  # noqa: BLE001 - closing a dead port must not mask the real error
                pass

    def __enter__(self) -> Link:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # ------------------------------------------------------------------------------------------ send/receive

    @property
    def mav(self) -> Any:
        """pymavlink MAVLink object, for building messages with its *_encode methods (send with send())."""
        return self._conn.mav

    def send(self, msg: Any) -> None:
        """Send one message (thread-safe, signed if signing is on); it is recorded in the tlog."""
        with self._send_lock:
            if self._closed:
                raise LinkError(f"link {self.url} is closed")
            if self.signing is not None:
                self.signing.keep_time()
            self._conn.mav.send(msg)
            self.tx_packets += 1

    def signing_stats(self) -> dict[str, int] | None:
        """Counters of received signed / rejected packets (None when signing is off)."""
        return None if self.signing is None else self.signing.stats()

    def _silence_hint(self) -> str:
        """Why a vehicle may not have been heard, from what the link did receive (for the discovery error)."""
        stats = self.signing_stats()
        if stats is not None and stats["bad"]:
            return (
                f" ({stats['bad']} packets had signatures that do not match our key: is --signing-key the vehicle's?)"
            )
        if stats is None:
            return " (is a vehicle there? one that signs its link ignores unsigned ground stations: does it need --signing-key?)"
        return " (is a vehicle there? one that signs its link ignores signatures it cannot check: do the keys match?)"

    def _on_sent(self, msg: Any) -> None:
        if self.tlog is not None:
            self.tlog.write(bytes(msg.get_msgbuf()))

    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            conn = self._conn
            try:
                if isinstance(conn, mavutil.mavudp):
                    self._receive_datagram(conn)
                    continue
                msg = conn.recv_msg()
                if msg is None:
                    conn.select(0.05)
                    continue
                self._on_received(msg, None)
            except Exception as exc:  # noqa: BLE001 - a port error or a hostile packet must never stop the receiver
                if self._stop.is_set():
                    return
                self.rx_errors += 1
                self.last_rx_error = f"{type(exc).__name__}: {exc}"
                time.sleep(0.01)

    def _receive_datagram(self, conn: Any) -> None:
        """One UDP datagram, parsed on its own: a truncated or garbled frame from one sender is dropped with its
        datagram instead of corrupting the next sender's packet, and every message keeps its sender address."""
        sock: socket.socket = conn.port
        if not select.select([sock], [], [], 0.05)[0]:
            return
        try:
            data, address = sock.recvfrom(65535)
        except (BlockingIOError, ConnectionRefusedError):
            return  # nothing after all, or an ICMP "port unreachable" for one of our sends
        data = self._within_budget(data, address)
        if not data:
            return
        mav = conn.mav
        messages = mav.parse_buffer(data) or []
        if mav.buf_len():  # an incomplete frame at the datagram's end: drop it (pymavlink would keep it)
            mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, mavlink.HEADER_LEN_V1 + 2
        for msg in messages:
            self._on_received(msg, address)

    def _within_budget(self, data: bytes, address: tuple[str, int]) -> bytes:
        """The part of a datagram to parse: at most MAX_FRAMES_PER_DATAGRAM frames, and from an address that is
        not the vehicle's only as many as its frame budget holds (a flood of packed frames from a stranger cannot
        take the receiver, and the GIL, from the vehicle's telemetry)."""
        vehicle = self.vehicle
        limit = MAX_FRAMES_PER_DATAGRAM
        bucket = None
        now = time.monotonic()
        if vehicle is None or address != vehicle.address:
            bucket = self._budgets.get(address)
            if bucket is None:
                if len(self._budgets) >= MAX_SOURCES:
                    self._budgets = {k: b for k, b in self._budgets.items() if b.level(now) < b.burst}
                bucket = self._overflow_budget
                if len(self._budgets) < MAX_SOURCES:
                    bucket = self._budgets[address] = FrameBucket(FOREIGN_RATE_HZ, FOREIGN_BURST)
            limit = min(limit, bucket.available(now))
        frames, end = scan_frames(data, limit)
        if bucket is not None:
            bucket.spend(frames, now)
        if end < len(data):
            self.rx_frames_dropped += max(1, scan_frames(data[end:], 1)[0])
        return data[:end] if frames else b""

    def _on_received(self, msg: Any, address: tuple[str, int] | None) -> None:
        kind = msg.get_type()
        if kind in ("BAD_DATA", "UNKNOWN"):
            self.rx_bad += 1
            return
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        vehicle = self.vehicle
        from_vehicle = vehicle is not None and source == (vehicle.system_id, vehicle.component_id)
        if from_vehicle and not self._from_vehicle_address(msg, address):
            self.rx_spoofed += 1
            return
        msg._link_address = address
        if self.tlog is not None:
            self.tlog.write(bytes(msg.get_msgbuf()))
        self.rx_packets += 1
        if from_vehicle:
            self.rx_from_vehicle += 1
            self.last_vehicle_rx_s = time.monotonic()
            self._latest[kind] = msg
        if kind == "HEARTBEAT" and (source in self._heartbeats or len(self._heartbeats) < MAX_SOURCES):
            self._heartbeats[source] = msg
        with self._subs_lock:
            subs = list(self._subs)
        for sub in subs:
            sub.offer(msg)

    def _from_vehicle_address(self, msg: Any, address: tuple[str, int] | None) -> bool:
        """Whether a packet with the vehicle's ids really comes from the vehicle's UDP address. A vehicle that
        moved (restarted on a new port) is followed when its HEARTBEAT arrives from the new address after
        REBIND_AFTER_S of silence from the old one; anything else with its ids is a spoof, dropped."""
        vehicle = self.vehicle
        if address is None or vehicle is None or vehicle.address is None or address == vehicle.address:
            return True
        silent = time.monotonic() - self.last_vehicle_rx_s > REBIND_AFTER_S
        if silent and msg.get_type() == "HEARTBEAT" and is_vehicle_heartbeat(msg):
            self.vehicle = dataclasses.replace(vehicle, address=address)
            self._direct_replies(address)
            return True
        return False

    def _direct_replies(self, address: tuple[str, int] | None) -> None:
        """A listening (udpin) link sends to the vehicle's address only, not to every sender pymavlink saw."""
        conn = self._conn
        if address is not None and isinstance(conn, mavutil.mavudp) and conn.udp_server:
            conn.clients = {address}
            conn.clients_last_alive = {address: time.time()}

    def _heartbeat_loop(self, period_s: float) -> None:
        while not self._stop.is_set():
            try:
                self.send(
                    self.mav.heartbeat_encode(
                        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
                    )
                )
            except LinkError:
                return
            except OSError:
                pass
            self._stop.wait(period_s)

    def subscribe(
        self,
        types: Iterable[str],
        *,
        source: tuple[int, int] | None | str = "vehicle",
        predicate: Callable[[Any], bool] | None = None,
    ) -> Subscription:
        """Queue of received messages of these types; source 'vehicle' (default), (sysid, compid) or None: any."""
        if source == "vehicle":
            source = self._vehicle_address()
        sub = Subscription(self, frozenset(types), source, predicate)  # type: ignore[arg-type]  # no longer "vehicle"
        with self._subs_lock:
            self._subs.append(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._subs_lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def latest(self, msg_type: str) -> Any | None:
        """Most recent message of a type from the vehicle, or None."""
        return self._latest.get(msg_type)

    def recv(self, types: Iterable[str], timeout_s: float, predicate: Callable[[Any], bool] | None = None) -> Any:
        """Wait for the next message of these types from the vehicle (raise LinkTimeout after timeout_s)."""
        types = frozenset(types)
        with self.subscribe(types, predicate=predicate) as sub:
            msg = sub.get(timeout_s)
        if msg is None:
            raise LinkTimeout(f"no {'/'.join(sorted(types))} from the vehicle within {timeout_s:g} s")
        return msg

    def is_for_us(self, msg: Any) -> bool:
        """Whether a targeted message is addressed to this GCS (or broadcast, target 0)."""
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        return target_system in (0, self.source_system) and target_component in (0, self.source_component)

    # ------------------------------------------------------------------------------------------ discovery

    def _vehicle_address(self) -> tuple[int, int]:
        if self.vehicle is None:
            raise LinkError(f"no vehicle discovered on {self.url} (call discover first)")
        return self.vehicle.system_id, self.vehicle.component_id

    @property
    def target_system(self) -> int:
        """The vehicle's system id."""
        return self._vehicle_address()[0]

    @property
    def target_component(self) -> int:
        """The vehicle's autopilot component id (set explicitly, never left 0)."""
        return self._vehicle_address()[1]

    def discover(self, timeout_s: float = 10.0, system_id: int | None = None) -> Vehicle:
        """Wait for a vehicle HEARTBEAT (preferring component 1, the autopilot) and target it."""

        def wanted(msg: Any) -> bool:
            return is_vehicle_heartbeat(msg) and (system_id is None or msg.get_srcSystem() == system_id)

        deadline = time.monotonic() + timeout_s
        chosen = None
        fallback = None
        with self.subscribe({"HEARTBEAT"}, source=None, predicate=wanted) as sub:
            for msg in list(self._heartbeats.values()):
                if wanted(msg):
                    sub.offer(msg)
            while True:
                msg = sub.get(deadline - time.monotonic())
                if msg is None:
                    break
                if msg.get_srcComponent() == AUTOPILOT_COMPONENT_ID:
                    chosen = msg
                    break
                if fallback is None:  # an autopilot that is not compid 1: give compid 1 a moment to show up
                    fallback = msg
                    deadline = min(deadline, time.monotonic() + 1.5)
        chosen = chosen or fallback
        if chosen is None:
            raise LinkTimeout(f"no vehicle heartbeat on {self.url} within {timeout_s:g} s{self._silence_hint()}")
        address = getattr(chosen, "_link_address", None)
        self.vehicle = Vehicle(
            chosen.get_srcSystem(), chosen.get_srcComponent(), chosen.type, chosen.autopilot, address
        )
        self._direct_replies(address)
        self._latest["HEARTBEAT"] = chosen
        self._conn.target_system = self.vehicle.system_id
        self._conn.target_component = self.vehicle.component_id
        return self.vehicle

    # ------------------------------------------------------------------------------------------ commands

    def command_long(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
        in_progress_timeout_s: float = 10.0,
        answer_types: Iterable[str] = (),
    ) -> Any:
        """COMMAND_LONG until an ACCEPTED COMMAND_ACK (resent with confirmation+1 on timeout). A message of one of
        ``answer_types`` (the reply a command asks for, which some vehicles send without an ACK) also ends the
        wait and is returned instead of the ACK."""
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        if len(values) != 7:
            raise ValueError("COMMAND_LONG takes at most 7 params")

        def build(attempt: int) -> Any:
            return self.mav.command_long_encode(
                self.target_system, self.target_component, command, min(attempt, 255), *values
            )

        return self._command(command, build, timeout_s, retries, in_progress_timeout_s, frozenset(answer_types))

    def _command(
        self,
        command: int,
        build: Callable[[int], Any],
        timeout_s: float,
        retries: int,
        in_progress_timeout_s: float,
        answer_types: frozenset[str],
    ) -> Any:
        name = enum_name("MAV_CMD", command)

        def relevant(msg: Any) -> bool:
            return msg.get_type() != "COMMAND_ACK" or msg.command == command

        with self.subscribe({"COMMAND_ACK", *answer_types}, predicate=relevant) as sub:
            for attempt in range(retries + 1):
                self.send(build(attempt))
                deadline = time.monotonic() + timeout_s
                while True:
                    ack = sub.get(deadline - time.monotonic())
                    if ack is None:
                        break
                    if ack.get_type() in answer_types:
                        return ack
                    if not self.is_for_us(ack):
                        continue
                    if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                        deadline = time.monotonic() + in_progress_timeout_s
                        continue
                    if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                        return ack
                    raise CommandFailed(
                        f"{name} refused by the vehicle: {enum_name('MAV_RESULT', ack.result)}", ack.result
                    )
        raise LinkTimeout(f"{name}: no COMMAND_ACK after {retries + 1} attempts of {timeout_s:g} s")

    def mode_number(self, mode: str | int) -> int:
        """ArduPilot custom-mode number for a mode name of the vehicle's type (e.g. 'GUIDED' -> 4 on a copter)."""
        if isinstance(mode, int):
            return mode
        if self.vehicle is None:
            raise LinkError("mode names need a discovered vehicle")
        number = mode_number(self.vehicle.mav_type, mode)
        if number is None:
            known = ", ".join(known_modes(self.vehicle.mav_type)) or "none"
            raise LinkError(f"unknown mode '{mode}' for vehicle type {self.vehicle.mav_type} (known: {known})")
        return number

    def set_mode(self, mode: str | int, *, confirm_timeout_s: float | None = None) -> None:
        """MAV_CMD_DO_SET_MODE (ArduPilot: custom mode number; PX4: main/sub mode); optionally wait for the
        vehicle's HEARTBEAT to show it."""
        if self.vehicle is not None and self.vehicle.is_px4 and isinstance(mode, str):
            name = PX4_EQUIVALENT.get(mode.upper(), mode.upper())
            if name not in mavutil.px4_map:
                raise LinkError(f"unknown PX4 mode '{mode}' (known: {', '.join(sorted(mavutil.px4_map))})")
            base, main, sub = mavutil.px4_map[name]
            self.command_long(mavlink.MAV_CMD_DO_SET_MODE, (base, main, sub))
            expected = None
        else:
            expected = self.mode_number(mode)
            self.command_long(mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, expected))
        if confirm_timeout_s is not None and expected is not None:
            self.wait_heartbeat(lambda hb: hb.custom_mode == expected, confirm_timeout_s, f"mode {mode}")

    def arm(self, *, force: bool = False, confirm_timeout_s: float | None = 5.0) -> None:
        """Arm the motors (MAV_CMD_COMPONENT_ARM_DISARM) and wait for the armed flag in the HEARTBEAT."""
        self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, FORCE_ARM_MAGIC if force else 0))
        if confirm_timeout_s is not None:
            self.wait_heartbeat(
                lambda hb: bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), confirm_timeout_s, "armed"
            )

    def disarm(self, *, force: bool = False, confirm_timeout_s: float | None = 5.0) -> None:
        """Disarm the motors and wait for the HEARTBEAT to show it."""
        self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_DISARM_MAGIC if force else 0))
        if confirm_timeout_s is not None:
            self.wait_heartbeat(
                lambda hb: not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, confirm_timeout_s, "disarmed"
            )

    def takeoff(self, alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF to alt_m above home (ArduCopter: in GUIDED, armed)."""
        self.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, 0, 0, alt_m))

    def mission_start(self, first_seq: int = 0, last_seq: int = 0) -> None:
        """MAV_CMD_MISSION_START (first/last item; 0, 0: the whole mission)."""
        self.command_long(mavlink.MAV_CMD_MISSION_START, (first_seq, last_seq))

    def set_message_interval(self, msg_id: int, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream a message at rate_hz (0: stop)."""
        interval_us = -1 if rate_hz <= 0 else 1e6 / rate_hz
        self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us))

    @property
    def heartbeat(self) -> Any | None:
        """The vehicle's latest HEARTBEAT."""
        return self._latest.get("HEARTBEAT")

    @property
    def armed(self) -> bool:
        """Armed flag from the vehicle's latest HEARTBEAT."""
        hb = self.heartbeat
        return bool(hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def wait_heartbeat(self, predicate: Callable[[Any], bool], timeout_s: float, what: str) -> Any:
        """Wait until a vehicle HEARTBEAT satisfies predicate (the latest one counts); LinkTimeout otherwise."""
        with self.subscribe({"HEARTBEAT"}) as sub:
            hb = self.heartbeat
            if hb is not None and predicate(hb):
                return hb
            deadline = time.monotonic() + timeout_s
            while True:
                hb = sub.get(deadline - time.monotonic())
                if hb is None:
                    raise LinkTimeout(f"vehicle not {what} within {timeout_s:g} s")
                if predicate(hb):
                    return hb

    # ------------------------------------------------------------------------------------------ params, home

    def _param_value(self, msg: Any) -> float:
        integer_types = {
            mavlink.MAV_PARAM_TYPE_UINT8: "B",
            mavlink.MAV_PARAM_TYPE_INT8: "b",
            mavlink.MAV_PARAM_TYPE_UINT16: "H",
            mavlink.MAV_PARAM_TYPE_INT16: "h",
            mavlink.MAV_PARAM_TYPE_UINT32: "I",
            mavlink.MAV_PARAM_TYPE_INT32: "i",
        }
        if self.vehicle is not None and self.vehicle.is_px4 and msg.param_type in integer_types:
            raw = struct.pack("<f", msg.param_value)  # PX4 sends integers bytewise in the float's bytes
            fmt = integer_types[msg.param_type]
            return float(struct.unpack("<" + fmt, raw[: struct.calcsize(fmt)])[0])
        return float(msg.param_value)

    def param_read(self, name: str, *, timeout_s: float = 1.0, retries: int = 3) -> float:
        """Value of a vehicle parameter (PARAM_REQUEST_READ by name); ParamError if it never answers."""
        if not 0 < len(name) <= 16:
            raise ParamError(f"parameter name '{name}' must have 1 to 16 characters")
        with self.subscribe({"PARAM_VALUE"}, predicate=lambda m: m.param_id == name) as sub:
            for _ in range(retries + 1):
                self.send(
                    self.mav.param_request_read_encode(
                        self.target_system, self.target_component, name.encode("ascii"), -1
                    )
                )
                msg = sub.get(timeout_s)
                if msg is not None:
                    return self._param_value(msg)
        raise ParamError(
            f"parameter {name}: no PARAM_VALUE after {retries + 1} requests of {timeout_s:g} s "
            "(unknown to the vehicle?)"
        )

    def param_set(
        self,
        name: str,
        value: float,
        *,
        param_type: int = mavlink.MAV_PARAM_TYPE_REAL32,
        timeout_s: float = 1.0,
        retries: int = 3,
    ) -> float:
        """Set a parameter and return the value the vehicle echoes in PARAM_VALUE."""
        with self.subscribe({"PARAM_VALUE"}, predicate=lambda m: m.param_id == name) as sub:
            for _ in range(retries + 1):
                self.send(
                    self.mav.param_set_encode(
                        self.target_system, self.target_component, name.encode("ascii"), float(value), param_type
                    )
                )
                msg = sub.get(timeout_s)
                if msg is not None:
                    return self._param_value(msg)
        raise ParamError(f"parameter {name}: set not acknowledged after {retries + 1} attempts")

    def request_home(
        self, *, timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = 2, stream_wait_s: float = 3.0
    ) -> Home:
        """The vehicle's home from HOME_POSITION, asked for the ways vehicles answer: MAV_CMD_REQUEST_MESSAGE, then
        MAV_CMD_GET_HOME_POSITION (older autopilots), then waiting ``stream_wait_s`` for a streamed one. A reply
        to any of them ends the search. HomeUnavailable, naming each attempt's outcome, if none comes."""
        tried: list[str] = []
        with self.subscribe({"HOME_POSITION"}, predicate=_plausible_home) as sub:
            for command, params in (
                (mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_HOME_POSITION,)),
                (mavlink.MAV_CMD_GET_HOME_POSITION, ()),
            ):
                name = enum_name("MAV_CMD", command)
                try:
                    self.command_long(
                        command, params, timeout_s=timeout_s, retries=retries, answer_types={"HOME_POSITION"}
                    )
                except CommandFailed as exc:
                    tried.append(f"{name} refused ({enum_name('MAV_RESULT', exc.result)})")
                    continue
                except LinkTimeout:
                    tried.append(f"{name} unanswered after {retries + 1} attempts")
                    continue
                msg = sub.get(timeout_s)
                if msg is not None:
                    return _home_of(msg)
                tried.append(f"{name} accepted but no HOME_POSITION followed")
            msg = sub.get(stream_wait_s)
        if msg is not None:
            return _home_of(msg)
        raise HomeUnavailable(
            "no HOME_POSITION from the vehicle: " + "; ".join(tried) + f"; none streamed within {stream_wait_s:g} s"
        )


def _plausible_home(msg: Any) -> bool:
    try:
        _home_of(msg)
    except ValueError:
        return False
    return True


def _home_of(msg: Any) -> Home:
    return Home(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
