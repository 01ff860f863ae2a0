"""Who the vehicle streams to, and how much it reads from each source: bounded tables with expiry.

* **Stream peers.** A source address becomes a stream peer (it receives the telemetry streams and the
  broadcasts: STATUSTEXT, MISSION_CURRENT, MISSION_ITEM_REACHED, PARAM_VALUE after a set) only by sending a
  ground-station HEARTBEAT (type MAV_TYPE_GCS, or autopilot MAV_AUTOPILOT_INVALID as MAVProxy and QGroundControl
  send), and stays one while it keeps heartbeating: ``timeout_s`` of wall time without one and it is dropped.
  At most ``max_peers`` are admitted; while the table is full a newcomer is not admitted (its requests are still
  answered) until a slot expires, so a flood of one-heartbeat sources can never push out a ground station that
  keeps heartbeating, and can take at most ``max_peers`` - 1 slots for ``timeout_s``.
* **Replies** (COMMAND_ACK, mission protocol, PARAM_VALUE lists, ...) go only to the address that asked, peer or
  not; nothing else is ever sent to a source that has not heartbeated.
* **Rate limiting.** :class:`RateLimiter` is a token bucket per source address, checked before a datagram is
  parsed, so a flood from one address costs one dictionary lookup per datagram and cannot slow the others; and
  all addresses that are not peers share one more bucket (``STRANGER_RATE_HZ``), so a flood from many addresses
  cannot either (parsing a MAVLink packet in Python costs ~0.1 ms: unbounded, a flood would stop the clock).
  Its table is bounded too: when it holds ``max_sources`` addresses, the idle ones (bucket full again) are
  forgotten, and if none is idle the newcomers share one overflow bucket, except the stream peers and fixed
  outputs, which always get their own (so a flood from many addresses cannot starve a ground station either).

A UDP source address can be spoofed: a forged GCS heartbeat can still make the vehicle stream to the forged
address (at most ``max_peers`` - 1 of them, for ``timeout_s`` per heartbeat). MAVLink 2 signing
(``--signing-key``) closes that: unsigned heartbeats are then rejected before they reach this table.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

DEFAULT_MAX_PEERS = 8
"""Stream peers served at once (``--max-peers``); ArduPilot has a handful of MAVLink channels too."""
PEER_TIMEOUT_S = 10.0
"""Wall seconds without a GCS heartbeat after which a peer stops receiving streams (ten missed 1 Hz beats)."""
DEFAULT_RATE_HZ = 1000.0
"""Sustained frames per second parsed from one source address (a 1000-item upload runs at about this rate)."""
DEFAULT_BURST = 2000.0
"""Frames one source may send at once before its rate applies."""
DEFAULT_MAX_SOURCES = 1024
"""Source addresses the rate limiter keeps a bucket for."""
STRANGER_RATE_HZ = 2000.0
"""Frames per second parsed, all together, from addresses that are neither stream peers nor fixed outputs: a
flood from many addresses costs at most this much parsing (about a fifth of a core), so the vehicle keeps real
time and its ground stations keep being served; beyond it, strangers' frames are dropped unparsed."""
SCAN_INTERVAL_S = 0.1
"""A full rate-limiter table is searched for idle sources at most this often (newcomers share a bucket meanwhile)."""

L = TypeVar("L", bound=Hashable)
"""A peer's link (the endpoint's ``(socket index, address)``)."""


def is_gcs_heartbeat(msg) -> bool:
    """A HEARTBEAT from a ground station (type GCS, or autopilot INVALID), the only thing that admits a peer."""
    return msg.get_type() == "HEARTBEAT" and (
        msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID
    )


