"""The frame chosen per file: planar CSVs and planar vehicles' logs stay planar, 3-D logs are 3-D."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.ingest import synthetic3d as s3
from groundstation.ingest import synthetic3d_files as f3
from groundstation.ingest.demonstration import DemoFormatError
from groundstation.ingest.frame import choose_frame, horizontal_spread_m, stays_on_a_line

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def test_spread_of_a_rectangle_of_points_is_its_half_sides():
    a, b, angle = 60.0, 4.0, 0.7  # four corners (+-a, +-b), rotated: RMS spread a along, b across
    corners = np.array([[a, b], [a, -b], [-a, b], [-a, -b]])
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    along, across = horizontal_spread_m(corners @ rot.T + [100.0, -50.0])
    assert along == pytest.approx(a) and across == pytest.approx(b)
    assert stays_on_a_line(corners, ratio=0.07) and not stays_on_a_line(corners, ratio=0.06)
    assert stays_on_a_line(corners, ratio=0.06, across_min_m=4.1)  # a GPS-sized wander across is still a line


def test_a_track_on_a_line_and_a_circle():
    s = np.linspace(0.0, 50.0, 200)
    assert stays_on_a_line(np.column_stack([3.0 * s, -2.0 * s]))  # any direction
    theta = np.linspace(0.0, 2 * math.pi, 200)
    assert not stays_on_a_line(np.column_stack([50.0 * np.cos(theta), 50.0 * np.sin(theta)]))
    assert stays_on_a_line(np.column_stack([np.cos(theta), np.sin(theta)]))  # 1 m: GPS wander, not a turn
    assert stays_on_a_line(np.zeros((5, 2)))  # not moving at all is planar (nothing leaves the line)


@pytest.fixture(scope="module")
def mission_rows() -> s3.LogRows:
    rng = np.random.default_rng(5)
    return s3.simulate_log(s3.FlightPlan(waypoints=s3.random_mission(rng, n_waypoints=4), laps=1), rng)


def test_a_mission_log_is_3d_and_a_log_flown_along_east_only_is_planar(mission_rows, tmp_path):
    mission = f3.write_tlog(mission_rows, tmp_path / "mission.tlog")
    choice = choose_frame(mission)
    assert choice.frame == "3d" and choice.streams is not None  # read once: the streams are kept
    pose = mission_rows.pose.copy()
    pose[:, 0] = 0.0  # north always 0: the planar vehicle's track
    planar = f3.write_tlog(dataclasses.replace(mission_rows, pose=pose), tmp_path / "planar.tlog")
    assert choose_frame(planar).frame == "planar"
    assert choose_frame(planar, "3d").frame == "3d"


def test_csv_frames_and_formats_without_a_planar_reader(mission_rows, tmp_path):
    assert choose_frame(MISSIONS / "square.csv").frame == "planar"
    assert choose_frame(f3.write_csv3d(mission_rows, tmp_path / "m.csv")).frame == "3d"
    assert choose_frame(f3.write_dataflash(mission_rows, tmp_path / "m.bin")).frame == "3d"
    with pytest.raises(DemoFormatError, match="3-D only"):
        choose_frame(tmp_path / "m.bin", "planar")
