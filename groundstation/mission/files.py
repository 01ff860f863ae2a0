"""Mission files: QGC WPL 110 (.waypoints/.txt, MAVProxy wp load/save) and QGroundControl .plan JSON.

Writing is atomic (temp file + os.replace) and picks the format by extension; reading detects it from the
content. Our own files round-trip exactly: lat/lon carry 9 decimals (see _format_scaled) and params use Python's
shortest round-trip float repr. Errors are MissionFileError, one line, "file:line: problem".
"""

from __future__ import annotations

import bisect
import json
import json.decoder
import json.scanner
import math
import os
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.atomic_file import atomic_write_text
from groundstation.mission import provenance
from groundstation.mission.items import Mission
from vehicle_sim.protocol.geodesy import E7, INT32_MAX, INT32_MIN
from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_DO_JUMP,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_MISSION,
    FRAMES_AMSL,
    FRAMES_LOCAL_1E4,
    MISSION_TYPE_MISSION,
    MissionItem,
    command_has_location,
)

WPL_HEADER = "QGC WPL 110"
WPL_EXTENSIONS = frozenset({".waypoints", ".txt"})
PLAN_EXTENSIONS = frozenset({".plan"})

QGC_ALTITUDE_MODE_RELATIVE = 1
QGC_ALTITUDE_MODE_ABSOLUTE = 2
QGC_DEFAULT_CRUISE_SPEED_M_S = 15.0
QGC_DEFAULT_HOVER_SPEED_M_S = 5.0
GROUND_STATION_NAME = "bnirl-gcs"
PLAN_PROVENANCE_KEY = "bnirl"
"""Top-level .plan key of the provenance record (QGroundControl ignores keys it does not know)."""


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


def parse_wpl(text: str, path: Path) -> Mission:
    """Parse QGC WPL 110 text (MAVProxy/Mission Planner/QGC dialects: %f fields, '#' comments, cmd 0 home), or
    the older QGC WPL 100 (13 columns, its own action numbers) that pymavlink also reads."""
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
            raise MissionFileError(path, line_no, f"index {seq} out of order (expected {len(items)})")
        if seq == 0 and command == 0:
            command = CMD_NAV_WAYPOINT  # Mission Planner writes the home row with command 0
        x, y = _xy_to_int(path, line_no, frame, command, x_value, y_value, "wpl")
        items.append(MissionItem(seq, frame, command, current, autocontinue, *params, x, y, z, MISSION_TYPE_MISSION))
    if not items:
        raise MissionFileError(path, len(lines), "no mission items after the header")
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
    path: Path, line: int | None, frame: int, command: int, x_value: float, y_value: float, fmt: str
) -> tuple[int, int]:
    if not (math.isfinite(x_value) and math.isfinite(y_value)):
        raise MissionFileError(path, line, f"x/y {x_value}, {y_value} must be finite")
    scale = _scale_xy(frame, command, fmt)
    if scale is None:
        if not (float(x_value).is_integer() and float(y_value).is_integer()):
            raise MissionFileError(
                path, line, f"x/y {x_value}, {y_value} must be integers for command {command} (no location)"
            )
        x, y = int(x_value), int(y_value)
    else:
        x, y = _parse_scaled(x_value, scale), _parse_scaled(y_value, scale)
    return _check_int32(path, line, "x", x), _check_int32(path, line, "y", y)


# ---------------------------------------------------------------------------------------------- QGC .plan


class _LineDict(dict):  # type: ignore[type-arg]
    """A JSON object that remembers the line it started on (for error messages)."""

    line: int | None = None


def _loads_with_lines(text: str) -> Any:
    """json.loads whose objects are _LineDicts carrying their starting line number."""
    newlines = [i for i, ch in enumerate(text) if ch == "\n"]
    decoder = json.JSONDecoder()

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None):  # noqa: ANN001
        _, start = s_and_end
        obj, end = json.decoder.JSONObject(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo)
        wrapped = _LineDict(obj)
        wrapped.line = bisect.bisect_left(newlines, start) + 1
        return wrapped, end

    decoder.parse_object = parse_object  # type: ignore[assignment]
    decoder.scan_once = json.scanner.py_make_scanner(decoder)  # type: ignore[assignment]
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


def format_plan(mission: Mission) -> str:
    """Text of a QGroundControl .plan file; home (item 0) goes to plannedHomePosition, the rest to items."""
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
        scale = _scale_xy(item.frame, item.command, "plan")
        x: float | int = item.x if scale is None else item.x / scale
        y: float | int = item.y if scale is None else item.y / scale
        entry: dict[str, Any] = {
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": item.seq,
            "frame": item.frame,
            "params": [_json_float(p) for p in item.params] + [x, y, _json_float(item.z)],
            "type": "SimpleItem",
        }
        if scale is not None:
            entry["AMSLAltAboveTerrain"] = None
            entry["Altitude"] = _json_float(item.z)
            entry["AltitudeMode"] = (
                QGC_ALTITUDE_MODE_ABSOLUTE if item.frame in FRAMES_AMSL else QGC_ALTITUDE_MODE_RELATIVE
            )
        if item.command == CMD_DO_CHANGE_SPEED and item.param2 > 0 and cruise_speed == QGC_DEFAULT_CRUISE_SPEED_M_S:
            cruise_speed = item.param2
        items.append(entry)
    document = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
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
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    if mission.provenance is not None:
        document[PLAN_PROVENANCE_KEY] = mission.provenance
    return json.dumps(document, indent=4, allow_nan=False) + "\n"


