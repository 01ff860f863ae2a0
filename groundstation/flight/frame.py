"""Planar or 3-D: which learner and which bundled vehicle a ``gcs fly`` input needs (``--frame auto``).

* a CSV: by its header, ``t,x,y,z,yaw`` (3-D, docs/learning3d.md) or ``t,y,z,theta`` (planar);
* a DataFlash ``.bin`` or PX4 ``.ulg``: 3-D (only the 3-D readers read them);
* a ``.tlog``: 3-D when the 3-D reader finds a flight whose horizontal track does not stay on one line (its
  spread across its main direction, the RMS of the centred north/east track along the second singular vector,
  above :data:`LINE_RATIO` of the spread along it and above :data:`ACROSS_MIN_M`, more than a GPS wanders),
  else planar (the planar SITL's logs, the arena demonstrations);
* a mission file: 3-D when a located item lies more than :data:`NORTH_TOLERANCE_M` off the planar vehicle's
  east axis through home.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from groundstation.ingest.demonstration import DemoFormatError
from groundstation.mission.items import Mission, mission_to_planar

PLANAR, THREE_D = "planar", "3d"
FRAMES = (PLANAR, THREE_D)
LINE_RATIO = 0.05
"""A track whose spread across its main direction is under this fraction of the spread along it stays on a line."""
ACROSS_MIN_M = 2.5
"""... or under this many metres (RMS; a GPS track wanders about a metre)."""
NORTH_TOLERANCE_M = 1.0
"""The planar vehicle refuses locations further than this off its axis."""


def off_a_line(north_east_m: np.ndarray) -> bool:
    """Whether a horizontal track ``(N, 2)`` leaves the line through it (module docstring)."""
    n = north_east_m.shape[0]
    if n < 3:
        return False
    rms = np.linalg.svd(north_east_m - north_east_m.mean(axis=0), compute_uv=False) / np.sqrt(n)
    return bool(rms[1] > LINE_RATIO * rms[0] and rms[1] > ACROSS_MIN_M)


def _csv_header(path: Path) -> list[str]:
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            text = line.strip()
            if text and not text.startswith("#"):
                return [c.strip().lower() for c in text.split(",")]
    return []


def demo_frame(path: Path) -> str:
    """PLANAR or THREE_D for a demonstration file (module docstring); unreadable files are the learner's to refuse."""
    from groundstation.ingest.flights3d import load_flights_3d, log_kind

    kind = log_kind(path)
    if kind in ("ulog", "dataflash"):
        return THREE_D
    if kind == "csv":
        header = _csv_header(path)
        return THREE_D if "x" in header and "yaw" in header else PLANAR
    try:
        flights = load_flights_3d(path)
    except DemoFormatError:
        return PLANAR
    return THREE_D if any(off_a_line(f.pose[:, :2]) for f in flights) else PLANAR


def mission_frame(mission: Mission) -> str:
    """THREE_D when a located item is off the planar vehicle's axis, else PLANAR."""
    off = any(abs(p.north_m) > NORTH_TOLERANCE_M for p in mission_to_planar(mission))
    return THREE_D if off else PLANAR
