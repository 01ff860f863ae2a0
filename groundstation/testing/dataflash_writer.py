"""ArduPilot DataFlash logs of generated flights (:mod:`groundstation.testing.synthetic3d`), binary (``.bin``) or
text (``.log``, as Mission Planner converts them), in the message layouts of three firmware generations:

* ``"4.5"`` (ArduCopter 4.x): ``TimeUS`` everywhere; ``POS`` with ``RelHomeAlt`` and ``RelOriginAlt``; ``XKF1``
  per EKF core (field ``C``); ``GPS`` with an instance field ``I``; ``ARM`` and ``EV`` at arming; ``ORGN``;
  ``CMD`` with ``Frame`` and ``Lat``/``Lng`` in 1e-7 degrees;
* ``"3.5"`` (ArduCopter 3.4-3.6): ``POS`` with ``RelAlt`` (no ``RelHomeAlt``), ``NKF1`` without a core field (core
  0; core 1 is ``NKF6``), ``EV`` only, ``CMD`` with float degrees;
* ``"3.2"`` (ArduCopter 3.2): ``TimeMS`` (milliseconds since boot) instead of ``TimeUS``; no ``POS`` and no
  ``ORGN``: the position is ``GPS`` (``Lat, Lng, RelAlt, Alt``; its ``TimeMS`` is the GPS time of week and ``T`` the
  boot time); velocities in ``EKF1``; ``EV``, ``MODE`` and ``MSG`` without a time of their own.

Every generation gets ``FMT``, ``MSG`` (the firmware string; ``Reached command #N`` when a waypoint is reached),
``PARM``, ``MODE``, arming events, ``GPS`` at 5 Hz, position, attitude and EKF velocity at 10 Hz, and, when the rows
carry a plan, the whole mission as ``CMD`` records at the start of the log (as AP_Logger writes it) and one ``CMD``
each time a command starts.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import TextIO

import numpy as np

from groundstation.testing.flown_mission import current_items, mission_items, reached_reports
from groundstation.testing.log_faults import LogFaults, boot_times, kept_rows
from groundstation.testing.synthetic3d import LogRows
from vehicle_sim.protocol.geodesy import Home, global_from_offsets

ORIGIN_OFFSET_M = (3.0, -2.0, 0.4)
"""Where the EKF origin (first GPS fix) lies from home (north, east, up): the two differ on real vehicles."""
EV_ARMED, EV_DISARMED = 10, 11
"""ArduPilot's LogEvent ids for arming and disarming (the same from 3.2 to 4.x)."""