def _line_of(obj: Any, default: int | None) -> int | None:
    return getattr(obj, "line", None) or default


def parse_plan(text: str, path: Path) -> Mission:
    """Parse a QGroundControl .plan (SimpleItems; null params are NaN; frame 3 items; plannedHomePosition)."""
    try:
        doc = _loads_with_lines(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(path, exc.lineno, f"invalid JSON: {exc.msg}") from None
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
    home = MissionItem(
        0,
        FRAME_GLOBAL,
        CMD_NAV_WAYPOINT,
        1,
        1,
        0.0,
        0.0,
        0.0,
        0.0,
        _degrees_e7(path, _line_of(mission, None), "home latitude", home_pos[0]),
        _degrees_e7(path, _line_of(mission, None), "home longitude", home_pos[1]),
        float(home_pos[2]),
    )
    items = [home]
    jump_ids: dict[int, int] = {}
    for index, raw in enumerate(raw_items):
        items.append(_plan_item(path, index, raw, len(items), jump_ids))
    # DO_JUMP param1 is a doJumpId in .plan files and a seq on the wire.
    for i, item in enumerate(items):
        if item.command == CMD_DO_JUMP and not math.isnan(item.param1):
            target = jump_ids.get(int(item.param1))
            if target is None:
                raise MissionFileError(
                    path, None, f"mission.items: DO_JUMP at seq {i} targets unknown doJumpId {item.param1:g}"
                )
            items[i] = MissionItem(
                item.seq,
                item.frame,
                item.command,
                item.current,
                item.autocontinue,
                float(target),
                item.param2,
                item.param3,
                item.param4,
                item.x,
                item.y,
                item.z,
                item.mission_type,
            )
    record = doc.get(PLAN_PROVENANCE_KEY)
    return Mission(tuple(items), provenance=record if provenance.is_record(record) else None)


def _plan_item(path: Path, index: int, raw: Any, seq: int, jump_ids: dict[int, int]) -> MissionItem:
    where = f"mission.items[{index}]"
    line = _line_of(raw, None)
    if not isinstance(raw, dict):
        raise MissionFileError(path, line, f"{where}: expected an object")
    kind = raw.get("type")
    if kind != "SimpleItem":
        name = raw.get("complexItemType", kind)
        raise MissionFileError(
            path,
            line,
            f"{where}: item type '{name}' not supported (only SimpleItem; "
            "convert complex items to waypoints in QGroundControl)",
        )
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
    x, y = _xy_to_int(path, line, frame, command, values[4], values[5], "plan")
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


# ---------------------------------------------------------------------------------------------- entry points


def mission_format_for(path: str | os.PathLike[str]) -> str:
    """'wpl' or 'plan' from the file extension, or MissionFileError."""
    suffix = Path(path).suffix.lower()
    if suffix in WPL_EXTENSIONS:
        return "wpl"
    if suffix in PLAN_EXTENSIONS:
        return "plan"
    raise MissionFileError(path, None, f"unknown mission file extension '{suffix}' (use .waypoints, .txt or .plan)")


def write_mission(path: str | os.PathLike[str], mission: Mission) -> None:
    """Write a mission atomically, QGC WPL 110 for .waypoints/.txt, QGroundControl JSON for .plan."""
    target = Path(path)
    fmt = mission_format_for(target)
    if len(mission) == 0:
        raise MissionFileError(target, None, "refusing to write an empty mission (item 0 must be home)")
    try:
        text = format_wpl(mission) if fmt == "wpl" else format_plan(mission)
    except ValueError as exc:
        raise MissionFileError(target, None, str(exc)) from None
    try:
        atomic_write_text(target, text)
    except OSError as exc:
        raise MissionFileError(target, None, f"cannot write: {exc.strerror or exc}") from None


def read_mission(path: str | os.PathLike[str]) -> Mission:
    """Read a QGC WPL 110 or .plan file (detected from its content), or raise MissionFileError."""
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8-sig")  # a byte-order mark, as Windows editors write it, is no text
    except UnicodeDecodeError as exc:
        raise MissionFileError(source, None, f"not a text file ({exc.reason})") from None
    except OSError as exc:
        raise MissionFileError(source, None, f"cannot read: {exc.strerror or exc}") from None
    if text.lstrip().startswith("{"):
        return parse_plan(text, source)
    return parse_wpl(text, source)
