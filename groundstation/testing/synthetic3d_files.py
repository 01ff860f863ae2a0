"""Real log files of synthetic flights (:mod:`groundstation.testing.synthetic3d`): a MAVLink 2 telemetry log, an
ArduPilot DataFlash log and a 3-D CSV, so that the readers are tested on files, not on mocks.

* ``.tlog``: what a ground station records from an ArduCopter at 10 Hz: GLOBAL_POSITION_INT, LOCAL_POSITION_NED
  (relative to an EKF origin a little off home), ATTITUDE, plus HEARTBEAT (armed flag, AUTO/LOITER custom mode),
  SYS_STATUS, GPS_RAW_INT, VFR_HUD, EXTENDED_SYS_STATE at their usual rates, HOME_POSITION every 5 s once
  armed, and the ground station's own heartbeat; pymavlink-encoded, each record behind its 8-byte timestamp.
* ``.bin``: FMT, MSG, PARM, MODE, EV and ARM at arming and disarming, ORGN (EKF origin, then home at arming),
  GPS at 5 Hz, POS, ATT and XKF1 (two EKF cores) at 10 Hz, in ArduPilot 4.5's formats (a small writer,
  :class:`DataFlashWriter`).

:class:`LogFaults` adds the pathologies of real logs: positions of zero before a GPS fix, reboots (the boot clock
starts again), every message arriving over two links, telemetry gaps.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from groundstation.testing.synthetic3d import LogRows
from groundstation.wire.tlog import tlog_record
from vehicle_sim.protocol.geodesy import Home, global_from_offsets

EPOCH_S = 1_760_000_000.0
"""Wall-clock time (Unix seconds) of the synthetic logs' power-up."""
ORIGIN_OFFSET_M = (3.0, -2.0, 0.4)
"""Where the EKF origin (first GPS fix) lies from home (north, east, up): the two differ on real vehicles."""


@dataclass(frozen=True)
class LogFaults:
    """Pathologies to put into a written log."""

    no_fix_s: float = 0.0
    """The first seconds have no position (GLOBAL_POSITION_INT with latitude = longitude = 0)."""
    reboot_before: tuple[int, ...] = ()
    """Flights (1-based) before which the autopilot reboots: its boot clock starts again."""
    duplicate_link: bool = False
    """Every message is recorded a second time, 50 ms later, as if received over a second link."""
    gaps: tuple[tuple[float, float], ...] = ()
    """``(start_s, length_s)`` spans of lost telemetry (times since power-up)."""
    no_home: bool = False
    """The log states no home (no HOME_POSITION, no ORGN home): the reader must take the arming position."""


def boot_times(rows: LogRows, faults: LogFaults) -> np.ndarray:
    """Each row's time on the autopilot's boot clock: time since power-up, restarted (at 2.5 s) by reboots."""
    t = rows.t_s.copy()
    boot_t = t.copy()
    for f in sorted(faults.reboot_before):
        first = np.flatnonzero(rows.flight == f)
        if first.size == 0:
            continue
        at = t[first[0]] - 12.0  # rebooted on the ground, 12 s before arming
        after = t >= at
        boot_t[after] = t[after] - at + 2.5
    return boot_t


def _kept(rows: LogRows, faults: LogFaults) -> np.ndarray:
    keep = np.ones(rows.t_s.shape[0], dtype=bool)
    for start, length in faults.gaps:
        keep &= ~((rows.t_s >= start) & (rows.t_s < start + length))
    return keep


