"""3-D demonstrations from CSV: ``t,x,y,z,yaw[,roll,pitch][,vx,vy,vz,yaw_rate]``.

Frames and units: ``t`` seconds (any origin, strictly increasing, any rate); ``x`` metres **north**, ``y`` metres
**east**, ``z`` metres **up** of home (the take-off point); ``yaw`` radians from north toward east (wrapped or
not); ``roll``, ``pitch`` radians (ZYX Euler, as MAVLink ATTITUDE), optional and together; ``vx, vy, vz``
metres per second along north, east, up and ``yaw_rate`` radians per second, optional and all four together
(estimated by smoothed differentiation when absent). A header row names the columns in any order, any case;
blank lines, lines starting with ``#``, other columns, quotes around fields and trailing commas are ignored. A CSV is one demonstration (no arming, no home).

Every problem is a :class:`~groundstation.ingest.errors.DemoFormatError` naming the file and line
(:mod:`~groundstation.ingest.csvtable`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from groundstation.frames import FRAME_3D
from groundstation.ingest.csvtable import Columns, parse_table, read_text
from groundstation.ingest.track import RawTrack

POSE_COLUMNS = ("t", "x", "y", "z", "yaw")
ATTITUDE_COLUMNS = ("roll", "pitch")
RATE_COLUMNS = ("vx", "vy", "vz", "yaw_rate")
COLUMNS_3D = Columns(
    required=POSE_COLUMNS, groups=(ATTITUDE_COLUMNS, RATE_COLUMNS), needs="a 3-D CSV needs t,x,y,z,yaw"
)


def parse_csv3d_text(text: str, source: str) -> RawTrack:
    """Parse 3-D demonstration CSV text; ``source`` names it in error messages."""
    col = parse_table(text, source, COLUMNS_3D).columns
    vel = None
    if "vx" in col:
        vel = np.column_stack([col[c] for c in RATE_COLUMNS])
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
    return parse_csv3d_text(read_text(path), str(Path(path)))
