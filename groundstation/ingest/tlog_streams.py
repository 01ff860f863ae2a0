"""3-D flight logs from MAVLink telemetry logs (``.tlog``), as ArduPilot vehicles stream them to a ground station.

Messages read (from the vehicle's system id only, the first that sends an autopilot HEARTBEAT):

* ``GLOBAL_POSITION_INT``: latitude, longitude, altitude above mean sea level, height above home, ground
  velocity (preferred: it carries the global position); ``lat = lon = 0`` is ArduPilot's "no position yet"
  (before a GPS fix) and is dropped;
* ``LOCAL_POSITION_NED`` when there is no global position (indoor flight, motion capture);
* ``ATTITUDE``: roll, pitch, yaw;
* ``HEARTBEAT``: the armed flag of ``base_mode`` (``MAV_MODE_FLAG_SAFETY_ARMED``), to split flights;
* ``HOME_POSITION``: the home (global, and local when the log's positions are local);
* the mission (:mod:`~groundstation.ingest.log_mission`): ``MISSION_COUNT`` and ``MISSION_ITEM_INT`` or legacy
  ``MISSION_ITEM`` in either direction (an upload from any ground station to the vehicle, or a download from it;
  ``mission_type`` 0 only, guided "go to" items with ``current`` 2 or 3 left out), ``MISSION_CLEAR_ALL``, and the
  vehicle's ``MISSION_ITEM_REACHED`` and ``STATUSTEXT`` ``Reached command #N``.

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
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.ingest.log_mission import REACHED_TEXT, LoggedItem, MissionRecorder
from groundstation.ingest.logstreams import LogStreams, Sample, assemble_streams, boot_numbers, require_file
from groundstation.wire.dialect import mavlink, mavutil
from groundstation.wire.telemetry import is_vehicle_heartbeat
from vehicle_sim.protocol.geodesy import e7_to_deg
from vehicle_sim.protocol.mission_item import MISSION_TYPE_MISSION, MissionItem

WANTED = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "HEARTBEAT", "HOME_POSITION")
MISSION_MESSAGES = (
    "MISSION_COUNT",
    "MISSION_ITEM",
    "MISSION_ITEM_INT",
    "MISSION_CLEAR_ALL",
    "MISSION_ITEM_REACHED",
    "STATUSTEXT",
)
GUIDED_CURRENT = (2, 3)
"""MISSION_ITEM(_INT).current of a guided "go to" or "change altitude" outside a transfer (ArduPilot's)."""


def samples_from_message(msg: Any, latest_boot_s: float | None) -> tuple[Sample, ...]:
    """The 3-D samples (:class:`~groundstation.ingest.logstreams.Sample`) in one decoded MAVLink message.

    ``latest_boot_s`` is the vehicle's boot time of the last time-stamped message, for messages without a time of
    their own.
    """
    kind = msg.get_type()
    if kind == "GLOBAL_POSITION_INT":
        t = msg.time_boot_ms / 1000.0
        if msg.lat == 0 and msg.lon == 0:
            return (Sample("no_fix", t, ()),)
        return (
            Sample("global", t, (e7_to_deg(msg.lat), e7_to_deg(msg.lon), msg.alt / 1000.0, msg.relative_alt / 1000.0)),
            Sample("velocity_global", t, (msg.vx / 100.0, msg.vy / 100.0, -msg.vz / 100.0)),
        )
    if kind == "LOCAL_POSITION_NED":
        t = msg.time_boot_ms / 1000.0
        return (
            Sample("local", t, (float(msg.x), float(msg.y), -float(msg.z), math.nan)),
            Sample("velocity_local", t, (float(msg.vx), float(msg.vy), -float(msg.vz))),
        )
    if kind == "ATTITUDE":
        return (Sample("attitude", msg.time_boot_ms / 1000.0, (msg.roll, msg.pitch, msg.yaw)),)
    if latest_boot_s is None:
        return ()
    if kind == "HEARTBEAT":
        armed = 1.0 if msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else 0.0
        return (Sample("armed", latest_boot_s, (armed,)),)
    if kind == "HOME_POSITION" and not (msg.latitude == 0 and msg.longitude == 0):
        values = (e7_to_deg(msg.latitude), e7_to_deg(msg.longitude), msg.altitude / 1000.0, msg.x, msg.y, -msg.z)
        return (Sample("home", latest_boot_s, tuple(float(v) for v in values)),)
    return ()


def _records(log: Any, names: tuple[str, ...]) -> np.ndarray:
    """File offsets of the records of the named messages, in file order (from pymavlink's index)."""
    offsets = getattr(log, "offsets", {})
    ids = [getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in names]
    found = [np.asarray(offsets[i], dtype=np.int64) for i in ids if i in offsets]
    return np.sort(np.concatenate(found)) if found else np.empty(0, dtype=np.int64)


def mission_event(msg: Any, vehicle: int | None) -> tuple | None:
    """What a mission message means for the vehicle's mission: ``("count", n, source)``, ``("item", LoggedItem)``,
    ``("clear",)``, ``("reached", seq)`` or None (another system's, another mission type, a guided target)."""
    kind = msg.get_type()
    src = msg.get_srcSystem()
    from_vehicle = vehicle is None or src == vehicle
    to_vehicle = getattr(msg, "target_system", None) in (vehicle, 0) or vehicle is None
    if kind in ("MISSION_ITEM_REACHED", "STATUSTEXT"):
        if not from_vehicle:
            return None
        if kind == "MISSION_ITEM_REACHED":
            return ("reached", int(msg.seq))
        found = REACHED_TEXT.search(msg.text if isinstance(msg.text, str) else "")
        return ("reached", int(found.group(1))) if found else None
    if not (from_vehicle or to_vehicle) or (getattr(msg, "mission_type", 0) or 0) != MISSION_TYPE_MISSION:
        return None
    if kind == "MISSION_CLEAR_ALL":
        return ("clear",)
    if kind == "MISSION_COUNT":
        return ("count", int(msg.count), "download" if src == vehicle else "upload")
    if int(msg.current) in GUIDED_CURRENT:
        return None
    item = MissionItem.from_message(msg)
    located = item.has_location and item.has_position
    lat, lon = (item.lat_deg, item.lon_deg) if located else (None, None)
    return ("item", LoggedItem(item.seq, item.command, lat, lon, item.z, item.frame))


def replay_mission(events: list[tuple[int, tuple]], samples: list[Sample]) -> MissionRecorder:
    """The mission events (each after ``k`` samples) into a recorder, with the time and boot of the sample
    before each."""
    recorder = MissionRecorder()
    if not samples:
        return recorder
    times = np.array([s.t_s for s in samples])
    boots = boot_numbers(times)
    for k, event in events:
        j = max(k - 1, 0)
        t, boot = float(times[j]), int(boots[j])
        if event[0] == "count":
            recorder.count(event[1], event[2], t, boot)
        elif event[0] == "item":
            recorder.item(event[1], t, boot)
        elif event[0] == "clear":
            recorder.clear()
        else:
            recorder.reached(event[1], t, boot)
    return recorder


def _decode_records(log: Any, offsets: np.ndarray) -> tuple[list[Sample], tuple[int, ...], MissionRecorder]:
    """Decode the records at ``offsets``; the vehicle's samples, (corrupt, foreign, repeated) counts and its
    mission."""
    parser = mavlink.MAVLink(None)
    data = log.data_map
    samples: list[Sample] = []
    vehicle: int | None = None
    latest: float | None = None
    corrupt = foreign = repeated = 0
    recent: dict[bytes, int] = {}  # packets of the last records, to skip one received twice (two links)
    mission: list[tuple[int, tuple]] = []
    for k, ofs in enumerate(offsets.tolist()):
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
        if msg.get_type() in MISSION_MESSAGES:
            event = mission_event(msg, vehicle)
            if event is not None:
                mission.append((len(samples), event))
            continue
        if vehicle is not None and msg.get_srcSystem() != vehicle:
            foreign += 1
            continue
        samples.extend(samples_from_message(msg, latest))
        if hasattr(msg, "time_boot_ms"):
            latest = msg.time_boot_ms / 1000.0
    return samples, (corrupt, foreign, repeated), replay_mission(mission, samples)


def _decode(path: Path) -> tuple[list[Sample], list[str], MissionRecorder | None]:
    """The vehicle's samples in file order, plus notes on what was skipped.

    LOCAL_POSITION_NED is decoded only when GLOBAL_POSITION_INT gives no position (it is not used otherwise).
    """
    try:
        log = mavutil.mavmmaplog(str(path))
    except Exception as exc:  # noqa: BLE001 - pymavlink's indexer fails on some garbage (a record it cannot decode)
        return [], [f"the file could not be indexed as a telemetry log ({type(exc).__name__})"], None
    try:
        samples, counts, mission = _decode_records(log, _records(log, WANTED[:1] + WANTED[2:] + MISSION_MESSAGES))
        if not any(s.kind == "global" for s in samples):
            samples, counts, mission = _decode_records(log, _records(log, WANTED + MISSION_MESSAGES))
    finally:
        log.close()
    corrupt, foreign, repeated = counts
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
    return samples, notes, mission


def read_tlog_streams(path: str | Path) -> LogStreams:
    """Read the 3-D streams of a telemetry log; :class:`DemoFormatError` when it has no usable poses."""
    path = Path(path)
    require_file(path)
    samples, notes, mission = _decode(path)
    return assemble_streams(
        str(path),
        samples,
        notes,
        "GLOBAL_POSITION_INT or LOCAL_POSITION_NED",
        "ATTITUDE messages",
        "latitude = longitude = 0 throughout: never a GPS fix",
        mission=mission.finish() if mission is not None else None,
    )