def _global(rows: LogRows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lat, lon = global_from_offsets(rows.pose[:, 0], rows.pose[:, 1], rows.home)
    return lat, lon, rows.home.alt_m + rows.pose[:, 2]


def _tlog_messages(rows: LogRows, faults: LogFaults, mav) -> Iterator[tuple[float, object, int]]:
    """``(t_since_power_up_s, message, source system)`` in sending order."""
    boot_t = boot_times(rows, faults)
    lat, lon, alt = _global(rows)
    origin = np.array(ORIGIN_OFFSET_M)
    home_sent = False
    for i in np.flatnonzero(_kept(rows, faults)):
        t, tb = float(rows.t_s[i]), int(round(boot_t[i] * 1000))
        n, e, u, yaw = rows.pose[i]
        vn, ve, vu = rows.vel[i]
        fix = t >= faults.no_fix_s
        armed = bool(rows.armed[i])
        flying = armed and u > 0.5
        if i % 10 == 0:
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            mode = mav.COPTER_MODE_AUTO if armed else mav.COPTER_MODE_LOITER
            yield (
                t,
                mav.MAVLink_heartbeat_message(
                    mav.MAV_TYPE_QUADROTOR,
                    mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    base,
                    mode,
                    mav.MAV_STATE_ACTIVE if armed else mav.MAV_STATE_STANDBY,
                    3,
                ),
                1,
            )
            yield t, mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), 255
            yield t, mav.MAVLink_sys_status_message(0, 0, 0, 250, 15800, 900, 80, 0, 0, 0, 0, 0, 0), 1
            landed = mav.MAV_LANDED_STATE_IN_AIR if flying else mav.MAV_LANDED_STATE_ON_GROUND
            yield t, mav.MAVLink_extended_sys_state_message(0, landed), 1
        if fix:
            yield (
                t,
                mav.MAVLink_global_position_int_message(
                    tb,
                    round(lat[i] * 1e7),
                    round(lon[i] * 1e7),
                    round(alt[i] * 1000),
                    round(u * 1000),
                    round(vn * 100),
                    round(ve * 100),
                    round(-vu * 100),
                    round(math.degrees(yaw) % 360 * 100),
                ),
                1,
            )
            x, y, z = n - origin[0], e - origin[1], -(u - origin[2])
            yield t, mav.MAVLink_local_position_ned_message(tb, x, y, z, vn, ve, -vu), 1
        else:
            yield t, mav.MAVLink_global_position_int_message(tb, 0, 0, 0, 0, 0, 0, 0, 65535), 1
        yield t, mav.MAVLink_attitude_message(tb, rows.roll_pitch[i, 0], rows.roll_pitch[i, 1], yaw, 0.0, 0.0, 0.0), 1
        if i % 2 == 0:
            fix_type = mav.GPS_FIX_TYPE_3D_FIX if fix else mav.GPS_FIX_TYPE_NO_FIX
            yield (
                t,
                mav.MAVLink_gps_raw_int_message(
                    tb * 1000,
                    fix_type,
                    round(lat[i] * 1e7) if fix else 0,
                    round(lon[i] * 1e7) if fix else 0,
                    round(alt[i] * 1000),
                    90,
                    120,
                    round(math.hypot(vn, ve) * 100),
                    0,
                    14,
                ),
                1,
            )
        if i % 5 == 0:
            yield (
                t,
                mav.MAVLink_vfr_hud_message(
                    0.0, math.hypot(vn, ve), round(math.degrees(yaw) % 360), 45 if flying else 0, u, vu
                ),
                1,
            )
        home_sent |= armed
        if home_sent and fix and i % 50 == 0 and not faults.no_home:
            h = rows.home
            x, y, z = -origin[0], -origin[1], origin[2]
            yield (
                t,
                mav.MAVLink_home_position_message(
                    round(h.lat_deg * 1e7),
                    round(h.lon_deg * 1e7),
                    round(h.alt_m * 1000),
                    x,
                    y,
                    z,
                    [1, 0, 0, 0],
                    0,
                    0,
                    0,
                    tb * 1000,
                ),
                1,
            )


def write_tlog(rows: LogRows, path: str | Path, faults: LogFaults = LogFaults()) -> Path:
    """Write the rows as a MAVLink 2 telemetry log (see the module docstring); returns the path."""
    from groundstation.wire.dialect import mavlink as mav

    senders = {
        1: mav.MAVLink(None, srcSystem=1, srcComponent=1),
        255: mav.MAVLink(None, srcSystem=255, srcComponent=190),
    }
    path = Path(path)
    with open(path, "wb") as out:
        for t, msg, system in _tlog_messages(rows, faults, mav):
            link = senders[system]
            packet = msg.pack(link)
            link.seq = (link.seq + 1) % 256
            out.write(tlog_record(packet, EPOCH_S + t))
            if faults.duplicate_link:
                out.write(tlog_record(packet, EPOCH_S + t + 0.05))
    return path


