"""Mission files: QGC WPL 110 (.waypoints/.txt, MAVProxy wp load/save), QGroundControl .plan JSON (mission,
geoFence, rallyPoints) and, read only, QGroundControl's older .mission JSON.

Writing is atomic (temp file + os.replace) and picks the format by extension; reading detects it from the
content. Our own files round-trip exactly: lat/lon carry 9 decimals (see _format_scaled) and params use Python's
shortest round-trip float repr; a .plan is written as QGroundControl writes one (frames 0/3/10 with their
AltitudeMode: ``SimpleMissionItem::friendlyEditAllowed`` offers normal editing only for those), so a mission in
the INT frames 5/6/11 comes back in their non-INT twins 0/3/10 (the same on the wire).

Reading is as lenient as MAVProxy's ``wp load`` and QGroundControl's loader, and says what it changed
(:attr:`MissionFile.notes`): indices that skip are renumbered (MAVProxy's ``MAVWPLoader.add`` renumbers too);
a non-integer x/y of a command without a location (Mission Planner writes lat/lon there) is zeroed; a NaN x/y
of a MAV_FRAME_MISSION item (QGroundControl writes null there) is zeroed; a .plan survey or corridor scan is flown
through the items it stores (``TransectStyleComplexItem.Items``). Errors are MissionFileError, one line,
"file:line: problem".
"""

from __future__ import annotations

import bisect
import dataclasses
import json
import json.decoder
import json.scanner
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.atomic_file import atomic_write_text
from groundstation.mission import provenance
from groundstation.mission.items import Mission
from vehicle_sim.protocol.geodesy import E7, INT32_MAX, INT32_MIN, Home
from vehicle_sim.protocol.geofence import Circle, Fence, Polygon, RallyPoint
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_DO_JUMP,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_MISSION,
    FRAMES_LOCAL_1E4,
    MISSION_TYPE_MISSION,
    MissionItem,
    command_has_location,
)

WPL_HEADER = "QGC WPL 110"
WPL_EXTENSIONS = frozenset({".waypoints", ".txt"})
PLAN_EXTENSIONS = frozenset({".plan"})
OLD_MISSION_EXTENSIONS = frozenset({".mission"})
"""QGroundControl's JSON before .plan (read only)."""

QGC_ALTITUDE_MODE_RELATIVE = 1
QGC_ALTITUDE_MODE_ABSOLUTE = 2
QGC_ALTITUDE_MODE_TERRAIN_FRAME = 4
"""QGroundControlQmlGlobal::AltMode: Mixed 0, Relative 1, Absolute 2, CalcAboveTerrain 3, TerrainFrame 4."""
QGC_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
"""The frame QGroundControl keeps for an INT frame (it stores 0/3/10 and uploads them in MISSION_ITEM_INT)."""
QGC_ALTITUDE_MODE = {
    mavlink.MAV_FRAME_GLOBAL: QGC_ALTITUDE_MODE_ABSOLUTE,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: QGC_ALTITUDE_MODE_RELATIVE,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: QGC_ALTITUDE_MODE_TERRAIN_FRAME,
}
PLANE_TYPES = frozenset(
    {
        mavlink.MAV_TYPE_FIXED_WING,
        mavlink.MAV_TYPE_VTOL_DUOROTOR,
        mavlink.MAV_TYPE_VTOL_QUADROTOR,
        mavlink.MAV_TYPE_VTOL_TILTROTOR,
        mavlink.MAV_TYPE_VTOL_GYRODYNE,
    }
)
ROVER_TYPES = frozenset({mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_SURFACE_BOAT})
COPTER_TYPES = frozenset(
    {
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_TYPE_HEXAROTOR,
        mavlink.MAV_TYPE_OCTOROTOR,
        mavlink.MAV_TYPE_TRICOPTER,
        mavlink.MAV_TYPE_COAXIAL,
        mavlink.MAV_TYPE_HELICOPTER,
        mavlink.MAV_TYPE_DODECAROTOR,
        mavlink.MAV_TYPE_DECAROTOR,
    }
)
QGC_DEFAULT_CRUISE_SPEED_M_S = 15.0
QGC_DEFAULT_HOVER_SPEED_M_S = 5.0
GROUND_STATION_NAME = "bnirl-gcs"
PLAN_PROVENANCE_KEY = "bnirl"
"""Top-level .plan key of the provenance record (QGroundControl ignores keys it does not know)."""


