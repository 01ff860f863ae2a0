"""A learned mission, ready to upload or save: encoded from the learning result, checked against the arena, and
carrying how it was learned (:mod:`groundstation.mission.provenance`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from groundstation.mission.items import Mission, MissionOptions
from groundstation.mission.provenance import provenance_record
from groundstation.mission.validate import ArenaLimits, MissionRejected, validate_mission

if TYPE_CHECKING:
    from groundstation.learning.pipeline import LearnResult
    from groundstation.learning.subgoals import Subgoal
    from vehicle_sim.protocol.geodesy import Home

Encoder = Callable[["Sequence[Subgoal]", "Sequence[int]", "Home", MissionOptions], Mission]


class NoMission(ValueError):
    """A learning result no mission can be made of (nothing was visited long enough)."""


def build_mission(
    learned: LearnResult, encoder: Encoder, home: Home, options: MissionOptions, limits: ArenaLimits
) -> Mission:
    """The subgoals' mission in their visit order, validated against ``limits`` (:class:`MissionRejected`
    otherwise) and noting the demonstration and the settings it was learned with; :class:`NoMission` when no
    subgoal was visited long enough."""
    if not learned.sequence:
        raise NoMission(f"{learned.demo.source}: no subgoal was visited long enough to make a mission")
    mission = encoder(learned.subgoals, learned.sequence, home, options)
    validate_mission(mission, limits)
    return dataclasses.replace(mission, provenance=provenance_record(learned.settings, learned.demo.source))


__all__ = ["MissionRejected", "NoMission", "build_mission"]