class DataFlashWriter:
    """A minimal ArduPilot DataFlash writer: FMT records, then messages in those formats.

    Binary: each record is ``0xA3 0x95 <type id>`` and the little-endian packed fields; the format characters are
    ArduPilot's (``c``/``C``/``e`` hundredths, ``L`` degrees x 1e7, ``n``/``N``/``Z`` 4/16/64-byte strings). Text
    (``text=True``, ``out`` a text file): one line per record, ``NAME, v1, v2, ...`` with the values as they are
    (degrees, metres), as Mission Planner writes a ``.log``.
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

    def __init__(self, out, text: bool = False) -> None:
        self.out = out
        self.text = text
        self.formats: dict[str, tuple[int, str, struct.Struct, tuple[str, ...]]] = {}
        self.define(self.FMT_ID, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")

    def define(self, type_id: int, name: str, fmt: str, columns: str) -> None:
        """Write the FMT record of a message type and remember its layout."""
        layout = struct.Struct("<" + "".join(self.STRUCT[c] for c in fmt))
        self.formats[name] = (type_id, fmt, layout, tuple(columns.split(",")))
        if self.text:
            self.out.write(f"FMT, {type_id}, {layout.size + 3}, {name}, {fmt}, {columns}\n")
        else:
            self.write("FMT", type_id, layout.size + 3, name.encode(), fmt.encode(), columns.encode())

    def write(self, name: str, *values) -> None:
        """Write one message of a defined type; numbers are scaled as their format characters say."""
        type_id, fmt, layout, _ = self.formats[name]
        if self.text:
            self.out.write(", ".join([name, *(_text_value(c, v) for c, v in zip(fmt, values, strict=True))]) + "\n")
            return
        packed = []
        for c, v in zip(fmt, values, strict=True):
            if c in self.SCALE:
                v = int(round(v * self.SCALE[c]))
            elif c in "bBhHiIQqM":
                v = int(v)
            packed.append(v)
        self.out.write(bytes([0xA3, 0x95, type_id]) + layout.pack(*packed))

    def write_fields(self, name: str, values: dict[str, object]) -> None:
        """Write one message taking each of its columns from ``values`` by name (0 where it is not given)."""
        if name not in self.formats:
            return
        columns = self.formats[name][3]
        fmt = self.formats[name][1]
        self.write(name, *(values.get(col, b"" if c in "nNZ" else 0) for col, c in zip(columns, fmt, strict=True)))


def _text_value(c: str, v) -> str:
    if isinstance(v, bytes):
        return v.decode()
    if c in "bBhHiIQqM":
        return str(int(v))
    return f"{float(v):.7f}".rstrip("0").rstrip(".") if c == "L" else f"{float(v):.6g}"


FIRMWARE_FORMATS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "4.5": (
        ("PARM", "QNff", "TimeUS,Name,Value,Default"),
        ("MSG", "QZ", "TimeUS,Message"),
        ("MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn"),
        ("EV", "QB", "TimeUS,Id"),
        ("ARM", "QBIBB", "TimeUS,ArmState,ArmChecks,Forced,Method"),
        ("ORGN", "QBLLe", "TimeUS,Type,Lat,Lng,Alt"),
        ("GPS", "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U"),
        ("POS", "QLLfff", "TimeUS,Lat,Lng,Alt,RelHomeAlt,RelOriginAlt"),
        ("ATT", "QffffffB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF"),
        ("XKF1", "QBccCfffffffccce", "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH"),
        ("CMD", "QHHHffffLLfB", "TimeUS,CTot,CNum,CId,Prm1,Prm2,Prm3,Prm4,Lat,Lng,Alt,Frame"),
    ),
    "3.5": (
        ("PARM", "QNf", "TimeUS,Name,Value"),
        ("MSG", "QZ", "TimeUS,Message"),
        ("MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn"),
        ("EV", "QB", "TimeUS,Id"),
        ("ORGN", "QBLLe", "TimeUS,Type,Lat,Lng,Alt"),
        ("GPS", "QBIHBcLLefffB", "TimeUS,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,U"),
        ("POS", "QLLff", "TimeUS,Lat,Lng,Alt,RelAlt"),
        ("ATT", "QccccCCCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw"),
        ("NKF1", "QccCfffffffccc", "TimeUS,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ"),
        ("CMD", "QHHHfffffff", "TimeUS,CTot,CNum,CId,Prm1,Prm2,Prm3,Prm4,Lat,Lng,Alt"),
    ),
    "3.2": (
        ("PARM", "Nf", "Name,Value"),
        ("MSG", "Z", "Message"),
        ("MODE", "Mh", "Mode,ThrCrs"),
        ("EV", "B", "Id"),
        ("GPS", "BIHBcLLeeEefI", "Status,TimeMS,Week,NSats,HDop,Lat,Lng,RelAlt,Alt,Spd,GCrs,VZ,T"),
        ("ATT", "IccccCC", "TimeMS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw"),
        ("EKF1", "IccCffffffccc", "TimeMS,Roll,Pitch,Yaw,VN,VE,VD,PN,PE,PD,GX,GY,GZ"),
        ("CMD", "IHHHfffffff", "TimeMS,CTot,CNum,CId,Prm1,Prm2,Prm3,Prm4,Lat,Lng,Alt"),
    ),
}
"""The layouts written per firmware generation (module docstring), from ArduPilot's LogStructure.h of the time."""
FIRMWARE_NAMES = {"4.5": "ArduCopter V4.5.7", "3.5": "ArduCopter V3.5.7", "3.2": "ArduCopter V3.2.1"}
GPS_WEEK = 2390


