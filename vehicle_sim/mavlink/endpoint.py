"""UDP side of the vehicle: sockets, the parser, stream peers, rate limits, signing, fan-out sending.

``udpout:HOST:PORT`` sends to HOST:PORT from an ephemeral local socket (and answers what comes back): a fixed
output, which always receives the telemetry streams. ``udpin:HOST:PORT`` binds (PORT 0 = ephemeral) and
answers whoever talks to it. Who receives what (:mod:`vehicle_sim.mavlink.peers`): replies go to the address
that asked; streams and broadcasts go to the fixed outputs and to the stream peers, the addresses that keep
sending a GCS heartbeat (at most ``max_peers``). Every datagram is rate limited per source address (and the
addresses that are not peers share one more budget), then
parsed on its own by one parser (so no per-address parser state exists to leak: garbage from any number of
addresses leaves nothing behind); garbage, bad CRCs, unknown message ids and, with signing on, packets
without a valid signature are dropped and counted, never reaching the vehicle.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.mavlink.parser import VerifyingParser
from vehicle_sim.mavlink.peers import (
    DEFAULT_MAX_PEERS,
    PEER_TIMEOUT_S,
    STRANGER_RATE_HZ,
    PeerTable,
    RateLimiter,
    TokenBucket,
    is_gcs_heartbeat,
)
from vehicle_sim.protocol.intake import scan_frames
from vehicle_sim.protocol.signing import Signing

Link = tuple[int, tuple]
"""Where a packet came from / a reply goes: (index of the socket, remote address)."""
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
"""Kernel receive buffer asked for on each socket, so a burst from many sources is not dropped before it is read."""
MAX_DATAGRAMS_PER_POLL = 1024
"""Datagrams read from one socket per poll (the rest wait for the next poll, 20 ms of sim time later at most)."""
MAX_FRAMES_PER_DATAGRAM = 256
"""Frames parsed from one datagram at most (a 64 kB datagram can pack 5,000 heartbeats; no real sender packs more
than a handful)."""
PARSE_BUDGET_S = 0.004
"""CPU time one poll may spend parsing (the thread's own time, so a process the machine keeps waiting is not
charged for the wait); what is left of a poll's datagrams then is dropped, counted (each
source's first datagram of the poll excepted). Stream peers are served lightest first (a ground station that
sends a few packets a poll before a flood), so the budget falls on the heaviest sender; with the per-source and strangers' frame rates it keeps the physics, the autopilot and the
ground stations' telemetry on time whatever arrives (ArduPilot bounds its MAVLink processing per loop by time)."""
DESTINATIONS_REFRESH_S = 0.5
"""How often (wall) the cached list of stream destinations is re-checked for expired peers."""


