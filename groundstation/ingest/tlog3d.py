"""3-D flight logs from MAVLink telemetry logs (``.tlog``), as ArduPilot vehicles stream them to a ground station.

Messages read (from the vehicle's system id only, the first that sends an autopilot HEARTBEAT):

* ``GLOBAL_POSITION_INT``: latitude, longitude, altitude above mean sea level, height above home, ground
  velocity (preferred: it carries the global position); ``lat = lon = 0`` is ArduPilot's "no position yet"
  (before a GPS fix) and is dropped;
* ``LOCAL_POSITION_NED`` when there is no global position (indoor flight, motion capture);
* ``ATTITUDE``: roll, pitch, yaw;
* ``HEARTBEAT``: the armed flag of ``base_mode`` (``MAV_MODE_FLAG_SAFETY_ARMED``), to split flights;
* ``HOME_POSITION``: the home (global, and local when the log's positions are local).

Times are the vehicle's ``time_boot_ms`` (not the ground station's receive stamps, which jitter with the link);
messages without one (HEARTBEAT, HOME_POSITION) take the latest boot time before them. :func:`samples_from_message`
is the whole MAVLink-to-sample mapping, pure and small, so it can move into a shared telemetry decoder.

The file is indexed by pymavlink's ``mavmmaplog`` (record offsets per message id, found without decoding) and
only the records above are decoded, each with pymavlink's CRC-checked decoder. A packet identical to one of the
64 records before it (sequence number included) is the same message received over a second link and is skipped
before decoding; records that fail to decode are counted and skipped.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.ingest.demonstration import DemoFormatError
from groundstation.ingest.logstreams import GLOBAL, LOCAL, HomeFix, LogStreams, Stream, boot_numbers
from groundstation.mavlink.link import is_vehicle_heartbeat
from vehicle_sim.model.geodesy import Home

WANTED = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "HEARTBEAT", "HOME_POSITION")


@dataclass(frozen=True)
class TelemetrySample:
    """One sample taken from a MAVLink message.

    ``kind`` is ``"global"`` (lat_deg, lon_deg, alt_amsl_m, alt_above_home_m), ``"local"`` (north_m, east_m,
    up_m, NaN), ``"velocity_global"`` / ``"velocity_local"`` (north, east, up m/s), ``"attitude"`` (roll, pitch,
    yaw rad), ``"armed"`` (1.0 or 0.0), ``"home"`` (lat_deg, lon_deg, alt_amsl_m, north_m, east_m, up_m local)
    or ``"no_fix"`` (a position message without a position).
    """

    kind: str
    t_s: float
    values: tuple[float, ...]


def samples_from_message(msg: Any, mavlink: Any, latest_boot_s: float | None) -> tuple[TelemetrySample, ...]:
    """The 3-D samples in one decoded MAVLink message (``mavlink``: the pymavlink dialect module, for enums)."""
    kind = msg.get_type()
    if kind == "GLOBAL_POSITION_INT":
        t = msg.time_boot_ms / 1000.0
        if msg.lat == 0 and msg.lon == 0:
            return (TelemetrySample("no_fix", t, ()),)
        return (
            TelemetrySample("global", t, (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt / 1000.0, msg.relative_alt / 1000.0)),
            TelemetrySample("velocity_global", t, (msg.vx / 100.0, msg.vy / 100.0, -msg.vz / 100.0)),
        )
    if kind == "LOCAL_POSITION_NED":
        t = msg.time_boot_ms / 1000.0
        return (
            TelemetrySample("local", t, (float(msg.x), float(msg.y), -float(msg.z), math.nan)),
            TelemetrySample("velocity_local", t, (float(msg.vx), float(msg.vy), -float(msg.vz))),
        )
    if kind == "ATTITUDE":
        return (TelemetrySample("attitude", msg.time_boot_ms / 1000.0, (msg.roll, msg.pitch, msg.yaw)),)
    if latest_boot_s is None:
        return ()
    if kind == "HEARTBEAT":
        armed = 1.0 if msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else 0.0
        return (TelemetrySample("armed", latest_boot_s, (armed,)),)
    if kind == "HOME_POSITION" and not (msg.latitude == 0 and msg.longitude == 0):
        values = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude / 1000.0, msg.x, msg.y, -msg.z)
        return (TelemetrySample("home", latest_boot_s, tuple(float(v) for v in values)),)
    return ()


def _mavlink():
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    return mavutil


def _records(path: Path) -> tuple[list[tuple[int, int]], Any]:
    """File offsets of the wanted records in file order, and the mapped log (pymavlink's index)."""
    mavutil = _mavlink()
    log = mavutil.mavmmaplog(str(path))
    ids = [getattr(mavutil.mavlink, f"MAVLINK_MSG_ID_{name}") for name in WANTED]
    offsets = getattr(log, "offsets", {})
    merged = sorted((ofs, mid) for mid in ids for ofs in offsets.get(mid, ()))
    return merged, log


def _decode(path: Path) -> tuple[list[TelemetrySample], list[str]]:
    """The vehicle's samples in file order, plus notes on what was skipped."""
    mavutil = _mavlink()
    merged, log = _records(path)
    parser = mavutil.mavlink.MAVLink(None)
    data = log.data_map
    samples: list[TelemetrySample] = []
    vehicle: int | None = None
    latest: float | None = None
    corrupt = foreign = repeated = 0
    recent: dict[bytes, int] = {}  # packets of the last records, to skip one received twice (two links)
    try:
        for k, (ofs, _) in enumerate(merged):
            header = ofs + 8
            length = data[header + 1] + (12 if data[header] == 0xFD else 8)
            if data[header] == 0xFD and data[header + 2] & 0x01:
                length += 13  # signed MAVLink 2 packet
            packet = data[header : header + length]
            if recent.get(packet, -1_000) > k - 64:
                repeated += 1
                continue
            recent[packet] = k
            if len(recent) > 4096:
                recent = {p: j for p, j in recent.items() if j > k - 64}
            try:
                msg = parser.decode(bytearray(packet))
            except Exception:  # noqa: BLE001 - pymavlink raises bare MAVError/struct errors on bad records
                corrupt += 1
                continue
            if vehicle is None and is_vehicle_heartbeat(msg):
                vehicle = msg.get_srcSystem()
            if vehicle is not None and msg.get_srcSystem() != vehicle:
                foreign += 1
                continue
            samples.extend(samples_from_message(msg, mavutil.mavlink, latest))
            if hasattr(msg, "time_boot_ms"):
                latest = msg.time_boot_ms / 1000.0
    finally:
        log.close()
    notes = []
    if repeated:
        notes.append(f"{repeated} record(s) received twice (the same packet over two links) skipped")
    if corrupt:
        notes.append(f"{corrupt} corrupt record(s) skipped")
    if foreign:
        notes.append(f"{foreign} message(s) from other systems ignored")
    no_fix = sum(1 for s in samples if s.kind == "no_fix")
    if no_fix:
        notes.append(f"{no_fix} position message(s) before a GPS fix (latitude = longitude = 0) dropped")
    return samples, notes


def _streams(samples: list[TelemetrySample], kinds: tuple[str, ...]) -> dict[str, Stream]:
    """One :class:`Stream` per kind; boots numbered over all samples in file order, so a reboot numbers all
    streams alike."""
    boots = boot_numbers(np.array([s.t_s for s in samples]))
    out: dict[str, Stream] = {}
    for kind in kinds:
        pick = [i for i, s in enumerate(samples) if s.kind == kind]
        width = len(samples[pick[0]].values) if pick else 1
        out[kind] = Stream(
            t_s=np.array([samples[i].t_s for i in pick]),
            values=np.array([samples[i].values for i in pick], dtype=np.float64).reshape(-1, width),
            boot=boots[pick] if pick else np.empty(0, dtype=np.int64),
        )
    return out


def read_tlog3d(path: str | Path) -> LogStreams:
    """Read the 3-D streams of a telemetry log; :class:`DemoFormatError` when it has no usable poses."""
    path = Path(path)
    if not path.is_file():
        raise DemoFormatError(path, None, "no such file")
    if path.stat().st_size == 0:
        raise DemoFormatError(path, None, "file is empty")
    samples, notes = _decode(path)
    kinds_seen = {s.kind for s in samples}
    frame, vel_kind = (GLOBAL, "velocity_global") if "global" in kinds_seen else (LOCAL, "velocity_local")
    if frame not in kinds_seen:
        raise DemoFormatError(path, None, "no GLOBAL_POSITION_INT or LOCAL_POSITION_NED with a position in this log"
                              + (" (only positions before a GPS fix)" if "no_fix" in kinds_seen else ""))
    if "attitude" not in kinds_seen:
        raise DemoFormatError(path, None, "no ATTITUDE messages: the heading is unknown")
    streams = _streams(samples, (frame, vel_kind, "attitude", "armed", "home"))
    homes = tuple(
        HomeFix(t_s=float(t), boot=int(b), home=Home(*v[:3]), local_neu_m=(v[3], v[4], v[5]))
        for t, v, b in zip(streams["home"].t_s, streams["home"].values, streams["home"].boot, strict=True)
    )
    armed = streams["armed"]
    return LogStreams(
        source=str(path),
        position_frame=frame,
        position=streams[frame],
        attitude=streams["attitude"],
        velocity=streams[vel_kind] if streams[vel_kind].n else None,
        armed=armed if armed.n else None,
        homes=homes,
        notes=tuple(notes),
    )
