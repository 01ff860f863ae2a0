"""Colours of the review, one per role, chosen to read on both the viewer's light and dark backgrounds.

Every colour is mid-luminance and saturated (or a mid grey): dark enough for a white or light-grey
background, light enough for a near-black one, and labels drawn in it stay legible on either theme's
label box. No role uses white, black or a pale grey. Roles never share a colour with a subgoal, so
the flown path, the mission and the demonstration stay apart from the subgoals they are compared with.
"""

from __future__ import annotations

import numpy as np

RGB = tuple[int, int, int]

DEMONSTRATION: RGB = (120, 120, 120)
"""Demonstrated path, and the demonstration's series in the plots: mid grey."""
FLIGHT: RGB = (214, 39, 40)
"""Flown path, vehicle body and the flight's series: red."""
MISSION: RGB = (128, 70, 200)
"""Mission route, item markers and the commanded (target) series: violet."""
REFERENCE: RGB = (128, 128, 128)
"""Ground line, scale ticks and their labels: grey."""
EAST_SPEED: RGB = (31, 119, 180)
"""Signed east speed: blue."""
CLIMB_RATE: RGB = (230, 120, 0)
"""Climb rate: orange."""
UNEXPLAINED: RGB = (160, 160, 160)
"""Observations no subgoal explains (label -1): light grey, drawn small."""

SUBGOAL_PALETTE: tuple[RGB, ...] = (
    (31, 119, 180),  # blue
    (255, 127, 14),  # orange
    (44, 160, 44),  # green
    (227, 90, 180),  # pink
    (23, 170, 190),  # cyan
    (160, 150, 20),  # olive
    (140, 86, 75),  # brown
    (90, 110, 220),  # indigo
)
"""One colour per subgoal (and partition), none of them a role colour."""

SNAPSHOT_ALPHA = 110
"""Opacity (0-255) of the vehicle drawn at each reached mission item: present but behind the path."""


def subgoal_colors(labels: np.ndarray) -> np.ndarray:
    """(N, 3) uint8: one palette colour per subgoal label; -1 (unexplained) is :data:`UNEXPLAINED`."""
    labels = np.asarray(labels, dtype=np.int64)
    palette = np.array(SUBGOAL_PALETTE, dtype=np.uint8)
    out = palette[np.mod(labels, palette.shape[0])]
    out[labels < 0] = UNEXPLAINED
    return out


def with_alpha(rgb: RGB, alpha: int) -> tuple[int, int, int, int]:
    """``rgb`` with an opacity (0-255)."""
    return (*rgb, alpha)
