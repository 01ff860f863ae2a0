"""Pure geometry of the top view: planar poses to Rerun 2D positions, the vehicle drawing, scale and labels.

Rerun's 2D views have +y pointing down, so planar ``(y east, z up)`` is drawn as ``(y, -z)``;
:func:`plane_points` is that mapping and its own inverse. The vehicle is drawn as its arm with a rotor
mast at each end on the body's top side (a "U" when upright, an upside-down "U" when inverted), and its
thrust axis as an arrow out of the top, so an inverted pose reads as inverted without any label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

ARM_HALF_SPAN_M = 0.2
"""Half the drawn arm length (motor to motor), a little under the real vehicle's to keep corners apart."""
MAST_M = 0.1
"""Height of each drawn rotor mast above the arm, on the body's top side."""
ROTOR_HALF_M = 0.08
"""Half the drawn rotor disc, seen edge-on."""
THRUST_ARROW_M = 0.3
"""Length of the drawn thrust axis (body up)."""


def plane_points(y_m: ArrayLike, z_m: ArrayLike) -> np.ndarray:
    """Planar ``(y, z)`` to Rerun 2D positions ``(y, -z)`` (up is up on screen)."""
    return np.column_stack([np.asarray(y_m, dtype=np.float64), -np.asarray(z_m, dtype=np.float64)])


def body_axes(theta_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planar body right ``(cos, -sin)`` and body up (thrust) ``(sin, cos)`` axes, each (n, 2)."""
    th = np.asarray(theta_rad, dtype=np.float64).reshape(-1)
    right = np.column_stack([np.cos(th), -np.sin(th)])
    up = np.column_stack([np.sin(th), np.cos(th)])
    return right, up


def thrust_axis(theta_rad: np.ndarray, length_m: float = THRUST_ARROW_M) -> np.ndarray:
    """Body thrust axis scaled to ``length_m``, as Rerun 2D vectors (n, 2)."""
    _, up = body_axes(theta_rad)
    return plane_points(length_m * up[:, 0], length_m * up[:, 1])


def body_strips(y_m: np.ndarray, z_m: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    """The vehicle drawing of each pose: (n, 3, 4, 2) Rerun 2D strips (arm, left rotor, right rotor).

    Each rotor strip runs from the arm's end up its mast and across the rotor disc, on the body's top
    side, so the drawing's open side is the top. The arm strip repeats its end points to keep every
    strip four points long (one array for all poses).
    """
    centre = np.column_stack(
        [np.asarray(y_m, dtype=np.float64).reshape(-1), np.asarray(z_m, dtype=np.float64).reshape(-1)]
    )
    right, up = body_axes(theta_rad)
    left_end = centre - ARM_HALF_SPAN_M * right
    right_end = centre + ARM_HALF_SPAN_M * right
    arm = np.stack([left_end, left_end, right_end, right_end], axis=1)
    strips = [arm]
    for end in (left_end, right_end):
        top = end + MAST_M * up
        strips.append(np.stack([end, top, top - ROTOR_HALF_M * right, top + ROTOR_HALF_M * right], axis=1))
    planar = np.stack(strips, axis=1)  # (n, 3, 4, 2) in (y, z)
    return planar * np.array([1.0, -1.0])


@dataclass(frozen=True)
class Extent:
    """Bounding box of everything drawn in the plane, planar metres."""

    y_min_m: float
    y_max_m: float
    z_min_m: float
    z_max_m: float

    @staticmethod
    def of(*yz_arrays: np.ndarray) -> Extent:
        """The box around (n, 2) planar ``(y, z)`` arrays (empty ones ignored; the floor at z = 0 always in)."""
        pts = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1, 2) for a in yz_arrays] + [np.zeros((1, 2))])
        return Extent(
            float(pts[:, 0].min()), float(pts[:, 0].max()), float(min(pts[:, 1].min(), 0.0)), float(pts[:, 1].max())
        )


def tick_values(lo_m: float, hi_m: float, step_m: float) -> np.ndarray:
    """Multiples of ``step_m`` from ``lo_m`` to ``hi_m`` (inclusive where they land on it)."""
    first, last = np.ceil(lo_m / step_m - 1e-9), np.floor(hi_m / step_m + 1e-9)
    return np.arange(first, last + 1) * step_m


LABEL_HALF_BOX_M = (0.3, 0.08)
"""Rough half width and half height of a short label at the default zoom, planar metres."""
SIDES = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
"""Right, up, left, down: where a label may go beside its point, in order of preference."""


def clearest_side(
    point_yz: np.ndarray, drawn_yz: np.ndarray, offset_m: float, half_box_m: tuple[float, float] = LABEL_HALF_BOX_M
) -> np.ndarray:
    """The anchor ``offset_m`` right, up, left or down of ``point_yz`` whose label box covers the fewest
    ``drawn_yz`` (n, 2) points (the first of equals), so a label does not sit on a path."""
    drawn = np.asarray(drawn_yz, dtype=np.float64).reshape(-1, 2)
    anchors = np.asarray(point_yz, dtype=np.float64) + offset_m * SIDES
    inside = [(np.abs(drawn - a) <= np.asarray(half_box_m)).all(axis=1).sum() for a in anchors]
    return anchors[int(np.argmin(inside))]


def label_anchors(
    points_yz: np.ndarray, centre_yz: np.ndarray, offset_m: float, near_m: float, drawn_yz: np.ndarray
) -> np.ndarray:
    """Where to put labels of ``points_yz`` (n, 2) so they clear the drawings: ``offset_m`` away from the
    ``centre_yz`` of the group; a point within ``near_m`` of the centre (no clear "away") gets its label on
    its :func:`clearest_side` among ``drawn_yz`` (the viewer centres a label on its anchor)."""
    pts = np.asarray(points_yz, dtype=np.float64).reshape(-1, 2)
    away = pts - np.asarray(centre_yz, dtype=np.float64)
    norm = np.linalg.norm(away, axis=1)
    out = pts + offset_m * away / np.maximum(norm, 1e-12)[:, None]
    for i in np.flatnonzero(norm <= near_m):
        out[i] = clearest_side(pts[i], drawn_yz, offset_m)
    return out
