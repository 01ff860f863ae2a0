"""3-D demonstrations from CSV: ``t,x,y,z,yaw[,roll,pitch][,vx,vy,vz,yaw_rate]``.

Frames and units: ``t`` seconds (any origin, strictly increasing, any rate); ``x`` metres **north**, ``y`` metres
**east**, ``z`` metres **up** of home (the take-off point); ``yaw`` radians from north toward east (wrapped or
not); ``roll``, ``pitch`` radians (ZYX Euler, as MAVLink ATTITUDE), optional and together; ``vx, vy, vz``
metres per second along north, east, up and ``yaw_rate`` radians per second, optional and all four together
(estimated by smoothed differentiation when absent). A header row names the columns in any order, any case;
blank lines, lines starting with ``#``, other columns, quotes around fields and trailing commas are ignored. A CSV is one demonstration (no arming, no home).

Every problem is a :class:`~groundstation.ingest.planar.DemoFormatError` naming the file and line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from groundstation.frames import FRAME_3D
from groundstation.ingest.errors import MIN_SAMPLES, DemoFormatError
from groundstation.ingest.planar import split_fields
from groundstation.ingest.track import RawTrack

POSE_COLUMNS = ("t", "x", "y", "z", "yaw")
ATTITUDE_COLUMNS = ("roll", "pitch")
RATE_COLUMNS = ("vx", "vy", "vz", "yaw_rate")
KNOWN_COLUMNS = POSE_COLUMNS + ATTITUDE_COLUMNS + RATE_COLUMNS


def _check_header(names: list[str], source: str, line: int) -> None:
    missing = [c for c in POSE_COLUMNS if c not in names]
    if missing:
        raise DemoFormatError(source, line, f"missing column(s) {', '.join(missing)}; a 3-D CSV needs t,x,y,z,yaw")
    for group in (ATTITUDE_COLUMNS, RATE_COLUMNS):
        present = [c for c in group if c in names]
        if present and len(present) != len(group):
            raise DemoFormatError(source, line, f"columns {','.join(group)} must be given together (or not at all)")
    dupes = sorted({c for c in names if names.count(c) > 1})
    if dupes:
        raise DemoFormatError(source, line, f"duplicate column(s) {', '.join(dupes)}")


def _value(text: str, column: str, source: str, line: int) -> float:
    try:
        v = float(text)
    except ValueError:
        raise DemoFormatError(source, line, f"non-numeric value {text!r} in column {column!r}") from None
    if not np.isfinite(v):
        raise DemoFormatError(source, line, f"non-finite value {text!r} in column {column!r}")
    return v


def parse_csv3d_text(text: str, source: str) -> RawTrack:
    """Parse 3-D demonstration CSV text; ``source`` names it in error messages."""
    names: list[str] | None = None
    header_line = 0
    rows: list[list[float]] = []
    lines: list[int] = []
    used: list[int] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = split_fields(stripped)
        if names is None:
            names, header_line = [f.lower() for f in fields], number
            _check_header(names, source, number)
            used = [k for k, c in enumerate(names) if c in KNOWN_COLUMNS]  # other columns are not read
        elif len(fields) != len(names):
            raise DemoFormatError(source, number, f"expected {len(names)} fields, found {len(fields)}")
        else:
            rows.append([_value(fields[k], names[k], source, number) for k in used])
            lines.append(number)
    if names is None:
        raise DemoFormatError(source, None, "file is empty")
    if len(rows) < MIN_SAMPLES:
        raise DemoFormatError(source, header_line, f"only {len(rows)} samples; at least {MIN_SAMPLES} are needed")
    values = np.array(rows)
    col = {names[k]: values[:, j] for j, k in enumerate(used)}
    back = np.flatnonzero(np.diff(col["t"]) <= 0)
    if back.size:
        r = int(back[0]) + 1
        raise DemoFormatError(
            source, lines[r], f"time does not increase ({col['t'][r - 1]:g} s then {col['t'][r]:g} s)"
        )
    vel = None
    if "vx" in col or "yaw_rate" in col:  # NaN where a rate is not in the file: derived from the poses
        vel = np.full((values.shape[0], 4), np.nan)
        if "vx" in col:
            vel[:, :3] = np.column_stack([col[c] for c in RATE_COLUMNS[:3]])
        if "yaw_rate" in col:
            vel[:, 3] = col["yaw_rate"]
    return RawTrack(
        t_s=col["t"],
        pose=np.column_stack([col[c] for c in POSE_COLUMNS[1:]]),
        vel=vel,
        source=source,
        roll_pitch=np.column_stack([col[c] for c in ATTITUDE_COLUMNS]) if "roll" in col else None,
        frame=FRAME_3D,
    )


def read_csv3d(path: str | Path) -> RawTrack:
    """Read and check a 3-D demonstration CSV file (see the module docstring)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DemoFormatError(path, None, f"cannot read file: {exc.strerror or exc}") from exc
    if b"\x00" in data[:65536]:
        raise DemoFormatError(path, None, "binary file, not a CSV demonstration")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DemoFormatError(path, data[: exc.start].count(b"\n") + 1, "not UTF-8 text") from exc
    return parse_csv3d_text(text, str(path))