class DataFlashWriter:
    """A minimal ArduPilot DataFlash (``.bin``) writer: FMT records, then messages in those formats.

    Each record is ``0xA3 0x95 <type id>`` and the little-endian packed fields; the format characters are
    ArduPilot's (``c``/``C``/``e`` hundredths, ``L`` degrees x 1e7, ``n``/``N``/``Z`` 4/16/64-byte strings).
    """

    STRUCT = {
        "b": "b",
        "B": "B",
        "h": "h",
        "H": "H",
        "i": "i",
        "I": "I",
        "f": "f",
        "d": "d",
        "Q": "Q",
        "q": "q",
        "c": "h",
        "C": "H",
        "e": "i",
        "E": "I",
        "L": "i",
        "M": "B",
        "n": "4s",
        "N": "16s",
        "Z": "64s",
    }
    SCALE = {"c": 100.0, "C": 100.0, "e": 100.0, "E": 100.0, "L": 1e7}
    FMT_ID = 128

    def __init__(self, out: BinaryIO) -> None:
        self.out = out
        self.formats: dict[str, tuple[int, str, struct.Struct]] = {}
        self.define(self.FMT_ID, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")

    def define(self, type_id: int, name: str, fmt: str, columns: str) -> None:
        """Write the FMT record of a message type and remember its layout."""
        layout = struct.Struct("<" + "".join(self.STRUCT[c] for c in fmt))
        self.formats[name] = (type_id, fmt, layout)
        self.write("FMT", type_id, layout.size + 3, name.encode(), fmt.encode(), columns.encode())

    def write(self, name: str, *values) -> None:
        """Write one message of a defined type; numbers are scaled as their format characters say."""
        type_id, fmt, layout = self.formats[name]
        packed = []
        for c, v in zip(fmt, values, strict=True):
            if c in self.SCALE:
                v = int(round(v * self.SCALE[c]))
            elif c in "bBhHiIQqM":
                v = int(v)
            packed.append(v)
        self.out.write(bytes([0xA3, 0x95, type_id]) + layout.pack(*packed))


DATAFLASH_FORMATS = (
    (129, "PARM", "QNff", "TimeUS,Name,Value,Default"),
    (130, "MSG", "QZ", "TimeUS,Message"),
    (131, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn"),
    (132, "EV", "QB", "TimeUS,Id"),
    (133, "ARM", "QBIBB", "TimeUS,ArmState,ArmChecks,Forced,Method"),
    (134, "ORGN", "QBLLe", "TimeUS,Type,Lat,Lng,Alt"),
    (135, "GPS", "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U"),
    (136, "POS", "QLLfff", "TimeUS,Lat,Lng,Alt,RelHomeAlt,RelOriginAlt"),
    (137, "ATT", "QffffffB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF"),
    (138, "XKF1", "QBccCfffffffccce", "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH"),
)
EV_ARMED, EV_DISARMED = 10, 11
"""ArduPilot's LogEvent ids for arming and disarming."""


def _write_dataflash_row(w: DataFlashWriter, rows: LogRows, i: int, us: int, fix: bool, geo) -> None:
    """GPS, POS, ATT and XKF1 of one 10 Hz row."""
    lat, lon, alt = geo
    n, e, u, yaw = rows.pose[i]
    vn, ve, vu = rows.vel[i]
    roll, pitch = np.degrees(rows.roll_pitch[i])
    yaw_deg = math.degrees(yaw) % 360.0
    if i % 2 == 0:
        w.write(
            "GPS",
            us,
            0,
            3 if fix else 1,
            (us // 1000) % 604_800_000,
            2390,
            14 if fix else 0,
            0.9,
            lat[i] if fix else 0.0,
            lon[i] if fix else 0.0,
            alt[i],
            math.hypot(vn, ve),
            0.0,
            -vu,
            0.0,
            1,
        )
    if fix:
        o = ORIGIN_OFFSET_M
        w.write("POS", us, lat[i], lon[i], alt[i], u, u - o[2])
        for core in (0, 1):
            w.write(
                "XKF1",
                us,
                core,
                roll,
                pitch,
                yaw_deg,
                vn,
                ve,
                -vu,
                0.0,
                n - o[0],
                e - o[1],
                -(u - o[2]),
                0.0,
                0.0,
                0.0,
                0.0,
            )
    w.write("ATT", us, 0.0, roll, 0.0, pitch, 0.0, yaw_deg, 1)


def write_dataflash(rows: LogRows, path: str | Path, faults: LogFaults = LogFaults()) -> Path:
    """Write the rows as an ArduPilot DataFlash log (see the module docstring); returns the path.

    A DataFlash log is written by the autopilot itself, so there are no links to duplicate; reboots and gaps
    (lost writes) are honoured.
    """
    boot_t = boot_times(rows, faults)
    geo = _global(rows)
    path = Path(path)
    with open(path, "wb") as out:
        w = DataFlashWriter(out)
        for spec in DATAFLASH_FORMATS:
            w.define(*spec)
        w.write("MSG", 0, b"ArduCopter V4.5.7 (synthetic)")
        w.write("PARM", 0, b"WPNAV_SPEED", 500.0, 1000.0)
        w.write("MODE", 0, 5, 5, 0)
        was_armed = False
        origin_logged = False
        for i in np.flatnonzero(_kept(rows, faults)):
            us = int(round(boot_t[i] * 1e6))
            fix = rows.t_s[i] >= faults.no_fix_s
            armed = bool(rows.armed[i])
            if fix and not origin_logged:
                o = ORIGIN_OFFSET_M
                lat, lon = global_from_offsets(o[0], o[1], rows.home)
                w.write("ORGN", us, 0, float(lat), float(lon), rows.home.alt_m + o[2])
                origin_logged = True
            if armed != was_armed:
                w.write("EV", us, EV_ARMED if armed else EV_DISARMED)
                w.write("ARM", us, int(armed), 0, 0, 0)
                if armed and not faults.no_home:
                    h: Home = rows.home
                    w.write("ORGN", us, 1, h.lat_deg, h.lon_deg, h.alt_m)
                if armed:
                    w.write("MODE", us, 3, 3, 1)
                was_armed = armed
            _write_dataflash_row(w, rows, int(i), us, fix, geo)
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