class PeerTable(Generic[L]):
    """Stream peers admitted by a GCS heartbeat, at most ``max_peers``, each expiring ``timeout_s`` after its last."""

    def __init__(
        self,
        max_peers: int = DEFAULT_MAX_PEERS,
        timeout_s: float = PEER_TIMEOUT_S,
        now: Callable[[], float] = time.monotonic,
    ) -> None:
        if max_peers < 1:
            raise ValueError(f"--max-peers must be >= 1, got {max_peers}")
        self.max_peers = max_peers
        self.timeout_s = timeout_s
        self._now = now
        self._heard: dict[L, float] = {}  # link -> wall time of its last GCS heartbeat
        self.refused = 0
        """GCS heartbeats from newcomers not admitted because the table was full."""
        self.version = 0
        """Bumped whenever the set of peers changes (lets a sender cache its destination list)."""

    def __len__(self) -> int:
        return len(self._heard)

    def __contains__(self, link: L) -> bool:
        return link in self._heard

    def heartbeat(self, link: L) -> bool:
        """A GCS heartbeat from ``link``: refresh or admit it; False if the table is full of live peers."""
        now = self._now()
        if link in self._heard:
            self._heard[link] = now
            return True
        self.expire()
        if len(self._heard) >= self.max_peers:
            self.refused += 1
            return False
        self._heard[link] = now
        self.version += 1
        return True

    def expire(self) -> None:
        """Drop the peers whose last heartbeat is older than ``timeout_s``."""
        now = self._now()
        stale = [k for k, t in self._heard.items() if now - t > self.timeout_s]
        for k in stale:
            del self._heard[k]
        if stale:
            self.version += 1

    def active(self) -> list[L]:
        """The live peers (expired ones dropped first)."""
        self.expire()
        return list(self._heard)


@dataclass
class TokenBucket:
    """``rate_hz`` tokens a second up to ``burst``; :meth:`take` spends one if there is one."""

    rate_hz: float
    burst: float
    tokens: float = -1.0
    """Starts full (a negative value means "full")."""
    last_s: float | None = None

    def level(self, now_s: float) -> float:
        """Tokens available at ``now_s``."""
        if self.last_s is None or self.tokens < 0:
            return self.burst
        return min(self.burst, self.tokens + (now_s - self.last_s) * self.rate_hz)

    def take(self, now_s: float) -> bool:
        """Spend one token at ``now_s``; False if the bucket is empty."""
        return self.take_up_to(1, now_s) == 1

    def take_up_to(self, want: int, now_s: float) -> int:
        """Spend up to ``want`` whole tokens at ``now_s``; how many were spent."""
        self.tokens, self.last_s = self.level(now_s), now_s
        got = max(0, min(want, int(self.tokens)))
        self.tokens -= got
        return got


@dataclass
class RateLimiter:
    """Token bucket per source: ``rate_hz`` sustained, ``burst`` at once; at most ``max_sources`` buckets."""

    rate_hz: float = DEFAULT_RATE_HZ
    burst: float = DEFAULT_BURST
    max_sources: int = DEFAULT_MAX_SOURCES
    now: Callable[[], float] = time.monotonic
    dropped: int = 0
    """Datagrams refused so far."""
    _buckets: dict[Hashable, TokenBucket] = field(default_factory=dict)
    _overflow: TokenBucket | None = None
    _last_scan_s: float = -1e18

    def __len__(self) -> int:
        return len(self._buckets)

    def allow(self, source: Hashable, known: bool = False) -> bool:
        """Take one token from ``source``'s bucket; False (and counted) if it is empty. A ``known`` source (a
        stream peer or fixed output, at most max_peers of them) always gets its own bucket, never the overflow."""
        return self.grant(source, 1, known) == 1

    def bucket(self, source: Hashable, known: bool = False) -> TokenBucket:
        """``source``'s bucket (a new one, or the shared overflow when the table is full)."""
        bucket = self._buckets.get(source)
        if bucket is None:
            bucket = self._new_bucket(source, self.now(), known)
        return bucket

    def grant(self, source: Hashable, want: int, known: bool = False) -> int:
        """Take up to ``want`` tokens (frames) from ``source``'s bucket; how many it had (the rest counted as
        dropped)."""
        got = self.bucket(source, known).take_up_to(want, self.now())
        if got < want:
            self.dropped += want - got
        return got

    def _new_bucket(self, source: Hashable, now: float, known: bool) -> TokenBucket:
        if len(self._buckets) >= self.max_sources and now - self._last_scan_s >= SCAN_INTERVAL_S:
            self._last_scan_s = now
            self._forget_idle(now)
        if len(self._buckets) < self.max_sources or known:
            bucket = self._buckets[source] = TokenBucket(self.rate_hz, self.burst)
            return bucket
        if self._overflow is None:  # every slot busy: newcomers share one bucket until slots free up
            self._overflow = TokenBucket(self.rate_hz, self.burst)
        return self._overflow

    def _forget_idle(self, now: float) -> None:
        """Forget sources whose bucket has refilled (they have been quiet for burst / rate seconds)."""
        idle = [k for k, b in self._buckets.items() if b.level(now) >= self.burst]
        for k in idle:
            del self._buckets[k]