@dataclass(frozen=True)
class MissionFile:
    """What a mission file holds: the mission (home at item 0), the geofence and rally points (a .plan's
    geoFence / rallyPoints), what reading changed (``notes``, one line each) and the vehicle it was planned for."""

    mission: Mission
    fence: Fence = Fence()
    rally: tuple[RallyPoint, ...] = ()
    notes: tuple[str, ...] = ()
    vehicle: str | None = None
    """"copter", "plane", "rover" from a .plan's vehicleType (None: the file does not say)."""

    @property
    def home(self) -> Home:
        """The planned home (item 0 / plannedHomePosition), where a vehicle should start to fly the file."""
        return self.mission.home


def vehicle_kind(mav_type: Any) -> str | None:
    """ "copter", "plane" or "rover" for a MAV_TYPE (a .plan's vehicleType), None when it is none of them."""
    if not isinstance(mav_type, int) or isinstance(mav_type, bool):
        return None
    if mav_type in COPTER_TYPES:
        return "copter"
    if mav_type in PLANE_TYPES:
        return "plane"
    if mav_type in ROVER_TYPES:
        return "rover"
    return None


class MissionFileError(Exception):
    """A mission file could not be read or written; str() is 'path:line: problem' (line omitted if unknown)."""

    def __init__(self, path: str | os.PathLike[str], line: int | None, problem: str) -> None:
        self.path = str(path)
        self.line = line
        self.problem = problem
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {problem}")


# ---------------------------------------------------------------------------------------------- shared helpers


def _scale_xy(frame: int, command: int, fmt: str) -> int | None:
    """Scale of x/y between file degrees/metres and MISSION_ITEM_INT integers; None: raw integers.

    WPL follows MAVProxy (scaled iff the command has a location, whatever the frame); .plan follows QGC
    (raw iff frame is MAV_FRAME_MISSION). Local frames use the spec's 1e4.
    """
    if fmt == "wpl":
        if not command_has_location(command):
            return None
    elif frame == FRAME_MISSION:
        return None
    return 10_000 if frame in FRAMES_LOCAL_1E4 else E7


def _format_scaled(value: int, scale: int) -> str:
    """Exact decimal text of an x/y integer as degrees (or metres), biased a quarter unit away from zero.

    Readers that round (QGC, MAVSDK, us) and readers that truncate (MAVProxy's int(x*1e7)) then both recover
    the integer exactly; the bias (2.5e-8 deg, under 3 mm) is far below the 1e-7 grid.
    """
    digits = len(str(scale)) - 1 + 2
    scaled = abs(value) * 100 + (25 if value != 0 else 0)
    text = f"{scaled // (scale * 100)}.{scaled % (scale * 100):0{digits}d}"
    return "-" + text if value < 0 else text


def _parse_scaled(text_value: float, scale: int) -> int:
    return int(round(text_value * scale))


def _format_float(value: float) -> str:
    """Shortest text that parses back to exactly this float ('nan', 'inf' included)."""
    return repr(float(value))


def _check_int32(path: str | os.PathLike[str], line: int | None, name: str, value: int) -> int:
    if not INT32_MIN <= value <= INT32_MAX:
        raise MissionFileError(path, line, f"{name} {value} does not fit MISSION_ITEM_INT (int32)")
    return value


def _degrees_e7(path: str | os.PathLike[str], line: int | None, name: str, value: float) -> int:
    """Degrees as MISSION_ITEM_INT's 1e-7 degree integers (a non-finite or huge value is a file error)."""
    scaled = float(value) * E7
    if not math.isfinite(scaled):
        raise MissionFileError(path, line, f"{name} {value!r} is not a finite coordinate")
    return _check_int32(path, line, name, round(scaled))


# ---------------------------------------------------------------------------------------------- QGC WPL 110


