"""Where everything of the top view goes: extent, label anchors, legend and the view's initial bounds.

Pure planning, no drawing: :func:`plan_top_view` takes what will be drawn and returns positions, so
the recordings of a flight and of a learning run lay their top views out the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from groundstation.learning.subgoals import Subgoal
from groundstation.review import style
from groundstation.review.geometry import Extent, label_anchors
from groundstation.review.labels import PlanarItemLike, PlaneLabel, short_labels

LABEL_OFFSET_M = 0.4
"""Labels sit this far out from the group's centre, clear of the vehicle drawn at a subgoal."""
NEAR_CENTRE_M = 0.25
"""A labelled point this close to the group's centre has its label put on its clearest side instead."""
LEGEND_GAP_M = 1.0
"""Space between the drawings and the legend on their right."""
LEGEND_WIDTH_M = 1.5

LEGEND_DEMONSTRATION = ("demonstration (dots: colour of their subgoal)", style.DEMONSTRATION)
LEGEND_SUBGOALS = ("subgoals g0, g1, ... (vehicle in its pose)", style.SUBGOAL_PALETTE[0])
LEGEND_MISSION = ("mission: route and items #1, #2, ...", style.MISSION)
LEGEND_FLIGHT = ("flown path and vehicle (rotors on its top side)", style.FLIGHT)


@dataclass(frozen=True)
class TopViewPlan:
    """Positions of the top view's labels and legend, and the planar box the view opens on."""

    extent: Extent
    labels: list[PlaneLabel]
    anchors_yz: np.ndarray
    """(len(labels), 2) planar positions of the labels."""
    legend: list[tuple[str, style.RGB]]
    legend_top_left_yz: tuple[float, float]
    bounds: Extent
    """What the view shows when opened: drawings, labels, scale and legend."""


def plan_top_view(
    drawn_yz: Sequence[np.ndarray],
    subgoals: Sequence[Subgoal],
    items: Sequence[PlanarItemLike],
    legend: Sequence[tuple[str, style.RGB]],
) -> TopViewPlan:
    """Lay out labels (out from the centre of the labelled things) and the legend (right of everything)."""
    labels = short_labels(subgoals, items)
    at = np.array([[lb.y_m, lb.z_m] for lb in labels]).reshape(-1, 2)
    centre = at.mean(axis=0) if at.shape[0] else np.zeros(2)
    drawn = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1, 2) for a in drawn_yz] + [np.zeros((0, 2))])
    anchors = label_anchors(at, centre, LABEL_OFFSET_M, NEAR_CENTRE_M, drawn)
    extent = Extent.of(*drawn_yz, at)
    around = Extent.of(*drawn_yz, at, anchors)
    legend_y = around.y_max_m + LEGEND_GAP_M
    top_z = around.z_max_m
    bounds = Extent(around.y_min_m - 1.0, legend_y + LEGEND_WIDTH_M, around.z_min_m - 0.35, top_z + 0.3)
    return TopViewPlan(extent, labels, anchors, list(legend), (legend_y, top_z), bounds)
