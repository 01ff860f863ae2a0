"""The 3-D subgoal report: closest approach in three dimensions, and which subgoals the mission flew."""

from __future__ import annotations

import math

import numpy as np

from groundstation.flight.log import FlightLog
from groundstation.flight.report import subgoal_reports
from groundstation.frames import FRAME_3D
from groundstation.learning.subgoals import Subgoal


def test_closest_approach_is_3d_and_unvisited_subgoals_are_not_in_the_mission():
    t = np.linspace(0.0, 10.0, 11)
    east, up, north = t * 2.0, np.full(11, 10.0), np.full(11, 5.0)  # a level pass 5 m north, 10 m up
    position = np.column_stack([t, t, east, up, np.zeros(11), np.zeros(11)])
    flight = FlightLog(position=position, north_m=north)
    on_path = Subgoal.from_pose(FRAME_3D, (5.0, 8.0, 10.0, 0.0), 0.5)
    above = Subgoal.from_pose(FRAME_3D, (5.0, 8.0, 13.0, 0.0), 0.4)  # 3 m straight above a flown point
    stray = Subgoal.from_pose(FRAME_3D, (-20.0, 0.0, 10.0, math.pi), 0.1)  # learned, never visited: not a mission item
    report = subgoal_reports(flight, [on_path, above, stray], 2.0, math.radians(20.0), sequence=[0, 1, 0])
    assert [r["in_mission"] for r in report] == [True, True, False]
    assert report[0]["closest_m"] == 0.0 and report[0]["reached"]
    assert math.isclose(report[1]["closest_m"], 3.0) and not report[1]["reached"]
    assert math.isclose(report[2]["closest_m"], 25.0) and not report[2]["reached"]
