"""The frame chosen per file: planar CSVs and planar vehicles' logs stay planar, 3-D logs are 3-D."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.frame import (
    LOCAL_ACROSS_MIN_M,
    choose_frame,
    stays_on_the_east_axis,
)
from groundstation.testing import synthetic3d as s3
from groundstation.testing import synthetic3d_files as f3

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def test_only_a_track_along_east_is_planar():
    east = np.linspace(-30.0, 30.0, 200)  # RMS spread 17.4 m
    wobble = 0.8 * np.sin(east)
    assert stays_on_the_east_axis(np.column_stack([wobble, east]))  # GPS wander about the east axis
    assert stays_on_the_east_axis(np.column_stack([0.06 * east + 3.0, east]), ratio=0.07)
    assert not stays_on_the_east_axis(np.column_stack([0.06 * east, east]), ratio=0.05, across_min_m=1.0)
    assert not stays_on_the_east_axis(np.column_stack([east, 0.1 * east]))  # a line north-south
    assert not stays_on_the_east_axis(np.column_stack([-2.0 * east, 3.0 * east]))  # a line at an angle
    theta = np.linspace(0.0, 2 * math.pi, 200)
    square = np.column_stack([2.0 * np.sign(np.cos(theta)), 2.0 * np.sign(np.sin(theta))])  # 4 m indoors
    assert not stays_on_the_east_axis(square, across_min_m=LOCAL_ACROSS_MIN_M)
    assert stays_on_the_east_axis(np.column_stack([np.cos(theta), np.sin(theta)]))  # 1 m: GPS wander
    assert stays_on_the_east_axis(np.zeros((5, 2)))  # not moving at all is planar


@pytest.fixture(scope="module")
def mission_rows() -> s3.LogRows:
    rng = np.random.default_rng(5)
    return s3.simulate_log(s3.FlightPlan(waypoints=s3.random_mission(rng, n_waypoints=4), laps=1), rng)


def test_a_mission_log_is_3d_and_a_log_flown_along_east_only_is_planar(mission_rows, tmp_path):
    mission = f3.write_tlog(mission_rows, tmp_path / "mission.tlog")
    choice = choose_frame(mission)
    assert choice.frame.name == "3d" and choice.streams is not None  # read once: the streams are kept
    pose = mission_rows.pose.copy()
    pose[:, 0] = 0.0  # north always 0: the planar vehicle's track
    planar = f3.write_tlog(dataclasses.replace(mission_rows, pose=pose), tmp_path / "planar.tlog")
    assert choose_frame(planar).frame.name == "planar"
    assert choose_frame(planar, "3d").frame.name == "3d"


def test_csv_frames_and_formats_without_a_planar_reader(mission_rows, tmp_path):
    assert choose_frame(MISSIONS / "square.csv").frame.name == "planar"
    assert choose_frame(f3.write_csv3d(mission_rows, tmp_path / "m.csv")).frame.name == "3d"
    assert choose_frame(f3.write_dataflash(mission_rows, tmp_path / "m.bin")).frame.name == "3d"
    with pytest.raises(DemoFormatError, match="3-D only"):
        choose_frame(tmp_path / "m.bin", "planar")