def _times(us: int) -> dict[str, object]:
    """The time fields of a record at ``us`` microseconds since boot (whichever the layout has)."""
    return {"TimeUS": us, "TimeMS": us // 1000}


def _row_fields(rows: LogRows, i: int, us: int, geo) -> dict[str, dict[str, object]]:
    """The values of one 10 Hz row, by message and field name, in every generation's names."""
    lat, lon, alt = geo
    n, e, u, yaw = rows.pose[i]
    vn, ve, vu = rows.vel[i]
    roll, pitch = np.degrees(rows.roll_pitch[i])
    yaw_deg = math.degrees(yaw) % 360.0
    o = ORIGIN_OFFSET_M
    t = _times(us)
    ekf = {"Roll": roll, "Pitch": pitch, "Yaw": yaw_deg, "VN": vn, "VE": ve, "VD": -vu}
    ekf |= {"PN": n - o[0], "PE": e - o[1], "PD": -(u - o[2])}
    return {
        "GPS": {
            **t,
            "I": 0,
            "GMS": (us // 1000) % 604_800_000,
            "GWk": GPS_WEEK,
            "Week": GPS_WEEK,
            "NSats": 14,
            "HDop": 0.9,
            "Lat": lat[i],
            "Lng": lon[i],
            "Alt": alt[i],
            "RelAlt": u,
            "Spd": math.hypot(vn, ve),
            "VZ": -vu,
            "U": 1,
        },
        "POS": {
            **t,
            "Lat": lat[i],
            "Lng": lon[i],
            "Alt": alt[i],
            "RelHomeAlt": u,
            "RelAlt": u,
            "RelOriginAlt": u - o[2],
        },
        "ATT": {**t, "Roll": roll, "Pitch": pitch, "Yaw": yaw_deg, "AEKF": 1},
        "EKF": {**t, **ekf},
    }


def _write_row(w: DataFlashWriter, rows: LogRows, i: int, us: int, fix: bool, geo) -> None:
    """GPS (5 Hz), POS, ATT and the EKF's velocities of one 10 Hz row."""
    fields = _row_fields(rows, i, us, geo)
    gps = fields["GPS"]
    if i % 2 == 0:
        status: dict[str, float] = {"Status": 3 if fix else 1, "NSats": 14 if fix else 0}
        if not fix:
            status |= {"Lat": 0.0, "Lng": 0.0}
        week_ms = {"TimeMS": gps["GMS"], "T": us // 1000}  # 3.2: TimeMS is the GPS time of week, T the boot time
        w.write_fields("GPS", gps | status | week_ms)
    if fix:
        w.write_fields("POS", fields["POS"])
        for core in (0, 1):
            w.write_fields("XKF1", fields["EKF"] | {"C": core})
        w.write_fields("NKF1", fields["EKF"])
        w.write_fields("EKF1", fields["EKF"])
    w.write_fields("ATT", fields["ATT"])


def _cmd_fields(item, home: Home, us: int) -> dict[str, object]:
    lat = item.lat_deg if item.has_location else 0.0
    lon = item.lon_deg if item.has_location else 0.0
    return _times(us) | {
        "CNum": item.seq,
        "CId": item.command,
        "Prm1": item.param1,
        "Prm2": item.param2,
        "Prm3": item.param3,
        "Prm4": item.param4,
        "Lat": lat,
        "Lng": lon,
        "Alt": item.z,
        "Frame": item.frame,
    }


def write_dataflash(
    rows: LogRows,
    path: str | Path,
    faults: LogFaults | None = None,
    firmware: str = "4.5",
    text: bool = False,
    mission: bool = True,
) -> Path:
    """Write the rows as an ArduPilot DataFlash log of a firmware generation (module docstring), binary or text;
    ``faults``: reboots, gaps, no fix, no home: a
    DataFlash log is written by the autopilot itself, so there are no links to duplicate). Returns the path."""
    faults = faults or LogFaults()
    if firmware not in FIRMWARE_FORMATS:
        raise ValueError(f"firmware must be one of {', '.join(FIRMWARE_FORMATS)}, got {firmware!r}")
    boot_t = boot_times(rows, faults)
    geo = _global(rows)
    items = mission_items(rows) if mission and rows.plan is not None else []
    reports = {round(t, 6): seq for t, seq in reached_reports(rows)} if items else {}
    current = current_items(rows) if items else np.zeros(rows.t_s.shape[0], dtype=np.int64)
    path = Path(path)
    with open(path, "w" if text else "wb") as out:
        w = DataFlashWriter(out, text=text)
        for type_id, (name, fmt, columns) in enumerate(FIRMWARE_FORMATS[firmware], start=129):
            w.define(type_id, name, fmt, columns)
        _write_header(w, firmware, items, rows.home)
        was_armed, origin_logged, last_current = False, False, 0
        reach_times = sorted(reports)
        next_reach = 0
        for i in np.flatnonzero(kept_rows(rows, faults)):
            us = int(round(boot_t[i] * 1e6))
            fix = rows.t_s[i] >= faults.no_fix_s
            armed = bool(rows.armed[i])
            if fix and not origin_logged:
                lat, lon = global_from_offsets(ORIGIN_OFFSET_M[0], ORIGIN_OFFSET_M[1], rows.home)
                origin = {"Type": 0, "Lat": float(lat), "Lng": float(lon), "Alt": rows.home.alt_m + ORIGIN_OFFSET_M[2]}
                w.write_fields("ORGN", _times(us) | origin)
                origin_logged = True
            if armed != was_armed:
                _write_arming(w, us, armed, rows.home, faults.no_home)
                was_armed = armed
            while next_reach < len(reach_times) and reach_times[next_reach] <= rows.t_s[i]:
                w.write_fields(
                    "MSG", _times(us) | {"Message": f"Reached command #{reports[reach_times[next_reach]]}".encode()}
                )
                next_reach += 1
            if items and armed and current[i] != last_current and current[i] > 0:
                w.write_fields("CMD", _cmd_fields(items[current[i]], rows.home, us) | {"CTot": len(items)})
            last_current = int(current[i]) if armed else 0
            _write_row(w, rows, int(i), us, fix, geo)
    return path


def _write_header(w: DataFlashWriter, firmware: str, items, home: Home) -> None:
    w.write_fields("MSG", {"Message": f"{FIRMWARE_NAMES[firmware]} (synthetic)".encode()})
    w.write_fields("PARM", {"Name": b"WPNAV_SPEED", "Value": 500.0, "Default": 1000.0})
    w.write_fields("MODE", {"Mode": 5, "ModeNum": 5, "Rsn": 0, "ThrCrs": 0})
    for item in items:  # the whole mission at the start of the log, as AP_Logger writes it
        w.write_fields("CMD", _cmd_fields(item, home, 0) | {"CTot": len(items)})


def _write_arming(w: DataFlashWriter, us: int, armed: bool, home: Home, no_home: bool) -> None:
    t = _times(us)
    w.write_fields("EV", t | {"Id": EV_ARMED if armed else EV_DISARMED})
    w.write_fields("ARM", t | {"ArmState": int(armed)})
    if armed and not no_home:
        w.write_fields("ORGN", t | {"Type": 1, "Lat": home.lat_deg, "Lng": home.lon_deg, "Alt": home.alt_m})
    if armed:
        w.write_fields("MODE", t | {"Mode": 3, "ModeNum": 3, "Rsn": 1, "ThrCrs": 0})


def _global(rows: LogRows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lat, lon = global_from_offsets(rows.pose[:, 0], rows.pose[:, 1], rows.home)
    return lat, lon, rows.home.alt_m + rows.pose[:, 2]


def text_log_without_formats(path: str | Path, source: TextIO) -> Path:
    """A copy of a text DataFlash log with its FMT lines removed (what some converters write): for the refusal."""
    path = Path(path)
    path.write_text("".join(line for line in source if not line.startswith("FMT")))
    return path