@dataclass(frozen=True)
class LinkSpec:
    """A parsed ``--connect`` URL."""

    kind: str  # "udpout" | "udpin"
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> LinkSpec:
        """Parse ``udpout:HOST:PORT`` / ``udpin:HOST:PORT``; ValueError with the reason."""
        parts = url.split(":")
        if len(parts) != 3 or parts[0] not in ("udpout", "udpin"):
            raise ValueError(f"--connect {url!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
        try:
            port = int(parts[2])
        except ValueError as exc:
            raise ValueError(f"--connect {url!r}: port is not a number") from exc
        if not 0 <= port <= 65535 or (parts[0] == "udpout" and port == 0):
            raise ValueError(f"--connect {url!r}: port out of range")
        if not parts[1]:
            raise ValueError(f"--connect {url!r}: empty host")
        return cls(parts[0], parts[1], port)


@dataclass
class EndpointStats:
    """Counters of what the endpoint received and dropped."""

    datagrams: int = 0
    dropped: int = 0
    """Datagrams not parsed at all: over their source's frame rate, the strangers' shared budget, or the poll's
    parse time."""
    frames_dropped: int = 0
    """Frames not parsed (the first of each dropped datagram, and the tails of datagrams cut to their sender's
    budget; counted by their headers, so a lower bound)."""
    truncated: int = 0
    """Datagrams parsed only in part (more frames than their sender's budget or MAX_FRAMES_PER_DATAGRAM)."""
    over_time: int = 0
    """Datagrams dropped because the poll's PARSE_BUDGET_S was spent."""
    messages: int = 0
    bad: int = 0
    """Garbage, bad CRC, truncated, unknown id, or a signature refused."""


class _Sink:
    """File-like target for the encoder: sends each packet to the chosen destinations."""

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.dests: list[Link] = []

    def write(self, buf: bytes) -> None:
        """Send one packed packet to every chosen destination (errors ignored: UDP is lossy)."""
        socks = self.endpoint.sockets
        for i, addr in self.dests:
            try:
                socks[i].sendto(buf, addr)
            except OSError:
                pass  # nobody listening there (ICMP refused) or a transient error: UDP is lossy


def _open_socket(spec: LinkSpec) -> tuple[socket.socket, tuple | None]:
    """A non-blocking UDP socket for one --connect, and its fixed destination (udpout) or None (udpin)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    except OSError:
        pass  # the kernel caps it at net.core.rmem_max; best effort
    dest = None
    if spec.kind == "udpin":
        s.bind((spec.host, spec.port))
    else:
        dest = socket.getaddrinfo(spec.host, spec.port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
        s.bind(("127.0.0.1" if str(dest[0]).startswith("127.") else "0.0.0.0", 0))  # AF_INET: a str host
    s.setblocking(False)
    return s, dest


class Endpoint:
    """All sockets of the vehicle, its stream peers and its one parser (wall-clock timers read ``now``)."""

    def __init__(
        self,
        specs: list[LinkSpec],
        sysid: int = 1,
        compid: int = 1,
        *,
        max_peers: int = DEFAULT_MAX_PEERS,
        peer_timeout_s: float = PEER_TIMEOUT_S,
        signing: Signing | None = None,
        limiter: RateLimiter | None = None,
        now: Callable[[], float] = time.monotonic,
        parse_budget_s: float = PARSE_BUDGET_S,
    ) -> None:
        """``parse_budget_s``: wall time one :meth:`receive` may spend parsing (tests of other limits lift it)."""
        self.parse_budget_s = parse_budget_s
        self.specs = specs
        self.sockets: list[socket.socket] = []
        self.fixed: list[Link] = []
        self.peers: PeerTable[Link] = PeerTable(max_peers, peer_timeout_s, now)
        self.limiter = limiter if limiter is not None else RateLimiter(now=now)
        self.strangers = TokenBucket(STRANGER_RATE_HZ, STRANGER_RATE_HZ)
        self.signing = signing if signing is not None else Signing()
        self.stats = EndpointStats()
        self._now = now
        for i, spec in enumerate(specs):
            sock, dest = _open_socket(spec)
            self.sockets.append(sock)
            if dest is not None:
                self.fixed.append((i, dest))
        self._parser = VerifyingParser(self.signing)
        self._sink = _Sink(self)
        self.mav = mavlink.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        self.signing.install(self.mav)
        self._dests: list[Link] = list(self.fixed)
        self._dests_version = -1
        self._dests_checked_s = -1e18

    def local_ports(self) -> list[int]:
        """The bound local port of each --connect, in order."""
        return [s.getsockname()[1] for s in self.sockets]

    def destinations(self) -> list[Link]:
        """Fixed outputs plus live stream peers, deduplicated (cached; expiry re-checked every 0.5 s)."""
        now = self._now()
        if now - self._dests_checked_s >= DESTINATIONS_REFRESH_S:
            self._dests_checked_s = now
            self.peers.expire()
        if self._dests_version != self.peers.version:
            self._dests_version = self.peers.version
            out = list(self.fixed)
            out.extend(p for p in self.peers.active() if p not in out)
            self._dests = out
        return self._dests

    def send(self, msg, link: Link | None = None) -> None:
        """Send ``msg`` to one link (a reply) or, with ``link=None``, to every stream destination."""
        self._sink.dests = self.destinations() if link is None else [link]
        self.mav.send(msg)

    def broadcast(self, msg, also: Link | None = None) -> None:
        """Send ``msg`` to every stream destination and to ``also`` (the requester) if it is not one of them."""
        dests = self.destinations()
        self._sink.dests = dests if also is None or also in dests else [*dests, also]
        self.mav.send(msg)

    def wait(self, timeout_s: float) -> None:
        """Block until a socket is readable or ``timeout_s`` passes."""
        if timeout_s <= 0:
            return
        try:
            select.select(self.sockets, [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(timeout_s)

    def receive(self, max_packets: int = MAX_DATAGRAMS_PER_POLL) -> list[tuple[mavlink.MAVLink_message, Link]]:
        """Drain readable sockets; (message, reply link) for every valid message within the budgets: frames per
        second per source and shared by strangers, and PARSE_BUDGET_S of parsing per poll, lightest sources
        first."""
        out: list[tuple[mavlink.MAVLink_message, Link]] = []
        self.signing.keep_time()
        batch: dict[Link, list[bytes]] = {}
        for i, s in enumerate(self.sockets):
            for _ in range(max_packets):
                try:
                    data, addr = s.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break  # e.g. ICMP port unreachable reported on a udpout socket
                self.stats.datagrams += 1
                batch.setdefault((i, addr), []).append(data)
        t0 = time.thread_time()  # CPU time: the work done, not the time a busy machine kept the process waiting
        for link in sorted(batch, key=self._service_order(batch)):
            for k, data in enumerate(batch[link]):
                if k > 0 and time.thread_time() - t0 > self.parse_budget_s:
                    self.stats.dropped += 1
                    self.stats.over_time += 1
                    continue
                self._take(data, link, out)
        return out

    def _service_order(self, batch: dict[Link, list[bytes]]) -> Callable[[Link], tuple[int, int]]:
        """Sort key of a poll's sources: stream peers and fixed outputs first, the lightest of them first; then
        strangers in the order they arrived. Every source's first datagram of a poll is parsed whatever the time
        (a preempted process must not drop a ground station's command); the time budget falls on the rest."""

        def key(link: Link) -> tuple[int, int]:
            known = link in self.fixed or link in self.peers
            return (0, len(batch[link])) if known else (1, 0)

        return key

    def _take(self, data: bytes, link: Link, out: list[tuple[mavlink.MAVLink_message, Link]]) -> None:
        """Parse as many of the datagram's frames as its sender may have: its own frame rate and, for a stranger,
        the strangers' shared one (the rest of the datagram is dropped, counted)."""
        known = link in self.peers or link in self.fixed
        now = self._now()
        bucket = self.limiter.bucket(link, known)
        allowance = min(MAX_FRAMES_PER_DATAGRAM, int(bucket.level(now)))
        if not known:
            allowance = min(allowance, int(self.strangers.level(now)))
        frames, end = scan_frames(data, max(allowance, 0))
        if frames == 0:
            if allowance <= 0:
                self.stats.dropped += 1
                self.limiter.dropped += 1
                self.stats.frames_dropped += scan_frames(data, 1)[0]
            else:
                self.stats.bad += 1  # no MAVLink frame in it at all
            return
        bucket.take_up_to(frames, now)
        if not known:
            self.strangers.take_up_to(frames, now)
        if end < len(data):
            self.stats.truncated += 1
            self.stats.frames_dropped += scan_frames(data[end:], 1)[0]
        self._parse(data[:end], link, out)

    def _parse(self, data: bytes, link: Link, out: list[tuple[mavlink.MAVLink_message, Link]]) -> None:
        try:
            msgs = self._parser.parse_datagram(data)
        except Exception:  # noqa: BLE001 - a malformed packet must never stop the vehicle
            self.stats.bad += 1
            return
        for m in msgs:
            if m.get_type() in ("BAD_DATA", "UNKNOWN") or m.get_msgId() < 0:
                self.stats.bad += 1
                continue
            self.stats.messages += 1
            if is_gcs_heartbeat(m) and link not in self.fixed:  # a fixed output is always served, it takes no slot
                self.peers.heartbeat(link)
            out.append((m, link))

    def close(self) -> None:
        """Close every socket."""
        for s in self.sockets:
            try:
                s.close()
            except OSError:
                pass
