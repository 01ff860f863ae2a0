"""Planar or 3-D, from the input alone: CSV headers, 3-D and planar tlogs, mission files off the planar axis."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from groundstation.flight.frame import PLANAR, THREE_D, demo_frame, mission_frame, off_a_line
from groundstation.ingest.synthetic3d import FlightPlan, simulate_log
from groundstation.ingest.synthetic3d_files import write_csv3d, write_tlog
from groundstation.learning.subgoals import Subgoal
from groundstation.learning.subgoals3d import Subgoal3D
from groundstation.mission.items import subgoals_to_mission
from groundstation.mission.items3d import subgoals3d_to_mission
from vehicle_sim.model.geodesy import DEFAULT_HOME

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def _rows(waypoints):
    return simulate_log(FlightPlan(waypoints=np.array(waypoints), laps=1), np.random.default_rng(2))


def test_a_track_on_a_line_is_planar_one_that_turns_is_not():
    t = np.linspace(0.0, 1.0, 50)[:, None]
    line = t * np.array([[30.0, 40.0]]) + 0.01 * np.sin(40 * t)
    assert not off_a_line(line)
    assert off_a_line(np.vstack([line, line[-1] + t * np.array([[-40.0, 30.0]])]))


def test_demonstration_files(tmp_path):
    assert demo_frame(MISSIONS / "square.csv") == PLANAR
    square = _rows([[40.0, 0.0, 15.0], [40.0, 40.0, 15.0], [0.0, 40.0, 15.0]])
    assert demo_frame(write_csv3d(square, tmp_path / "a.csv")) == THREE_D
    assert demo_frame(write_tlog(square, tmp_path / "a.tlog")) == THREE_D
    east_west = _rows([[0.0, 40.0, 15.0], [0.0, -30.0, 20.0]])  # a flight along one line: the planar learner's
    assert demo_frame(write_tlog(east_west, tmp_path / "line.tlog")) == PLANAR


def test_mission_files():
    planar = subgoals_to_mission([Subgoal(1.0, 1.5, 0.0, 0.5), Subgoal(-1.0, 1.0, 0.0, 0.5)], [0, 1])
    assert mission_frame(planar) == PLANAR
    three_d = subgoals3d_to_mission([Subgoal3D(20.0, 5.0, 10.0, math.nan, 1.0)], [0], DEFAULT_HOME)
    assert mission_frame(three_d) == THREE_D
