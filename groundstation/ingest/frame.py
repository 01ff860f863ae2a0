"""Which frame a demonstration file is learned in: planar (east, up, roll) or 3-D (north, east, up, yaw).

Without a choice (``gcs learn`` without ``--frame``):

* a CSV is 3-D when its header names ``x`` and ``yaw`` (``t,x,y,z,yaw``), else planar (``t,y,z,theta``, the
  planar format, learned exactly as before);
* a DataFlash ``.bin`` (or text ``.log``) or a PX4 ``.ulg`` is 3-D (the planar learner reads only CSV and ``.tlog``);
* a ``.tlog`` is planar when its horizontal track stays on the east axis, as a planar vehicle's does (north
  always 0): the RMS spread of its north coordinate is at most :data:`LINE_RATIO` of the east one, or at most
  the wander of its position source about a line (:data:`ACROSS_MIN_M` for GPS, :data:`LOCAL_ACROSS_MIN_M`
  for a local frame: motion capture, visual odometry). Anything else is 3-D: a small indoor square, a line
  flown north-south or at an angle (the planar learner reads east only, so it would lose the north part).
  A ``.tlog`` the 3-D reader cannot read (no position messages it knows, e.g. a motion-capture
  ``ATT_POS_MOCAP`` recording) is left to the planar reader, as before (if that refuses it too, its reason is
  given first and the 3-D reader's after it).

The streams read for the decision are kept in the :class:`FrameChoice`, so a 3-D log is read once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groundstation.frames import FRAME_3D, PLANAR, Frame, frame_named
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.flights import log_kind, read_log_streams
from groundstation.ingest.logstreams import GLOBAL, LogStreams
from vehicle_sim.protocol.geodesy import Home, offsets_from_home_m

LINE_RATIO = 0.05
"""North over east RMS spread under which a horizontal track stays on the east axis."""
ACROSS_MIN_M = 2.5
"""... or a north RMS spread under this for a GPS track (a GPS track wanders about a metre)."""
LOCAL_ACROSS_MIN_M = 0.25
"""... and under this for a track in a local frame (motion capture and odometry wander centimetres)."""
KIND_NAMES = {"dataflash": "a DataFlash log", "dataflash_text": "a text DataFlash log", "ulog": "a PX4 ULog"}


@dataclass(frozen=True)
class FrameChoice:
    """The learner chosen for one file, its format, and the 3-D streams when they were read to decide."""

    frame: Frame
    kind: str
    streams: LogStreams | None = None
    refusal_3d: DemoFormatError | None = None
    """Why the 3-D reader could not read a ``.tlog`` left to the planar one (reported if that fails too)."""


def stays_on_the_east_axis(
    north_east_m: np.ndarray, ratio: float = LINE_RATIO, across_min_m: float = ACROSS_MIN_M
) -> bool:
    """True when the north coordinate's RMS spread is at most ``ratio`` of the east one's or at most
    ``across_min_m`` (the planar learner's plane: east and up)."""
    ne = north_east_m[np.all(np.isfinite(north_east_m), axis=1)]
    if ne.shape[0] < 2:
        return True
    north, east = (float(np.sqrt(np.mean((c - c.mean()) ** 2))) for c in ne.T)
    return north <= ratio * east or north <= across_min_m


def streams_north_east_m(streams: LogStreams) -> np.ndarray:
    """(M, 2) north, east metres of every position sample of a log (global ones about the first)."""
    v = streams.position.values
    if v.shape[0] == 0:
        return np.empty((0, 2))
    if streams.position_frame != GLOBAL:
        return v[:, :2]
    north, east = offsets_from_home_m(v[:, 0], v[:, 1], Home(float(v[0, 0]), float(v[0, 1]), float(v[0, 2])))
    return np.column_stack([north, east])


def csv_is_planar(path: Path) -> bool:
    """True unless a CSV's header names ``x`` and ``yaw`` (the 3-D ``t,x,y,z,yaw`` format)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            for line in f:
                text = line.strip()
                if text and not text.startswith("#"):
                    names = {c.strip().lower() for c in text.split(",")}
                    return not {"x", "yaw"} <= names
    except OSError as exc:
        raise DemoFormatError(path, None, f"cannot read file: {exc.strerror or exc}") from exc
    return True  # empty: the planar reader says so, as before


def choose_frame(path: str | Path, requested: str | Frame | None = None) -> FrameChoice:
    """The frame for ``path``: ``requested`` if given (checked against the format), else the module's rule."""
    path = Path(path)
    kind = log_kind(path)
    if isinstance(requested, str):
        requested = frame_named(requested)
    if kind in KIND_NAMES:
        if requested is PLANAR:
            raise DemoFormatError(
                path,
                None,
                f"{KIND_NAMES[kind]} is learned in 3-D only (--frame planar reads a planar CSV t,y,z,theta or a .tlog)",
            )
        return FrameChoice(FRAME_3D, kind)
    if requested is not None:
        return FrameChoice(requested, kind)
    if kind == "csv":
        return FrameChoice(PLANAR if csv_is_planar(path) else FRAME_3D, kind)
    try:
        streams = read_log_streams(path, kind)
    except DemoFormatError as exc:
        return FrameChoice(PLANAR, kind, refusal_3d=exc)
    allowance_m = ACROSS_MIN_M if streams.position_frame == GLOBAL else LOCAL_ACROSS_MIN_M
    if stays_on_the_east_axis(streams_north_east_m(streams), across_min_m=allowance_m):
        return FrameChoice(PLANAR, kind)
    return FrameChoice(FRAME_3D, kind, streams)
