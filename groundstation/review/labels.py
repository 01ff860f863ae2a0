"""Labels of the top view: short ones to read at a glance, the detail for hover text.

A mission item that sits on a learned subgoal (within :data:`COINCIDE_M`) shares the subgoal's label,
``g1 / #3``, instead of printing its own on top of it; items elsewhere (takeoff, land) get their own
with the command's name, ``#6 land``. The long forms (pose, roll, support, command) go into the entities' hover text.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from groundstation.learning.subgoals import Subgoal

COINCIDE_M = 0.1
"""A mission item this close to a subgoal (in position) is labelled with it."""
COMMAND_NAMES = {16: "waypoint", 22: "takeoff", 21: "land", 20: "return to launch", 19: "loiter"}
"""Short names of the positional MAVLink commands a mission of ours holds."""


class PlanarItemLike(Protocol):
    """What the labels need of a mission item in the plane (``groundstation.mission.items.PlanarItem``)."""

    @property
    def seq(self) -> int: ...
    @property
    def command(self) -> int: ...
    @property
    def y_m(self) -> float: ...
    @property
    def z_m(self) -> float: ...
    @property
    def roll_rad(self) -> float | None: ...


@dataclass(frozen=True)
class PlaneLabel:
    """One short label of the top view, at a planar position, in the colour of what it names."""

    y_m: float
    z_m: float
    text: str
    subgoal: int | None
    """Index of the subgoal it names, or None for a mission item alone."""


def subgoal_of_item(item: PlanarItemLike, subgoals: Sequence[Subgoal], radius_m: float = COINCIDE_M) -> int | None:
    """Index of the subgoal ``item`` sits on (the nearest within ``radius_m``), or None."""
    best, best_d = None, radius_m
    for k, s in enumerate(subgoals):
        d = math.hypot(item.y_m - s.east_m, item.z_m - s.up_m)
        if d <= best_d:
            best, best_d = k, d
    return best


def item_name(item: PlanarItemLike) -> str:
    """``#N`` with its command's short name where it is not a plain waypoint (``#1 takeoff``)."""
    name = COMMAND_NAMES.get(item.command, f"command {item.command}")
    return f"#{item.seq}" if name == "waypoint" else f"#{item.seq} {name}"


INVERTED_RAD = math.pi / 2
"""A subgoal rolled further than this from level is upside down, and its label says so."""


def subgoal_name(k: int, subgoal: Subgoal) -> str:
    """``g1``, or ``g1 inverted`` for a subgoal held upside down (the one fact worth a word at a glance)."""
    return f"g{k} inverted" if abs(subgoal.roll_rad) > INVERTED_RAD else f"g{k}"


def short_labels(subgoals: Sequence[Subgoal], items: Sequence[PlanarItemLike]) -> list[PlaneLabel]:
    """One label per subgoal (``g0 / #2 #6``, numbers only, with the items on it) and one per item elsewhere
    (``#7 land``)."""
    on_subgoal: dict[int, list[str]] = {k: [] for k in range(len(subgoals))}
    alone = []
    for item in items:
        k = subgoal_of_item(item, subgoals)
        if k is None:
            alone.append(item)
        else:
            on_subgoal[k].append(f"#{item.seq}")
    out = []
    for k, s in enumerate(subgoals):
        parts = [subgoal_name(k, s)] + ([" ".join(on_subgoal[k])] if on_subgoal[k] else [])
        out.append(PlaneLabel(s.east_m, s.up_m, " / ".join(parts), k))
    return out + [PlaneLabel(i.y_m, i.z_m, item_name(i), None) for i in alone]


def subgoal_details(subgoals: Sequence[Subgoal]) -> list[str]:
    """Hover text of each subgoal: roll and the share of the demonstration it explains first (the viewer
    cuts long hover lines), then its position."""
    return [
        f"subgoal g{k}: roll {math.degrees(s.roll_rad):.0f} deg, explains {s.support:.0%} of the "
        f"demonstration, at y {s.east_m:.2f} m, z {s.up_m:.2f} m"
        for k, s in enumerate(subgoals)
    ]


def item_details(items: Sequence[PlanarItemLike], subgoals: Sequence[Subgoal]) -> list[str]:
    """Hover text of each mission item: command, the subgoal it flies to, a held roll, then its position."""
    out = []
    for item in items:
        k = subgoal_of_item(item, subgoals)
        text = f"mission item #{item.seq} {COMMAND_NAMES.get(item.command, item.command)}"
        if k is not None:
            text += f" at subgoal g{k}"
        if item.roll_rad is not None:
            text += f", then holds roll {math.degrees(item.roll_rad):.0f} deg (item #{item.seq + 1})"
        out.append(f"{text}, y {item.y_m:.2f} m, z {item.z_m:.2f} m")
    return out
