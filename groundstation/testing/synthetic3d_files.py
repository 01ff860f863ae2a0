"""Real log files of synthetic flights (:mod:`groundstation.testing.synthetic3d`): a MAVLink 2 telemetry log, an
ArduPilot DataFlash log and a 3-D CSV, so that the readers are tested on files, not on mocks.

* ``.tlog``: what a ground station records from an ArduCopter at 10 Hz: GLOBAL_POSITION_INT, LOCAL_POSITION_NED
  (relative to an EKF origin a little off home), ATTITUDE, plus HEARTBEAT (armed flag, AUTO/LOITER custom mode),
  SYS_STATUS, GPS_RAW_INT, VFR_HUD, EXTENDED_SYS_STATE at their usual rates, HOME_POSITION every 5 s once
  armed, and the ground station's own heartbeat; pymavlink-encoded, each record behind its 8-byte timestamp.
  With ``mission=`` the log also holds the mission's transfer and the vehicle's progress reports
  (:mod:`groundstation.testing.tlog_mission`).
* ``.bin`` / text ``.log``: :func:`~groundstation.testing.dataflash_writer.write_dataflash` (re-exported here), in the
  layouts of ArduCopter 3.2, 3.5 or 4.5.

:class:`LogFaults` adds the pathologies of real logs: positions of zero before a GPS fix, reboots (the boot clock
starts again), every message arriving over two links, telemetry gaps, and a ground station's slow radio link
(position and attitude at 1-2 Hz, jittered, some lost).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.testing.dataflash_writer import ORIGIN_OFFSET_M, DataFlashWriter, write_dataflash
from groundstation.testing.log_faults import LogFaults, boot_times, kept_rows
from groundstation.testing.synthetic3d import LogRows
from groundstation.wire.tlog import tlog_record
from vehicle_sim.protocol.geodesy import global_from_offsets

__all__ = ["DataFlashWriter", "LogFaults", "boot_times", "kept_rows", "write_csv3d", "write_dataflash", "write_tlog"]

EPOCH_S = 1_760_000_000.0
"""Wall-clock time (Unix seconds) of the synthetic logs' power-up."""


def _global(rows: LogRows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lat, lon = global_from_offsets(rows.pose[:, 0], rows.pose[:, 1], rows.home)
    return lat, lon, rows.home.alt_m + rows.pose[:, 2]


def streamed_rows(rows: LogRows, faults: LogFaults) -> np.ndarray:
    """(M,) the rows whose position and attitude a telemetry log holds: every row, or at ``telemetry_hz`` with the
    schedule's jitter (each message sent at the nominal time plus a uniform jitter, landing on the nearest row) and
    ``telemetry_drop`` of them lost (a radio link), seeded by ``telemetry_seed``."""
    keep = kept_rows(rows, faults)
    if faults.telemetry_hz <= 0:
        return keep
    rng = np.random.default_rng(faults.telemetry_seed)
    dt = float(np.median(np.diff(rows.t_s)))
    nominal = np.arange(rows.t_s[0], rows.t_s[-1], 1.0 / faults.telemetry_hz)
    sent = nominal + rng.uniform(-faults.telemetry_jitter_s, faults.telemetry_jitter_s, nominal.shape[0])
    index = np.clip(np.round((sent - rows.t_s[0]) / dt).astype(np.int64), 0, rows.t_s.shape[0] - 1)
    index = index[rng.random(index.shape[0]) >= faults.telemetry_drop]
    chosen = np.zeros(rows.t_s.shape[0], dtype=bool)
    chosen[index] = True
    return chosen & keep


def _position_messages(rows: LogRows, i: int, tb: int, fix: bool, geo, mav) -> Iterator[object]:
    """GLOBAL_POSITION_INT, LOCAL_POSITION_NED (about the EKF origin) and ATTITUDE of one row."""
    lat, lon, alt = geo
    n, e, u, yaw = rows.pose[i]
    vn, ve, vu = rows.vel[i]
    if fix:
        yield mav.MAVLink_global_position_int_message(
            tb,
            round(lat[i] * 1e7),
            round(lon[i] * 1e7),
            round(alt[i] * 1000),
            round(u * 1000),
            round(vn * 100),
            round(ve * 100),
            round(-vu * 100),
            round(math.degrees(yaw) % 360 * 100),
        )
        o = ORIGIN_OFFSET_M
        yield mav.MAVLink_local_position_ned_message(tb, n - o[0], e - o[1], -(u - o[2]), vn, ve, -vu)
    else:
        yield mav.MAVLink_global_position_int_message(tb, 0, 0, 0, 0, 0, 0, 0, 65535)
    yield mav.MAVLink_attitude_message(tb, rows.roll_pitch[i, 0], rows.roll_pitch[i, 1], yaw, 0.0, 0.0, 0.0)


def _heartbeats(rows: LogRows, i: int, mav) -> Iterator[tuple[object, int]]:
    """Once a second: both heartbeats, SYS_STATUS, EXTENDED_SYS_STATE; ``(message, source system)``."""
    armed = bool(rows.armed[i])
    flying = armed and rows.pose[i, 2] > 0.5
    if i % 10 == 0:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        mode = mav.COPTER_MODE_AUTO if armed else mav.COPTER_MODE_LOITER
        state = mav.MAV_STATE_ACTIVE if armed else mav.MAV_STATE_STANDBY
        yield (
            mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, state, 3
            ),
            1,
        )
        yield mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), 255
        yield mav.MAVLink_sys_status_message(0, 0, 0, 250, 15800, 900, 80, 0, 0, 0, 0, 0, 0), 1
        landed = mav.MAV_LANDED_STATE_IN_AIR if flying else mav.MAV_LANDED_STATE_ON_GROUND
        yield mav.MAVLink_extended_sys_state_message(0, landed), 1


