"""UDP side of the vehicle: sockets, peers, one robust MAVLink parser per peer, fan-out sending.

``udpout:HOST:PORT`` sends to HOST:PORT from an ephemeral local socket (and
answers what comes back); ``udpin:HOST:PORT`` binds (PORT 0 = ephemeral) and
answers whoever talks to it. Every peer that sends a valid MAVLink packet is
learned and receives telemetry too, so several ground stations can be served
at once. Garbage, bad CRCs and unknown messages are dropped by the parser and
never reach the vehicle.
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

PEER_TIMEOUT_S = 30.0
"""A learned peer silent this long (wall time) stops receiving telemetry."""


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


class _Sink:
    """File-like target for the encoder: sends each packet to the chosen destinations."""

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.dests: list[tuple[socket.socket, tuple]] | None = None

    def write(self, buf: bytes) -> None:
        for sock, addr in self.endpoint.destinations() if self.dests is None else self.dests:
            try:
                sock.sendto(buf, addr)
            except OSError:
                pass  # nobody listening there (ICMP refused) or a transient error: UDP is lossy


class Endpoint:
    """All sockets of the vehicle and the peers learned on them."""

    def __init__(self, specs: list[LinkSpec], sysid: int = 1, compid: int = 1) -> None:
        self.specs = specs
        self.sockets: list[socket.socket] = []
        self.fixed: list[tuple[socket.socket, tuple]] = []
        for spec in specs:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)
            if spec.kind == "udpin":
                s.bind((spec.host, spec.port))
            else:
                addr = socket.getaddrinfo(spec.host, spec.port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
                s.bind(("127.0.0.1" if addr[0].startswith("127.") else "0.0.0.0", 0))
                self.fixed.append((s, addr))
            s.setblocking(False)
            self.sockets.append(s)
        self.peers: dict[tuple[int, tuple], float] = {}  # (socket index, addr) -> last heard (wall)
        self._parsers: dict[tuple[int, tuple], mavlink.MAVLink] = {}
        self._sink = _Sink(self)
        self.mav = mavlink.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        self.bad_packets = 0

    def local_ports(self) -> list[int]:
        """The bound local port of each --connect, in order."""
        return [s.getsockname()[1] for s in self.sockets]

    def destinations(self) -> list[tuple[socket.socket, tuple]]:
        """Fixed outputs plus learned peers (deduplicated)."""
        now = time.monotonic()
        out = list(self.fixed)
        stale = []
        for (i, addr), heard in self.peers.items():
            if now - heard > PEER_TIMEOUT_S:
                stale.append((i, addr))
                continue
            d = (self.sockets[i], addr)
            if d not in out:
                out.append(d)
        for k in stale:
            self.peers.pop(k, None)
        return out

    def send(self, msg, link: tuple[socket.socket, tuple] | None = None) -> None:
        """Send ``msg`` to one link (a reply) or, with ``link=None``, to every destination."""
        self._sink.dests = None if link is None else [link]
        try:
            self.mav.send(msg)
        finally:
            self._sink.dests = None

    def wait(self, timeout_s: float) -> None:
        """Block until a socket is readable or ``timeout_s`` passes."""
        if timeout_s <= 0:
            return
        try:
            select.select(self.sockets, [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(timeout_s)

    def receive(self, max_packets: int = 256) -> list[tuple[object, tuple[socket.socket, tuple]]]:
        """Drain readable sockets; (message, reply link) for every valid message."""
        out = []
        for i, s in enumerate(self.sockets):
            for _ in range(max_packets):
                try:
                    data, addr = s.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break  # e.g. ICMP port unreachable reported on a udpout socket
                key = (i, addr)
                parser = self._parsers.get(key)
                if parser is None:
                    parser = mavlink.MAVLink(None)
                    parser.robust_parsing = True
                    self._parsers[key] = parser
                try:
                    msgs = parser.parse_buffer(data) or []
                except Exception:  # noqa: BLE001 - a malformed packet must never stop the vehicle
                    self.bad_packets += 1
                    parser.buf = bytearray()
                    parser.buf_index = 0
                    continue
                for m in msgs:
                    if m.get_type() in ("BAD_DATA", "UNKNOWN") or m.get_msgId() < 0:
                        self.bad_packets += 1
                        continue
                    self.peers[key] = time.monotonic()
                    out.append((m, (s, addr)))
        return out

    def close(self) -> None:
        for s in self.sockets:
            try:
                s.close()
            except OSError:
                pass
