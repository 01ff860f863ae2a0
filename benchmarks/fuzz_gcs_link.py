"""Fuzz the ground station's link: hostile MAVLink 2 traffic at its socket while it uploads missions to a real SITL.

While the ground station (groundstation.mavlink.link + mission_client) uploads a mission of ``--items`` items to
the bundled SITL and verifies it by download, again and again, this script sends ``--packets`` datagrams at the
ground station's UDP socket from ``--sources`` other sockets on loopback:

* ``random``: a message of every ardupilotmega id in turn, fields random within their types with NaN, +-inf,
  +-3.4e38, 0 and integer extremes mixed in, from random system and component ids;
* ``spoof``: the same, but claiming the vehicle's own ids (1, 1) - a hostile MISSION_ACK, COMMAND_ACK,
  HEARTBEAT... from another address;
* ``mutated``: a valid packet with random bytes flipped; ``truncated``: cut short; ``bad_crc``: checksum broken;
  ``garbage``: random bytes; ``mavlink1``: valid MAVLink 1 frames; ``concatenated``: several frames in one
  datagram, the last one truncated.

Reported (one JSON object): packets sent by kind, exceptions escaping (the link receiver's caught exceptions plus
anything an upload raised other than a clean transfer error; target 0), uploads and how many were verified
(target: all), the link's counters (bad frames, spoofed packets dropped).

Usage: ``python benchmarks/fuzz_gcs_link.py [--packets 20000] [--items 50] [--sources 200] [--rate 4000]
[--seed 0]``.
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import struct
import threading
import time
from collections import Counter

import numpy as np

from groundstation.flight.sitl import BundledSitl
from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mavlink.link import Link, LinkError
from groundstation.mission.items import MissionOptions, subgoals_to_mission
from groundstation.wire.dialect import mavlink

FLOATS = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 0.0, 1e-45)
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
KINDS = ("random", "spoof", "mutated", "truncated", "bad_crc", "garbage", "mavlink1", "concatenated")


def _value(rng: np.random.Generator, ftype: str) -> object:
    if ftype in ("float", "double"):
        return float(FLOATS[rng.integers(len(FLOATS))]) if rng.random() < 0.5 else float(rng.normal(0, 1e6))
    if ftype == "char":
        return bytes(rng.integers(0, 256, 1, dtype=np.uint8))
    lo, hi = INT_RANGES[ftype]
    pick = rng.integers(4)
    return lo if pick == 0 else hi if pick == 1 else int(rng.integers(0, min(hi, 2**62) + 1))


def random_message(rng: np.random.Generator, msg_id: int) -> object:
    """A message of this id with random field values (arrays filled, strings random)."""
    cls = mavlink.mavlink_map[msg_id]
    values = []
    for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths, strict=True):
        if ftype == "char":
            values.append(bytes(rng.integers(0, 256, max(length, 1), dtype=np.uint8)))
        elif length:
            values.append([_value(rng, ftype) for _ in range(length)])
        else:
            values.append(_value(rng, ftype))
        del name
    return cls(*values)


class Generator:
    """Hostile datagrams, each of one of KINDS, from a seeded generator."""

    def __init__(self, seed: int, vehicle: tuple[int, int]) -> None:
        self.rng = np.random.default_rng(seed)
        self.vehicle = vehicle
        self.ids = sorted(mavlink.mavlink_map)
        self._next_id = 0

    def _packed(self, src: tuple[int, int], mavlink1: bool = False) -> bytes:
        while True:
            msg_id = self.ids[self._next_id % len(self.ids)]
            self._next_id += 1
            packer = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
            packer.seq = int(self.rng.integers(256))
            try:
                return bytes(random_message(self.rng, msg_id).pack(packer, force_mavlink1=mavlink1))
            except Exception:  # noqa: BLE001 - a field combination pymavlink cannot pack (e.g. MAVLink 1 ids)
                continue

    def _src(self) -> tuple[int, int]:
        return int(self.rng.integers(256)), int(self.rng.integers(256))

    def packet(self) -> tuple[str, bytes]:
        """(kind, datagram)."""
        rng = self.rng
        kind = KINDS[rng.integers(len(KINDS))]
        if kind == "random":
            return kind, self._packed(self._src())
        if kind == "spoof":
            return kind, self._packed(self.vehicle)
        if kind == "mavlink1":
            return kind, self._packed(self._src(), mavlink1=True)
        if kind == "garbage":
            return kind, bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
        base = bytearray(self._packed(self.vehicle if rng.random() < 0.5 else self._src()))
        if kind == "mutated":
            for _ in range(int(rng.integers(1, 4))):
                base[int(rng.integers(len(base)))] = int(rng.integers(256))
            return kind, bytes(base)
        if kind == "truncated":
            return kind, bytes(base[: int(rng.integers(1, len(base)))])
        if kind == "bad_crc":
            return kind, bytes(base[:-2] + struct.pack("<H", (struct.unpack("<H", base[-2:])[0] + 1) & 0xFFFF))
        frames = [self._packed(self._src()) for _ in range(int(rng.integers(1, 4)))]
        return kind, b"".join(frames) + bytes(base[: max(1, len(base) // 2)])


def flood(
    target: tuple[str, int],
    generator: Generator,
    packets: int,
    sources: int,
    rate_hz: float,
    counts: Counter[str],
    stop: threading.Event,
) -> None:
    """Send ``packets`` datagrams at ``target`` from ``sources`` sockets, about ``rate_hz`` per second."""
    socks = []
    try:
        for _ in range(sources):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        t0 = time.monotonic()
        for n in range(packets):
            if stop.is_set():
                return
            kind, data = generator.packet()
            try:
                socks[n % sources].sendto(data, target)
                counts[kind] += 1
            except OSError:
                counts["send_failed"] += 1
            ahead_s = (n + 1) / rate_hz - (time.monotonic() - t0)
            if ahead_s > 0:
                time.sleep(ahead_s)
    finally:
        for s in socks:
            s.close()


def run(packets: int, items: int, sources: int, rate_hz: float, seed: int) -> dict:
    """One campaign; returns the JSON object."""
    goals = [Subgoal(-2.0 + 4.0 * i / max(items, 1), 1.0 + 0.5 * (i % 3), 0.0, 0.02) for i in range(items)]
    mission = subgoals_to_mission(goals, list(range(items)), options=MissionOptions())
    counts: Counter[str] = Counter()
    stop = threading.Event()
    uploads = verified = unexpected = 0
    errors: list[str] = []
    with BundledSitl(speedup=1, seed=seed) as sitl, Link.connect(sitl.url, timeout_s=30) as link:
        target = link._conn.port.getsockname()
        vehicle = (link.target_system, link.target_component)
        flooder = threading.Thread(
            target=flood, args=(target, Generator(seed, vehicle), packets, sources, rate_hz, counts, stop), daemon=True
        )
        t0 = time.monotonic()
        flooder.start()
        while flooder.is_alive() or uploads == 0:
            uploads += 1
            try:
                verified += mc.upload(link, mission, verify=True).verified
            except LinkError as exc:  # a clean, one-line transfer failure: counted as not verified
                errors.append(str(exc))
            except Exception as exc:  # noqa: BLE001 - anything else escaped the link: the figure this measures
                unexpected += 1
                errors.append(f"{type(exc).__name__}: {exc}")
        stop.set()
        flooder.join()
        duration = time.monotonic() - t0
        stats = {
            "rx_packets": link.rx_packets,
            "rx_from_vehicle": link.rx_from_vehicle,
            "rx_bad": link.rx_bad,
            "rx_spoofed": link.rx_spoofed,
            "rx_errors": link.rx_errors,
            "last_rx_error": link.last_rx_error,
        }
    return {
        "benchmark": "fuzz_gcs_link",
        "seed": seed,
        "packets": sum(v for k, v in counts.items() if k != "send_failed"),
        "by_kind": dict(sorted(counts.items())),
        "sources": sources,
        "duration_s": duration,
        "exceptions_escaping": stats["rx_errors"] + unexpected,
        "uploads": uploads,
        "uploads_verified": verified,
        "upload_verified": uploads > 0 and verified == uploads,
        "mission_items": len(mission),
        "errors": errors[:5],
        "link": stats,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--packets", type=int, default=20000)
    parser.add_argument("--items", type=int, default=50)
    parser.add_argument("--sources", type=int, default=200)
    parser.add_argument("--rate", type=float, default=4000.0, help="datagrams per second")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(json.dumps(run(args.packets, args.items, args.sources, args.rate, args.seed), indent=1))


if __name__ == "__main__":
    main()
