"""What differs per frame, named once: the profile a command picks when it knows the frame of its data.

A :class:`FrameProfile` names, for one :class:`~groundstation.frames.Frame`: the learner's default settings
(:meth:`~groundstation.learning.pipeline.LearnSettings.for_frame`), the mission encoder, the default waypoint
acceptance radius, the arena a mission is checked against without a vehicle, the bundled SITL's model
arguments, and the Rerun recorders (with their blueprints). The frame is chosen once, from the data
(:func:`~groundstation.ingest.frame.choose_frame` for a demonstration or log, :func:`mission_frame` for a mission
file); nothing downstream asks "is this 3-D?" again. The report (:func:`~groundstation.flight.report.flight_report`)
and the learner take the frame itself.

The recorders are imported when used (Rerun is slow to import).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.mission.items import Mission, MissionOptions, subgoals_to_mission
from groundstation.mission.items3d import mission_frame, subgoals3d_to_mission
from groundstation.mission.validate import ArenaLimits

if TYPE_CHECKING:
    from pathlib import Path

    from groundstation.flight.log import FlightLog
    from groundstation.learning.pipeline import LearnResult, LearnSettings
    from groundstation.learning.subgoals import Subgoal
    from vehicle_sim.protocol.geodesy import Home


Encoder = Callable[["Sequence[Subgoal]", "Sequence[int]", "Home", MissionOptions], Mission]


@dataclass(frozen=True)
class FrameProfile:
    """Everything a command needs to know about one frame (module docstring)."""

    frame: Frame
    encoder: Encoder
    """Subgoals and their visit sequence -> mission (home, take-off, waypoints, end action)."""
    acceptance_radius_m: float
    """Default waypoint acceptance radius (NAV_WAYPOINT param2)."""
    offline_arena: ArenaLimits
    """The arena a mission is checked against without a vehicle (the bundled SITL's fence)."""
    sitl_args: tuple[str, ...]
    """Arguments that make ``vehicle-sim`` this frame's vehicle."""
    recorders: tuple[str, str, str | None]
    """``module:function`` of the learning run's, the flight's and a learned log's recording (a log whose
    flights are learned from it and drawn; None: the frame reviews a log as a flight)."""

    def learn_settings(self, controller: str = "proportional", **changes: Any) -> LearnSettings:
        """The frame's default learning settings with ``controller``, then ``changes``."""
        from groundstation.learning.pipeline import LearnSettings

        return LearnSettings.for_frame(self.frame, controller, **changes)

    def encode(self, learned: LearnResult, home: Home, options: MissionOptions) -> Mission:
        """The mission of a learning result (ValueError when its visits cannot make one)."""
        return self.encoder(learned.subgoals, learned.sequence, home, options)

    def _recorder(self, which: int) -> Callable[..., Any]:
        target = self.recorders[which]
        if target is None:
            raise ValueError(f"the {self.frame.name} frame has no such recording")
        module, name = target.split(":")
        return getattr(importlib.import_module(module), name)

    @property
    def learns_logs(self) -> bool:
        """``gcs review`` of a log learns its flights and draws them (else it draws the log as a flight)."""
        return self.recorders[2] is not None

    def write_learn_recording(self, path: Path, result: LearnResult) -> None:
        """The recording of one learning run."""
        self._recorder(0)(path, result)

    def write_flight_recording(
        self, path: Path, flight: FlightLog, mission: Mission | None, learned: LearnResult | None
    ) -> None:
        """The recording of a flight: demonstration and subgoals (if learned), mission, flown path, telemetry."""
        self._recorder(1)(path, flight, mission, learned)

    def write_log_recording(self, path: Path, results: Sequence[LearnResult], source: str) -> dict:
        """The recording of a flight log's flights, each learned; returns the summary ``gcs review`` prints."""
        return self._recorder(2)(path, results, source)


PROFILES: dict[str, FrameProfile] = {
    PLANAR.name: FrameProfile(
        frame=PLANAR,
        encoder=subgoals_to_mission,
        acceptance_radius_m=MissionOptions().acceptance_radius_m,
        offline_arena=ArenaLimits(fence_radius_m=10.0, alt_max_m=6.0),
        sitl_args=(),
        recorders=(
            "groundstation.review.plane:write_learn_recording",
            "groundstation.review.plane:write_flight_recording",
            None,
        ),
    ),
    FRAME_3D.name: FrameProfile(
        frame=FRAME_3D,
        encoder=subgoals3d_to_mission,
        acceptance_radius_m=2.0,  # ArduCopter's WPNAV_RADIUS default
        offline_arena=ArenaLimits(fence_radius_m=300.0, alt_max_m=100.0),  # ArduCopter's outdoor defaults
        sitl_args=("--model", "quad3d"),
        recorders=(
            "groundstation.review.world:write_learn3d_recording",
            "groundstation.review.world:write_flight3d_recording",
            "groundstation.review.world:write_review3d_recording",
        ),
    ),
}


def profile_for(frame: Frame | str) -> FrameProfile:
    """The profile of a frame (or of its name)."""
    return PROFILES[frame if isinstance(frame, str) else frame.name]


def mission_profile(mission: Mission) -> FrameProfile:
    """The profile a mission file is flown with (:func:`~groundstation.mission.items3d.mission_frame`)."""
    return profile_for(mission_frame(mission))