def format_wpl(mission: Mission) -> str:
    """Text of a QGC WPL 110 file: tab-separated, 12 columns, one line per item including home at seq 0."""
    lines = [WPL_HEADER]
    if mission.provenance is not None:
        lines.append("# " + provenance.to_text(mission.provenance))
    for item in mission.items:
        scale = _scale_xy(item.frame, item.command, "wpl")
        if scale is None:
            x_text, y_text = str(item.x), str(item.y)
        else:
            x_text, y_text = _format_scaled(item.x, scale), _format_scaled(item.y, scale)
        fields = [
            str(item.seq),
            str(item.current),
            str(item.frame),
            str(item.command),
            *(_format_float(p) for p in item.params),
            x_text,
            y_text,
            _format_float(item.z),
            str(item.autocontinue),
        ]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def _parse_int_field(path: Path, line_no: int, name: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            raise MissionFileError(path, line_no, f"{name} '{text}' is not an integer") from None
        if not value.is_integer():
            raise MissionFileError(path, line_no, f"{name} '{text}' is not an integer") from None
        return int(value)


def _parse_float_field(path: Path, line_no: int, name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise MissionFileError(path, line_no, f"{name} '{text}' is not a number") from None


WPL_100_HEADER = "QGC WPL 100"
WPL_100_COMMANDS = {
    2: mavlink.MAV_CMD_NAV_TAKEOFF,
    3: mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    4: mavlink.MAV_CMD_NAV_LAND,
    24: mavlink.MAV_CMD_NAV_TAKEOFF,
    25: CMD_NAV_WAYPOINT,
    26: mavlink.MAV_CMD_NAV_LAND,
    27: mavlink.MAV_CMD_NAV_LOITER_UNLIM,
}
"""The action numbers of the old QGC WPL 100 format (as pymavlink maps them) and their MAV_CMD."""


def parse_wpl(text: str, path: Path, notes: list[str] | None = None) -> Mission:
    """Parse QGC WPL 110 text (MAVProxy/Mission Planner/QGC dialects: %f fields, '#' comments, cmd 0 home), or
    the older QGC WPL 100 (13 columns, its own action numbers) that pymavlink also reads. What is read leniently
    (module docstring) is said in ``notes``."""
    notes = [] if notes is None else notes
    renumbered: list[str] = []
    lines = text.splitlines()
    header_index = next((i for i, line in enumerate(lines) if line.strip()), None)
    if header_index is None:
        raise MissionFileError(path, 1, "empty file (expected 'QGC WPL 110' header)")
    header = " ".join(lines[header_index].split())
    if header == "QGC WPL PB 110":
        raise MissionFileError(
            path,
            header_index + 1,
            "QGC WPL PB 110 (protobuf text) is not read here; load it "
            "in MAVProxy ('wp load') and 'wp save' it as QGC WPL 110",
        )
    if header not in (WPL_HEADER, WPL_100_HEADER):
        raise MissionFileError(path, header_index + 1, f"unsupported header '{header[:40]}' (expected '{WPL_HEADER}')")
    row = _wpl_110_row if header == WPL_HEADER else _wpl_100_row
    items: list[MissionItem] = []
    record = None
    for line_no, raw in enumerate(lines[header_index + 1 :], start=header_index + 2):
        line = raw.strip()
        if line.startswith("#"):
            record = record or provenance.from_text(line[1:].strip())
            continue
        if not line:
            continue
        seq, current, frame, command, params, x_value, y_value, z, autocontinue = row(path, line_no, line.split())
        if seq != len(items):
            renumbered.append(f"index {seq} at line {line_no} read as {len(items)}")
            seq = len(items)
        if seq == 0 and command == 0:
            command = CMD_NAV_WAYPOINT  # Mission Planner writes the home row with command 0
        x, y = _xy_to_int(path, line_no, frame, command, x_value, y_value, "wpl", notes, seq)
        p1, p2, p3, p4 = params  # always four
        items.append(
            MissionItem(seq, frame, command, current, autocontinue, p1, p2, p3, p4, x, y, z, MISSION_TYPE_MISSION)
        )
    if not items:
        raise MissionFileError(path, len(lines), "no mission items after the header")
    if renumbered:
        more = f" (and {len(renumbered) - 1} more)" if len(renumbered) > 1 else ""
        notes.append(f"{path}: note: indices renumbered in order, as MAVProxy does: {renumbered[0]}{more}")
    return Mission(tuple(items), provenance=record)


_WplRow = tuple[int, int, int, int, list[float], float, float, float, int]


def _wpl_110_row(path: Path, line_no: int, fields: list[str]) -> _WplRow:
    """seq current frame command p1 p2 p3 p4 x y z autocontinue."""
    if len(fields) != 12:
        raise MissionFileError(path, line_no, f"expected 12 fields, found {len(fields)}")
    return (
        _parse_int_field(path, line_no, "index", fields[0]),
        _parse_int_field(path, line_no, "current", fields[1]),
        _parse_int_field(path, line_no, "frame", fields[2]),
        _parse_int_field(path, line_no, "command", fields[3]),
        [_parse_float_field(path, line_no, f"param{i + 1}", fields[4 + i]) for i in range(4)],
        _parse_float_field(path, line_no, "x/latitude", fields[8]),
        _parse_float_field(path, line_no, "y/longitude", fields[9]),
        _parse_float_field(path, line_no, "z/altitude", fields[10]),
        _parse_int_field(path, line_no, "autocontinue", fields[11]),
    )


def _wpl_100_row(path: Path, line_no: int, fields: list[str]) -> _WplRow:
    """seq frame action p3 p4 p1 p2 current lon lat z (unused) autocontinue, action in WPL_100_COMMANDS."""
    if len(fields) != 13:
        raise MissionFileError(path, line_no, f"expected 13 fields (QGC WPL 100), found {len(fields)}")
    action = _parse_int_field(path, line_no, "action", fields[2])
    if action not in WPL_100_COMMANDS:
        raise MissionFileError(
            path,
            line_no,
            f"unknown QGC WPL 100 action {action} (known: {', '.join(map(str, sorted(WPL_100_COMMANDS)))})",
        )
    p = [_parse_float_field(path, line_no, f"field {k + 1}", fields[k]) for k in (5, 6, 3, 4)]
    return (
        _parse_int_field(path, line_no, "index", fields[0]),
        _parse_int_field(path, line_no, "current", fields[7]),
        _parse_int_field(path, line_no, "frame", fields[1]),
        WPL_100_COMMANDS[action],
        p,
        _parse_float_field(path, line_no, "latitude", fields[9]),
        _parse_float_field(path, line_no, "longitude", fields[8]),
        _parse_float_field(path, line_no, "altitude", fields[10]),
        _parse_int_field(path, line_no, "autocontinue", fields[12]),
    )


def _xy_to_int(
    path: Path,
    line: int | None,
    frame: int,
    command: int,
    x_value: float,
    y_value: float,
    fmt: str,
    notes: list[str] | None = None,
    seq: int | None = None,
) -> tuple[int, int]:
    """x/y as MISSION_ITEM_INT integers. With ``notes`` (reading), x/y that cannot be a command's raw integers -
    NaN on a MAV_FRAME_MISSION item (QGroundControl's null), non-integers on a command without a location (Mission
    Planner's lat/lon) - are zeroed and said; a location must be finite numbers in range."""
    scale = _scale_xy(frame, command, fmt)
    if scale is None:
        whole = all(math.isfinite(v) and float(v).is_integer() for v in (x_value, y_value))
        if not whole and notes is not None:
            where = f"{path}:{line}" if line is not None else str(path)
            notes.append(
                f"{where}: note: item {seq} ({command_label(command)}): x/y {x_value:g}, {y_value:g} zeroed "
                f"({'MAV_FRAME_MISSION item' if frame == FRAME_MISSION else 'command has no location'})"
            )
            return 0, 0
        if not whole:
            raise MissionFileError(
                path, line, f"x/y {x_value}, {y_value} must be integers for command {command} (no location)"
            )
        x, y = int(x_value), int(y_value)
    else:
        if not (math.isfinite(x_value) and math.isfinite(y_value)):
            raise MissionFileError(path, line, f"x/y {x_value}, {y_value} must be finite")
        x, y = _parse_scaled(x_value, scale), _parse_scaled(y_value, scale)
    return _check_int32(path, line, "x", x), _check_int32(path, line, "y", y)


def command_label(command: int) -> str:
    """A command's short MAV_CMD name (``DO_CHANGE_SPEED``), or its number."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)


# ---------------------------------------------------------------------------------------------- QGC .plan


class _LineDict(dict):
    """A JSON object that remembers the line it started on (for error messages)."""

    line: int | None = None


def _loads_with_lines(text: str) -> Any:
    """json.loads whose objects are _LineDicts carrying their starting line number."""
    newlines = [i for i, ch in enumerate(text) if ch == "\n"]
    decoder = json.JSONDecoder()

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):  # noqa: ANN001
        _, start = s_and_end
        obj, end = json.decoder.JSONObject(  # type: ignore[attr-defined]  # private json API, not in typeshed
            s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo
        )
        wrapped = _LineDict(obj)
        wrapped.line = bisect.bisect_left(newlines, start) + 1
        return wrapped, end

    decoder.parse_object = parse_object  # type: ignore[attr-defined]  # private json API, not in typeshed
    decoder.scan_once = json.scanner.py_make_scanner(decoder)  # type: ignore[attr-defined]  # private json API, not in typeshed
    return decoder.decode(text)


def _plan_number(value: Any) -> float:
    """A .plan param: JSON number, or null meaning NaN (QGC's convention)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"expected a number or null, got {json.dumps(value)[:30]}")
    return float(value)


def _json_float(value: float) -> float | None:
    return None if math.isnan(value) else value


def _plan_frame(frame: int) -> int:
    """The frame a .plan keeps for ``frame`` (QGroundControl's non-INT forms)."""
    return QGC_FRAME.get(frame, frame)


def as_qgc_writes(mission: Mission) -> Mission:
    """``mission`` as a .plan gives it back: the INT frames 5/6/11 in QGroundControl's 0/3/10."""
    items = tuple(dataclasses.replace(it, frame=_plan_frame(it.frame)) if it.seq else it for it in mission.items)
    return Mission(items, provenance=mission.provenance)


def format_plan(mission: Mission, fence: Fence = Fence(), rally: tuple[RallyPoint, ...] = ()) -> str:
    """Text of a QGroundControl .plan file; home (item 0) goes to plannedHomePosition, the rest to items, written
    as QGroundControl writes them (frames 0/3/10 with AltitudeMode and Altitude); ``fence`` to geoFence and
    ``rally`` to rallyPoints."""
    if len(mission) == 0:
        raise ValueError("a .plan needs at least the home item")
    home = mission.items[0]
    items = []
    cruise_speed = QGC_DEFAULT_CRUISE_SPEED_M_S
    for item in mission.items[1:]:
        if any(math.isinf(v) for v in (*item.params, item.z)):
            raise ValueError(f"item {item.seq} has an infinite param, which a .plan (JSON) cannot hold")
        if item.command == CMD_DO_JUMP and not (item.param1.is_integer() and 1 <= item.param1 < len(mission)):
            raise ValueError(
                f"item {item.seq}: DO_JUMP target {item.param1!r} is not an item 1..{len(mission) - 1} "
                "(a .plan can jump only to items, not home)"
            )
        frame = _plan_frame(item.frame)
        scale = _scale_xy(frame, item.command, "plan")
        x: float | int = item.x if scale is None else item.x / scale
        y: float | int = item.y if scale is None else item.y / scale
        entry: dict[str, Any] = {
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": item.seq,
            "frame": frame,
            "params": [_json_float(p) for p in item.params] + [x, y, _json_float(item.z)],
            "type": "SimpleItem",
        }
        if frame in QGC_ALTITUDE_MODE and command_has_location(item.command):
            entry["AMSLAltAboveTerrain"] = None
            entry["Altitude"] = _json_float(item.z)
            entry["AltitudeMode"] = QGC_ALTITUDE_MODE[frame]
        if item.command == CMD_DO_CHANGE_SPEED and item.param2 > 0 and cruise_speed == QGC_DEFAULT_CRUISE_SPEED_M_S:
            cruise_speed = item.param2
        items.append(entry)
    document = {
        "fileType": "Plan",
        "geoFence": _format_fence(fence),
        "groundStation": GROUND_STATION_NAME,
        "mission": {
            "cruiseSpeed": cruise_speed,
            "firmwareType": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": QGC_DEFAULT_HOVER_SPEED_M_S,
            "items": items,
            "plannedHomePosition": [home.x / E7, home.y / E7, home.z],
            "vehicleType": mavlink.MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [[p.lat_deg, p.lon_deg, p.alt_m] for p in rally], "version": 2},
        "version": 1,
    }
    if mission.provenance is not None:
        document[PLAN_PROVENANCE_KEY] = mission.provenance
    return json.dumps(document, indent=4, allow_nan=False) + "\n"


def _format_fence(fence: Fence) -> dict[str, Any]:
    """A .plan geoFence object (version 2: polygons and circles, each with its inclusion flag)."""
    return {
        "circles": [
            {"circle": {"center": [c.lat_deg, c.lon_deg], "radius": c.radius_m}, "inclusion": c.inclusion, "version": 1}
            for c in fence.circles
        ],
        "polygons": [
            {"inclusion": p.inclusion, "polygon": [[lat, lon] for lat, lon in p.vertices], "version": 1}
            for p in fence.polygons
        ],
        "version": 2,
    }


def _line_of(obj: Any, default: int | None) -> int | None:
    return getattr(obj, "line", None) or default


def parse_plan(text: str, path: Path, notes: list[str] | None = None) -> Mission:
    """Parse a QGroundControl .plan (or old .mission) into its mission; see :func:`parse_plan_file`."""
    return parse_plan_file(text, path, notes).mission


def _load_json(text: str, path: Path) -> Any:
    try:
        return _loads_with_lines(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(path, exc.lineno, f"invalid JSON: {exc.msg}") from None
    except RecursionError:
        raise MissionFileError(path, None, "invalid JSON: nested too deeply") from None


def parse_plan_file(text: str, path: Path, notes: list[str] | None = None) -> MissionFile:
    """A QGroundControl .plan (SimpleItems, null params NaN, frames 0/3/10, plannedHomePosition; survey and
    corridor-scan complex items through their stored items; geoFence; rallyPoints), or QGroundControl's older
    .mission JSON; ``notes`` collects what was read leniently."""
    notes = [] if notes is None else notes
    doc = _load_json(text, path)
    if isinstance(doc, dict) and doc.get("fileType") != "Plan" and "items" in doc and "plannedHomePosition" in doc:
        return _parse_old_mission(doc, path, notes)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(path, _line_of(doc, 1), 'not a QGroundControl plan (fileType must be "Plan")')
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(path, _line_of(doc, 1), 'missing "mission" object')
    home_pos = mission.get("plannedHomePosition")
    if (
        not isinstance(home_pos, list)
        or len(home_pos) != 3
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in home_pos)
    ):
        raise MissionFileError(
            path, _line_of(mission, None), "mission.plannedHomePosition must be [lat, lon, alt_amsl] numbers"
        )
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(path, _line_of(mission, None), "mission.items must be a list")
    items = [_home_item(path, _line_of(mission, None), home_pos)]
    jump_ids: dict[int, int] = {}
    for index, raw in enumerate(raw_items):
        items.extend(_plan_entry(path, f"mission.items[{index}]", raw, len(items), jump_ids, notes))
    items = _resolve_jumps(path, items, jump_ids)
    record = doc.get(PLAN_PROVENANCE_KEY)
    fence = _parse_fence(path, doc.get("geoFence"))
    rally = _parse_rally(path, doc.get("rallyPoints"))
    return MissionFile(
        Mission(tuple(items), provenance=record if provenance.is_record(record) else None),
        fence,
        rally,
        tuple(notes),
        vehicle_kind(mission.get("vehicleType")),
    )


def _home_item(path: Path, line: int | None, home_pos: list[Any]) -> MissionItem:
    return MissionItem(
        0,
        FRAME_GLOBAL,
        CMD_NAV_WAYPOINT,
        1,
        1,
        0.0,
        0.0,
        0.0,
        0.0,
        _degrees_e7(path, line, "home latitude", home_pos[0]),
        _degrees_e7(path, line, "home longitude", home_pos[1]),
        float(home_pos[2]),
    )


def _resolve_jumps(path: Path, items: list[MissionItem], jump_ids: dict[int, int]) -> list[MissionItem]:
    """DO_JUMP param1 is a doJumpId in .plan files and a seq on the wire."""
    out = list(items)
    for i, item in enumerate(out):
        if item.command == CMD_DO_JUMP and not math.isnan(item.param1):
            target = jump_ids.get(int(item.param1)) if math.isfinite(item.param1) else None
            if target is None:
                raise MissionFileError(
                    path, None, f"mission.items: DO_JUMP at seq {i} targets unknown doJumpId {item.param1:g}"
                )
            out[i] = dataclasses.replace(item, param1=float(target))
    return out


COMPLEX_ITEMS_WITH_STORED_ITEMS = ("survey", "CorridorScan", "StructureScan")


def _plan_entry(
    path: Path, where: str, raw: Any, seq: int, jump_ids: dict[int, int], notes: list[str]
) -> list[MissionItem]:
    """The mission items of one .plan entry: a SimpleItem, or a complex item's stored items."""
    line = _line_of(raw, None)
    if not isinstance(raw, dict):
        raise MissionFileError(path, line, f"{where}: expected an object")
    kind = raw.get("type")
    if kind == "SimpleItem":
        return [_plan_item(path, where, raw, seq, jump_ids, notes)]
    if kind == "ComplexItem":
        name = raw.get("complexItemType")
        stored = (
            raw.get("TransectStyleComplexItem", {}).get("Items")
            if isinstance(raw.get("TransectStyleComplexItem"), dict)
            else raw.get("Items")
        )
        if isinstance(stored, list) and stored:
            out: list[MissionItem] = []
            for k, inner in enumerate(stored):
                out.extend(_plan_entry(path, f"{where}.Items[{k}]", inner, seq + len(out), jump_ids, notes))
            where_line = f"{path}:{line}" if line is not None else str(path)
            notes.append(f"{where_line}: note: {where}: {name} flown through the {len(out)} items it stores")
            return out
        raise MissionFileError(
            path,
            line,
            f"{where}: complex item '{name}' stores no mission items here; open the plan in QGroundControl and "
            "save it again (it writes them), or convert it to waypoints",
        )
    name = raw.get("complexItemType", kind)
    raise MissionFileError(path, line, f"{where}: item type '{name}' not supported (SimpleItem or ComplexItem)")


def _plan_item(
    path: Path, where: str, raw: dict[str, Any], seq: int, jump_ids: dict[int, int], notes: list[str]
) -> MissionItem:
    line = _line_of(raw, None)
    try:
        command = raw["command"]
        frame = raw["frame"]
        if not isinstance(command, int) or not isinstance(frame, int) or isinstance(command, bool):
            raise TypeError("command and frame must be integers")
        params = raw.get("params")
        if "coordinate" in raw and isinstance(params, list) and len(params) == 4:  # older QGC mission format
            coordinate = raw["coordinate"]
            if not isinstance(coordinate, list) or len(coordinate) != 3:
                raise TypeError("coordinate must be [lat, lon, alt]")
            params = params + coordinate
        if not isinstance(params, list) or len(params) != 7:
            raise TypeError("params must be a list of 7 numbers or nulls")
        values = [_plan_number(v) for v in params]
        autocontinue = raw.get("autoContinue", True)
        if not isinstance(autocontinue, bool):
            raise TypeError("autoContinue must be true or false")
        jump_id = raw.get("doJumpId", seq)
        if not isinstance(jump_id, int) or isinstance(jump_id, bool):
            raise TypeError("doJumpId must be an integer")
    except KeyError as exc:
        raise MissionFileError(path, line, f"{where}: missing key {exc}") from None
    except TypeError as exc:
        raise MissionFileError(path, line, f"{where}: {exc}") from None
    x, y = _xy_to_int(path, line, frame, command, values[4], values[5], "plan", notes, seq)
    jump_ids[jump_id] = seq
    return MissionItem(
        seq,
        frame,
        command,
        0,
        int(autocontinue),
        values[0],
        values[1],
        values[2],
        values[3],
        x,
        y,
        values[6],
        MISSION_TYPE_MISSION,
    )


def _parse_old_mission(doc: dict[str, Any], path: Path, notes: list[str]) -> MissionFile:
    """QGroundControl's JSON before .plan (``test/MissionManager/OldFileFormat.mission``): ``{"items": [{"command",
    "frame", "coordinate": [lat, lon, alt], "params": [p1..p4] (or "param1".."param4"), "autoContinue",
    "doJumpId" (or "id")}], "plannedHomePosition": [lat, lon, alt] (or {"coordinate": [...]}),
    "complexItems": [...]}``."""
    home = doc.get("plannedHomePosition")
    coordinate = home.get("coordinate") if isinstance(home, dict) else home
    if not (isinstance(coordinate, list) and len(coordinate) == 3):
        raise MissionFileError(
            path, _line_of(doc, 1), "old QGroundControl .mission: plannedHomePosition is not [lat, lon, alt]"
        )
    if doc.get("complexItems"):
        raise MissionFileError(
            path, _line_of(doc, 1), "old QGroundControl .mission with complex (survey) items: not read; "
            "open it in QGroundControl and save it as a .plan"
        )  # fmt: skip
    raw_items = doc.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(path, _line_of(doc, 1), "old QGroundControl .mission: items must be a list")
    items = [_home_item(path, _line_of(doc, None), coordinate)]
    jump_ids: dict[int, int] = {}
    for index, raw in enumerate(raw_items):
        where = f"items[{index}]"
        if not isinstance(raw, dict):
            raise MissionFileError(path, None, f"{where}: expected an object")
        entry = _LineDict(raw)
        entry.line = _line_of(raw, None)
        if "params" not in raw:
            entry["params"] = [raw.get(f"param{k}", 0) for k in range(1, 5)]
        entry.setdefault("doJumpId", raw.get("id", len(items)))
        items.append(_plan_item(path, where, entry, len(items), jump_ids, notes))
    notes.append(f"{path}: note: read as QGroundControl's old .mission format")
    return MissionFile(Mission(tuple(_resolve_jumps(path, items, jump_ids))), notes=tuple(notes))


def _latlon(path: Path, line: int | None, where: str, value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, list)
        or len(value) < 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value[:2])
        or not (-90 <= value[0] <= 90 and -180 <= value[1] <= 180)
    ):
        raise MissionFileError(path, line, f"{where}: expected [latitude, longitude] in range")
    return float(value[0]), float(value[1])


def _parse_fence(path: Path, raw: Any) -> Fence:
    """A .plan geoFence: version 2 ``polygons`` [{inclusion, polygon: [[lat, lon], ...]}] and ``circles``
    [{inclusion, circle: {center, radius}}]; version 1's single ``polygon`` is an inclusion polygon."""
    if raw is None:
        return Fence()
    line = _line_of(raw, None)
    if not isinstance(raw, dict):
        raise MissionFileError(path, line, "geoFence must be an object")
    polygons = []
    entries = raw.get("polygons", [])
    if isinstance(raw.get("polygon"), list) and raw["polygon"]:
        entries = [*entries, {"inclusion": True, "polygon": raw["polygon"]}]
    if not isinstance(entries, list):
        raise MissionFileError(path, line, "geoFence.polygons must be a list")
    for k, entry in enumerate(entries):
        where = f"geoFence.polygons[{k}]"
        pl = _line_of(entry, line)
        vertices = entry.get("polygon") if isinstance(entry, dict) else None
        if not isinstance(vertices, list) or len(vertices) < 3:
            raise MissionFileError(path, pl, f"{where}: a polygon needs at least 3 [lat, lon] vertices")
        inclusion = entry.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise MissionFileError(path, pl, f"{where}: inclusion must be true or false")
        polygons.append(Polygon(tuple(_latlon(path, pl, where, v) for v in vertices), inclusion))
    circles = []
    entries = raw.get("circles", [])
    if not isinstance(entries, list):
        raise MissionFileError(path, line, "geoFence.circles must be a list")
    for k, entry in enumerate(entries):
        where = f"geoFence.circles[{k}]"
        cl = _line_of(entry, line)
        circle = entry.get("circle") if isinstance(entry, dict) else None
        radius = circle.get("radius") if isinstance(circle, dict) else None
        if not (
            isinstance(radius, (int, float)) and not isinstance(radius, bool) and math.isfinite(radius) and radius > 0
        ):
            raise MissionFileError(path, cl, f"{where}: circle.radius must be a number > 0 (metres)")
        assert isinstance(circle, dict)  # the radius was read from it
        lat, lon = _latlon(path, cl, where, circle.get("center"))
        inclusion = entry.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise MissionFileError(path, cl, f"{where}: inclusion must be true or false")
        circles.append(Circle(lat, lon, float(radius), inclusion))
    return Fence(tuple(polygons), tuple(circles))


def _parse_rally(path: Path, raw: Any) -> tuple[RallyPoint, ...]:
    """A .plan rallyPoints: ``points`` [[lat, lon, alt above home], ...]."""
    if raw is None:
        return ()
    line = _line_of(raw, None)
    points = raw.get("points", []) if isinstance(raw, dict) else None
    if not isinstance(points, list):
        raise MissionFileError(path, line, "rallyPoints.points must be a list")
    out = []
    for k, point in enumerate(points):
        where = f"rallyPoints.points[{k}]"
        lat, lon = _latlon(path, line, where, point)
        alt = point[2] if len(point) > 2 else None
        if not (isinstance(alt, (int, float)) and not isinstance(alt, bool) and math.isfinite(alt)):
            raise MissionFileError(path, line, f"{where}: expected [latitude, longitude, altitude]")
        out.append(RallyPoint(lat, lon, float(alt)))
    return tuple(out)


# ---------------------------------------------------------------------------------------------- entry points


def mission_format_for(path: str | os.PathLike[str]) -> str:
    """'wpl' or 'plan' from the file extension, or MissionFileError."""
    suffix = Path(path).suffix.lower()
    if suffix in WPL_EXTENSIONS:
        return "wpl"
    if suffix in PLAN_EXTENSIONS:
        return "plan"
    if suffix in OLD_MISSION_EXTENSIONS:
        raise MissionFileError(path, None, "QGroundControl's old .mission format is read, not written (use .plan)")
    raise MissionFileError(path, None, f"unknown mission file extension '{suffix}' (use .waypoints, .txt or .plan)")


def write_mission(
    path: str | os.PathLike[str], mission: Mission, fence: Fence = Fence(), rally: tuple[RallyPoint, ...] = ()
) -> list[str]:
    """Write a mission atomically, QGC WPL 110 for .waypoints/.txt, QGroundControl JSON for .plan (with
    ``fence`` and ``rally``). Returns notes (a fence or rally points a .waypoints file cannot hold); OutputError
    when the file cannot be written."""
    target = Path(path)
    fmt = mission_format_for(target)
    if len(mission) == 0:
        raise MissionFileError(target, None, "refusing to write an empty mission (item 0 must be home)")
    notes = []
    try:
        text = format_wpl(mission) if fmt == "wpl" else format_plan(mission, fence, rally)
    except ValueError as exc:
        raise MissionFileError(target, None, str(exc)) from None
    if fmt == "wpl" and (not fence.empty or rally):
        notes.append(f"{target}: note: a QGC WPL file holds the mission only; the fence and rally points need .plan")
    atomic_write_text(target, text)  # OutputError (PATH: cannot write: REASON) when the disk refuses it
    return notes


def read_mission_file(path: str | os.PathLike[str]) -> MissionFile:
    """Read a QGC WPL 110, .plan or old .mission file (detected from its content), or raise MissionFileError."""
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8-sig")  # a byte-order mark, as Windows editors write it, is no text
    except UnicodeDecodeError as exc:
        raise MissionFileError(source, None, f"not a text file ({exc.reason})") from None
    except OSError as exc:
        raise MissionFileError(source, None, f"cannot read: {exc.strerror or exc}") from None
    if text.lstrip().startswith("{"):
        return parse_plan_file(text, source)
    notes: list[str] = []
    mission = parse_wpl(text, source, notes)
    return MissionFile(mission, notes=tuple(notes))


def read_mission(path: str | os.PathLike[str]) -> Mission:
    """The mission of a mission file (:func:`read_mission_file` has its fence, rally points and notes too)."""
    return read_mission_file(path).mission
