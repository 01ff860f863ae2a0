"""Pure parts of the top view: the vehicle drawing, label texts and placement, colours for both themes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import PlanarItem
from groundstation.review import style
from groundstation.review.geometry import Extent, body_strips, label_anchors, plane_points, tick_values
from groundstation.review.labels import item_details, short_labels, subgoal_details


def test_plane_points_puts_up_on_screen_up_and_is_its_own_inverse() -> None:
    pts = plane_points([1.0, -2.0], [3.0, 0.5])
    assert pts.tolist() == [[1.0, -3.0], [-2.0, -0.5]]
    np.testing.assert_array_equal(plane_points(pts[:, 0], pts[:, 1]), [[1.0, 3.0], [-2.0, 0.5]])


@pytest.mark.parametrize("theta_rad, rotors_above", [(0.0, True), (math.pi, False), (-3.1, False), (0.4, True)])
def test_the_rotors_are_drawn_on_the_bodys_top_side(theta_rad: float, rotors_above: bool) -> None:
    strips = body_strips(np.array([0.5]), np.array([2.0]), np.array([theta_rad]))[0]  # (3, 4, 2), screen y down
    arm_height = -strips[0, :, 1].mean()
    rotor_tops = -strips[1:, 1, 1]  # the top of each mast
    assert np.all((rotor_tops > arm_height) == rotors_above)
    # the two ends of the arm are on either side of the centre, the drawing is about the pose
    np.testing.assert_allclose(strips[0, [0, 3]].mean(axis=0), [0.5, -2.0], atol=1e-12)


def square(k: int) -> Subgoal:
    y, z = [(-0.5, 1.0), (0.5, 1.0), (0.5, 2.0), (-0.5, 2.0)][k]
    return Subgoal(y, z, -0.03, 0.25)


def item(seq: int, command: int, y: float, z: float, roll: float | None = None) -> PlanarItem:
    return PlanarItem(seq, command, y, z, 0.0, roll)


def test_items_on_a_subgoal_share_its_label_and_the_others_keep_their_own() -> None:
    subgoals = [square(k) for k in range(4)]
    items = [
        item(1, 22, 0.0, 1.0),
        item(2, 16, -0.49, 1.0),
        item(3, 16, 0.5, 1.01),
        item(4, 16, 0.5, 2.0),
        item(5, 16, -0.5, 2.0),
        item(6, 16, -0.5, 1.0),
        item(7, 21, -0.5, 0.0),
    ]
    texts = [lb.text for lb in short_labels(subgoals, items)]
    assert texts == ["g0 / #2 #6", "g1 / #3", "g2 / #4", "g3 / #5", "#1 takeoff", "#7 land"]
    assert all(len(t) <= 12 for t in texts), "short labels; the detail is hover text"
    details = item_details(items, subgoals)
    assert "at subgoal g0" in details[1] and "subgoal" not in details[0]
    assert "support" not in texts[0] and "32%" in subgoal_details([Subgoal(0, 1, 0, 0.32)])[0]


def test_an_inverted_subgoal_says_so_in_its_label() -> None:
    labels = short_labels([Subgoal(0.0, 1.0, 0.05, 0.5), Subgoal(0.0, 2.0, -3.1, 0.5)], [item(3, 16, 0.0, 2.0)])
    assert [lb.text for lb in labels] == ["g0", "g1 inverted / #3"]


def test_a_held_roll_is_in_the_items_hover_text() -> None:
    (detail,) = item_details([item(3, 16, 0.0, 2.0, roll=-3.1)], [Subgoal(0.0, 2.0, -3.1, 0.4)])
    assert "holds roll -178 deg (item #4)" in detail


def test_labels_are_placed_away_from_the_group_and_clear_of_the_vehicle_drawing() -> None:
    pts = np.array([[-0.5, 1.0], [0.5, 1.0], [0.5, 2.0], [-0.5, 2.0], [0.0, 1.5]])
    # a path runs up through the centre point and on to the right of it: its label goes left, clear of both
    drawn = np.vstack(
        [
            np.column_stack([np.zeros(21), np.linspace(1.0, 2.0, 21)]),
            np.column_stack([np.linspace(0.0, 1.0, 21), np.full(21, 1.5)]),
        ]
    )
    anchors = label_anchors(pts, pts.mean(axis=0), offset_m=0.4, near_m=0.25, drawn_yz=drawn)
    np.testing.assert_allclose(np.linalg.norm(anchors - pts, axis=1), 0.4)
    outward = (anchors[:4] - pts.mean(axis=0)) / np.linalg.norm(anchors[:4] - pts.mean(axis=0), axis=1)[:, None]
    assert np.all(np.sum(outward * (pts[:4] - pts.mean(axis=0)), axis=1) > 0)
    np.testing.assert_allclose(anchors[4], [-0.4, 1.5])


def test_scale_ticks_and_extent() -> None:
    np.testing.assert_allclose(tick_values(-1.2, 1.0, 0.5), [-1.0, -0.5, 0.0, 0.5, 1.0])
    box = Extent.of(np.array([[1.0, 2.0], [-1.0, 0.5]]), np.zeros((0, 2)))
    assert (box.y_min_m, box.y_max_m, box.z_min_m, box.z_max_m) == (-1.0, 1.0, 0.0, 2.0)


def contrast(rgb: tuple[int, ...], background: tuple[int, int, int]) -> float:
    """WCAG 2 contrast ratio of two sRGB colours."""

    def luminance(c: tuple[int, ...]) -> float:
        lin = [(v / 255) / 12.92 if v / 255 <= 0.03928 else ((v / 255 + 0.055) / 1.055) ** 2.4 for v in c[:3]]
        return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]

    hi, lo = sorted([luminance(rgb), luminance(background)], reverse=True)
    return (hi + 0.05) / (lo + 0.05)


ROLE_COLOURS = [
    style.DEMONSTRATION,
    style.FLIGHT,
    style.MISSION,
    style.REFERENCE,
    style.EAST_SPEED,
    style.CLIMB_RATE,
    style.UNEXPLAINED,
    *style.SUBGOAL_PALETTE,
]


@pytest.mark.parametrize("rgb", ROLE_COLOURS)
def test_every_colour_reads_on_a_white_and_on_a_near_black_background(rgb: tuple[int, int, int]) -> None:
    assert contrast(rgb, (255, 255, 255)) >= 2.5
    assert contrast(rgb, (13, 13, 13)) >= 2.5


def test_roles_do_not_share_a_colour_with_each_other_or_with_a_subgoal() -> None:
    roles = [style.DEMONSTRATION, style.FLIGHT, style.MISSION, style.EAST_SPEED, style.CLIMB_RATE]
    assert len(set(roles)) == len(roles)
    assert not {style.FLIGHT, style.MISSION, style.DEMONSTRATION} & set(style.SUBGOAL_PALETTE)
    assert style.subgoal_colors(np.array([-1])).tolist() == [list(style.UNEXPLAINED)]
