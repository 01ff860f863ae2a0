"""The one candidate reduction and post-processing in the 3-D frame (outdoor tolerances, turning points,
latitude and longitude), each against its definition."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.frames import FRAME_3D
from groundstation.learning.candidates import cell_representatives, reduce_candidates
from groundstation.learning.subgoals import SubgoalSettings, merge_groups, postprocess, split_unreached
from groundstation.learning.turning import turning_points
from vehicle_sim.protocol.geodesy import Home, offsets_from_home_m

POST_3D = SubgoalSettings(min_support=0.01, min_support_s=0.0, visit_radius_m=None, min_visit_s=2.0)


def corner_track(rate_hz: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """40 s north at 5 m/s, then 40 s east: poses and velocities."""
    t = np.arange(0, 80, 1 / rate_hz)
    north = np.where(t < 40, 5 * t, 200.0)
    east = np.where(t < 40, 0.0, 5 * (t - 40))
    vel = np.column_stack([np.where(t < 40, 5.0, 0.0), np.where(t < 40, 0.0, 5.0), 0 * t, 0 * t])
    pose = np.column_stack([north, east, 20 + 0 * t, np.where(t < 40, 0.0, math.pi / 2)])
    return pose, vel


def test_turning_points_are_the_corner_and_the_ends():
    pose, vel = corner_track()
    mask = turning_points(vel, np.zeros(pose.shape[0], dtype=np.int64), 5.0, window_s=2.0)
    hits = np.flatnonzero(mask)
    corner = 200  # t = 40 s
    assert mask[0] and mask[-1]
    inner = hits[(hits > 0) & (hits < pose.shape[0] - 1)]
    assert inner.min() >= corner - 10 and inner.max() <= corner + 10 and corner in inner
    # a hover is a turning point too
    vel[100:110] = 0.0
    assert turning_points(vel, np.zeros(pose.shape[0], dtype=np.int64), 5.0)[100:110].all()


def test_candidates_are_observed_poses_bounded_and_coarsened():
    rng = np.random.default_rng(1)
    pose = np.column_stack(
        [
            rng.uniform(0, 400, 3000),
            rng.uniform(0, 400, 3000),
            rng.uniform(10, 40, 3000),
            rng.uniform(-math.pi, math.pi, 3000),
        ]
    )
    cands = reduce_candidates(pose, FRAME_3D, max_candidates=200)
    assert cands.g <= 200
    np.testing.assert_array_equal(np.diff(cands.index) > 0, True)
    np.testing.assert_allclose(cands.pose[:, :3], pose[cands.index, :3])
    h, v, r = cands.resolution
    assert h > 2.0 and v <= 2.0 + 1e-12  # horizontal coarsened, vertical capped at 2 m
    # a mask restricts them to its samples
    mask = np.zeros(3000, dtype=bool)
    mask[::10] = True
    assert np.all(reduce_candidates(pose, FRAME_3D, mask=mask).index % 10 == 0)


def test_cell_representative_is_the_member_nearest_the_cell_mean():
    features = np.array([[0.0], [0.9], [0.5], [3.1], [4.2]])
    keys = np.floor(features).astype(np.int64)
    # cells {0, 0.9, 0.5} (mean 0.467: nearest 0.5), {3.1} and {4.2} on their own
    np.testing.assert_array_equal(cell_representatives(features, keys), [2, 3, 4])


def test_merging_is_transitive_within_the_tolerances():
    poses = np.array([[0, 0, 10, 0], [4, 0, 10, 3], [8, 0, 10, 0], [8, 0, 12, 0], [30, 0, 10, 0]], dtype=float)
    groups = merge_groups(poses, FRAME_3D, (5.0, 1.0, math.pi))
    assert groups[0] == groups[1] == groups[2]  # chained through the middle one
    assert len({groups[0], groups[3], groups[4]}) == 3  # 2 m higher; 22 m away


def test_postprocess_orders_by_first_visit_and_drops_flicker():
    rate = 5.0
    labels = np.array([1] * 20 + [0] * 3 + [1] * 5 + [2] * 30 + [1] * 20)  # a 0.6 s flicker of partition 0
    partition_pose = np.array([[50, 0, 10, 0], [0, 0, 10, 0], [100, 0, 10, 0]], dtype=float)
    obs_pose = np.zeros((labels.shape[0], 4))
    obs_pose[:, :3] = partition_pose[labels, :3]  # every visit reaches its subgoal
    home = Home(47.0, 8.0, 400.0)
    settings = SubgoalSettings(min_support=0.05, min_support_s=0.0, visit_radius_m=None, min_visit_s=2.0)
    res = postprocess(labels, np.arange(3), partition_pose, rate, settings, obs_pose, FRAME_3D, home)
    assert [(s.north_m, s.east_m) for s in res.subgoals] == [(0.0, 0.0), (100.0, 0.0)]  # partition 0 dropped
    assert res.sequence == (0, 1, 0)
    assert sum(s.support for s in res.subgoals) == pytest.approx(75 / 78)
    north, east = offsets_from_home_m(res.subgoals[1].lat_deg, res.subgoals[1].lon_deg, home)
    assert float(north) == pytest.approx(100.0, abs=1e-6) and float(east) == pytest.approx(0.0, abs=1e-6)
    js = res.subgoals[1].as_json()
    assert set(js) == {"x", "y", "z", "yaw", "support", "lat", "lon", "alt_m"} and js["alt_m"] == js["z"]
    assert (
        "lat"
        not in postprocess(labels, np.arange(3), partition_pose, rate, POST_3D, frame=FRAME_3D).subgoals[0].as_json()
    )


def test_a_visit_turning_away_before_its_subgoal_gets_one_where_it_ended():
    pose, vel = corner_track()
    turning = turning_points(vel, np.zeros(pose.shape[0], dtype=np.int64), 5.0)
    labels = np.zeros(pose.shape[0], dtype=np.int64)
    labels[200:] = 1
    # the first leg is explained by a point 100 m beyond the corner, on its line: not reached
    partition_pose = np.array([[300.0, 0.0, 20.0, 0.0], [200.0, 200.0, 20.0, math.pi / 2]])
    reach = (15.0, 5.0, math.inf)
    new_labels, poses = split_unreached(labels, partition_pose, pose, turning, 5.0, FRAME_3D, reach, 2.0)
    assert poses.shape[0] == 3 and np.all(new_labels[:200] == 2) and np.all(new_labels[200:] == 1)
    np.testing.assert_allclose(poses[2], pose[199])
    # reached (the corner itself), nothing changes
    partition_pose[0] = pose[199]
    same, poses = split_unreached(labels, partition_pose, pose, turning, 5.0, FRAME_3D, reach, 2.0)
    np.testing.assert_array_equal(same, labels)
    assert poses.shape[0] == 2
    # a leg handed over mid-way (no turn there) to a partition that keeps heading the same way is left alone
    labels2 = labels.copy()
    labels2[100:200] = 2
    partition_pose3 = np.vstack([partition_pose, pose[199]])
    partition_pose3[0] = [300.0, 0.0, 20.0, 0.0]
    out, _ = split_unreached(labels2, partition_pose3, pose, turning, 5.0, FRAME_3D, reach, 2.0)
    np.testing.assert_array_equal(out[:100], 0)
