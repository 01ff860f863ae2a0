"""The two frames the ground station learns and flies in, each described once.

A frame names the columns of a pose (what a demonstration, a candidate and a subgoal hold), which of them is an
angle, how they map onto the world (metres north, east, up of home; roll and yaw), the groups of columns that
are measured together (candidate cells and merge tolerances are per group), and the defaults that are facts
of the frame's scale rather than of the learner: the candidate grid and the tolerances of the post-processing.

* ``planar``: ``(y, z, theta)``, metres east and up of home and roll about north (the brief's planar frame);
  the vehicle flies on the east axis (north 0). Indoor, hand-carried scale: 5 cm cells, 15 cm merges, learned
  at 20 Hz (the paper's rate) after a 0.25 s smoothing.
* ``3d``: ``(x, y, z, yaw)``, metres north, east and up of home and heading from north toward east. Outdoor
  flight scale: 2 m / 1 m cells, subgoals 8 m / 2.5 m apart merge; learned at 5 Hz (a metre between samples at
  5 m/s) after a 1 s smoothing (a GPS track's metre-scale jitter), tracks split at gaps over 3 s.

Everything that differs per frame beyond this data (controller, mission encoder, report, recorder, bundled
vehicle) is named by the frame's profile (:mod:`groundstation.profiles`). This module imports nothing of the
ground station, so every layer can read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import overload

import numpy as np


@dataclass(frozen=True)
class Axis:
    """A group of pose columns measured together: a position (Euclidean distance over its columns, metres) or
    an angle (wrapped difference, radians)."""

    name: str
    columns: tuple[int, ...]
    angle: bool = False
    coarsen_cap: float = math.inf
    """When the candidate grid is coarsened, this axis' cells grow by 1.5 per step up to this size (or their
    initial size if larger)."""
    coarsen_delay: int = 0
    """... starting only after this many coarsening steps."""


@dataclass(frozen=True)
class Frame:
    """One frame: pose columns, their meaning, the measuring axes and the frame's scale defaults."""

    name: str
    pose_names: tuple[str, ...]
    """Column names of a pose, as the JSON output and the CSV header name them."""
    world: tuple[str, ...]
    """What each column is in the world: ``north``, ``east``, ``up``, ``roll`` or ``yaw``."""
    axes: tuple[Axis, ...]
    candidate_resolution: tuple[float, ...]
    """Default candidate grid cell per axis (metres or radians)."""
    max_candidates: int
    merge_tolerance: tuple[float, ...]
    """Default distance per axis within which two learned subgoals are one."""
    rate_hz: float
    """Default learning rate a demonstration is resampled to."""
    smooth_window_s: float
    """Default Savitzky-Golay window of the resampling."""
    max_gap_s: float
    """Gaps longer than this split a track into segments (planar demonstrations are refused at such a gap)."""
    min_segment_s: float
    """Segments shorter than this are dropped."""
    description: str

    def __reduce__(self) -> tuple:
        """Pickled as its name: a frame sent to another process is the same object there (``frame is PLANAR``)."""
        return frame_named, (self.name,)

    @property
    def dim(self) -> int:
        """Number of pose columns."""
        return len(self.pose_names)

    @property
    def angle(self) -> int:
        """Index of the angle column (unwrapped along a track, wrapped in candidates and subgoals)."""
        return next(c for a in self.axes if a.angle for c in a.columns)

    def column(self, world_name: str) -> int | None:
        """Index of the column that is ``world_name`` (``north``, ``east``, ``up``, ``roll``, ``yaw``), or None."""
        return self.world.index(world_name) if world_name in self.world else None

    def position_columns(self) -> tuple[int, ...]:
        """The columns that are positions, in pose order."""
        return tuple(k for k, w in enumerate(self.world) if w in ("north", "east", "up"))

    def north_east_up(self, pose: np.ndarray) -> np.ndarray:
        """``(N, 3)`` metres north, east, up of home of poses ``(N, dim)`` (north 0 in the planar frame)."""
        pose = np.asarray(pose, dtype=np.float64).reshape(-1, self.dim)
        out = np.zeros((pose.shape[0], 3))
        for k, name in enumerate(("north", "east", "up")):
            c = self.column(name)
            if c is not None:
                out[:, k] = pose[:, c]
        return out

    @overload
    def per_axis(self, values: tuple[float, ...], what: str) -> tuple[float, ...]: ...
    @overload
    def per_axis(self, values: None, what: str) -> None: ...
    def per_axis(self, values: tuple[float, ...] | None, what: str) -> tuple[float, ...] | None:
        """``values`` checked to hold one number per axis (None stays None)."""
        if values is None:
            return None
        if len(values) != len(self.axes):
            names = ", ".join(a.name for a in self.axes)
            raise ValueError(f"{what} needs one value per axis of the {self.name} frame ({names}), got {values}")
        return tuple(float(v) for v in values)


PLANAR = Frame(
    name="planar",
    pose_names=("y", "z", "theta"),
    world=("east", "up", "roll"),
    axes=(Axis("position", (0, 1)), Axis("roll", (2,), angle=True, coarsen_cap=2 * math.pi)),
    candidate_resolution=(0.05, math.radians(15.0)),
    max_candidates=400,
    merge_tolerance=(0.15, math.radians(30.0)),
    rate_hz=20.0,
    smooth_window_s=0.25,
    max_gap_s=math.inf,
    min_segment_s=0.0,
    description="planar: y east, z up (m), theta roll (rad)",
)
FRAME_3D = Frame(
    name="3d",
    pose_names=("x", "y", "z", "yaw"),
    world=("north", "east", "up", "yaw"),
    axes=(
        Axis("horizontal", (0, 1)),
        Axis("vertical", (2,), coarsen_cap=2.0),
        Axis("yaw", (3,), angle=True, coarsen_cap=2 * math.pi, coarsen_delay=3),
    ),
    candidate_resolution=(2.0, 1.0, math.radians(30.0)),
    max_candidates=300,
    merge_tolerance=(8.0, 2.5, math.pi),
    rate_hz=5.0,
    smooth_window_s=1.0,
    max_gap_s=3.0,
    min_segment_s=2.0,
    description="3-D: x north, y east, z up of home (m), yaw from north toward east (rad)",
)
FRAMES: dict[str, Frame] = {PLANAR.name: PLANAR, FRAME_3D.name: FRAME_3D}
FRAME_NAMES = tuple(FRAMES)


def frame_named(name: str) -> Frame:
    """The frame called ``name`` (``planar`` or ``3d``); ValueError otherwise."""
    try:
        return FRAMES[name]
    except KeyError:
        raise ValueError(f"frame must be one of {', '.join(FRAME_NAMES)}, got {name!r}") from None


def frame_of_width(columns: int) -> Frame:
    """The frame whose poses have ``columns`` columns (3 planar, 4 in 3-D)."""
    for frame in FRAMES.values():
        if frame.dim == columns:
            return frame
    raise ValueError(f"a pose has 3 (planar) or 4 (3-D) columns, not {columns}")