def _gps_and_hud(rows: LogRows, i: int, tb: int, fix: bool, geo, mav) -> Iterator[object]:
    """GPS_RAW_INT (5 Hz) and VFR_HUD (2 Hz)."""
    lat, lon, alt = geo
    u, yaw = rows.pose[i, 2], rows.pose[i, 3]
    vn, ve, vu = rows.vel[i]
    flying = bool(rows.armed[i]) and u > 0.5
    if i % 2 == 0:
        fix_type = mav.GPS_FIX_TYPE_3D_FIX if fix else mav.GPS_FIX_TYPE_NO_FIX
        lat_e7, lon_e7 = (round(lat[i] * 1e7), round(lon[i] * 1e7)) if fix else (0, 0)
        speed = round(math.hypot(vn, ve) * 100)
        yield mav.MAVLink_gps_raw_int_message(
            tb * 1000, fix_type, lat_e7, lon_e7, round(alt[i] * 1000), 90, 120, speed, 0, 14
        )
    if i % 5 == 0:
        hud = (0.0, math.hypot(vn, ve), round(math.degrees(yaw) % 360), 45 if flying else 0, u, vu)
        yield mav.MAVLink_vfr_hud_message(*hud)


def _home_message(rows: LogRows, tb: int, mav) -> object:
    h = rows.home
    o = ORIGIN_OFFSET_M
    e7 = (round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000))
    return mav.MAVLink_home_position_message(*e7, -o[0], -o[1], o[2], [1, 0, 0, 0], 0, 0, 0, tb * 1000)


def _tlog_messages(
    rows: LogRows, faults: LogFaults, mav, mission: str | None, float_items: bool
) -> Iterator[tuple[float, Any, int]]:
    """``(t_since_power_up_s, message, source system)`` in sending order."""
    from groundstation.testing.tlog_mission import MissionTraffic

    boot_t = boot_times(rows, faults)
    geo = _global(rows)
    streamed = streamed_rows(rows, faults)
    traffic = MissionTraffic(rows, mission, float_items, mav) if mission is not None else None
    home_sent = False
    for i in np.flatnonzero(kept_rows(rows, faults)):
        t, tb = float(rows.t_s[i]), int(round(boot_t[i] * 1000))
        fix = t >= faults.no_fix_s
        for msg, system in _heartbeats(rows, int(i), mav):
            yield t, msg, system
        if streamed[i]:
            for msg in _position_messages(rows, int(i), tb, fix, geo, mav):
                yield t, msg, 1
        for msg in _gps_and_hud(rows, int(i), tb, fix, geo, mav):
            yield t, msg, 1
        if traffic is not None:
            for msg, system in traffic.at_row(int(i)):
                yield t, msg, system
        home_sent |= bool(rows.armed[i])
        if home_sent and fix and i % 50 == 0 and not faults.no_home:
            yield t, _home_message(rows, tb, mav), 1


def write_tlog(
    rows: LogRows,
    path: str | Path,
    faults: LogFaults = LogFaults(),
    mission: str | None = None,
    float_items: bool = False,
) -> Path:
    """Write the rows as a MAVLink 2 telemetry log (see the module docstring); returns the path.

    ``mission``: ``"upload"`` (the ground station sends the plan's mission before the first flight, as Mission
    Planner and QGroundControl do), ``"download"`` (it reads the vehicle's), or None (no mission traffic); with it
    the vehicle reports MISSION_CURRENT, MISSION_ITEM_REACHED and ``Reached command #N``. ``float_items``: the items
    as legacy MISSION_ITEM (float degrees) instead of MISSION_ITEM_INT."""
    from groundstation.wire.dialect import mavlink as mav

    senders = {
        1: mav.MAVLink(None, srcSystem=1, srcComponent=1),
        255: mav.MAVLink(None, srcSystem=255, srcComponent=190),
    }
    path = Path(path)
    with open(path, "wb") as out:
        for t, msg, system in _tlog_messages(rows, faults, mav, mission, float_items):
            link = senders[system]
            packet = msg.pack(link)
            link.seq = (link.seq + 1) % 256
            out.write(tlog_record(packet, EPOCH_S + t))
            if faults.duplicate_link:
                out.write(tlog_record(packet, EPOCH_S + t + 0.05))
    return path


def write_csv3d(rows: LogRows, path: str | Path, flight: int = 1) -> Path:
    """One flight's rows (armed and above 1 m) as a 3-D CSV ``t,x,y,z,yaw,roll,pitch``; returns the path."""
    sel = (rows.flight == flight) & rows.armed & (rows.pose[:, 2] > 1.0)
    lines = ["t,x,y,z,yaw,roll,pitch"]
    for i in np.flatnonzero(sel):
        n, e, u, yaw = rows.pose[i]
        r, p = rows.roll_pitch[i]
        lines.append(f"{rows.t_s[i]:.2f},{n:.3f},{e:.3f},{u:.3f},{yaw:.4f},{r:.4f},{p:.4f}")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path
