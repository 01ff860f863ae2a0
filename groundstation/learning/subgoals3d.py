"""3-D subgoals a user can fly: the posterior mode merged, filtered and ordered.

The planar learner's post-processing (:mod:`groundstation.learning.subgoals`: merge nearby subgoals, drop
weakly supported ones, read the visit sequence, number by first visit), with 3-D tolerances: subgoals within
``merge_horizontal_m`` horizontally and ``merge_vertical_m`` vertically (and ``merge_yaw_rad``; any heading by
default) merge transitively, keeping the best-supported member's pose (an observed pose); the visit sequence
is read by the planar learner's own function. :func:`split_unreached` is an optional first step (off by
default, see docs/learning3d.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from groundstation.learning.subgoals import SubgoalSettings, _visit_sequence
from vehicle_sim.protocol.angles import wrap_angle
from vehicle_sim.protocol.geodesy import Home, global_from_offsets


@dataclass(frozen=True)
class Subgoal3D:
    """One learned subgoal: metres north, east, up of home, heading, its share of the flight; global if known."""

    north_m: float
    east_m: float
    up_m: float
    yaw_rad: float
    """Heading from north toward east, wrapped to (-pi, pi]."""
    support: float
    """Fraction of the observations explained by this subgoal."""
    lat_deg: float | None = None
    lon_deg: float | None = None

    def as_json(self) -> dict[str, float]:
        """The output contract: ``x, y, z`` (north, east, up m), ``yaw``, ``support``, and ``lat, lon, alt_m``
        (degrees, metres above home) when the flight's home is known."""
        out = {"x": self.north_m, "y": self.east_m, "z": self.up_m, "yaw": self.yaw_rad, "support": self.support}
        if self.lat_deg is not None and self.lon_deg is not None:
            out.update(lat=self.lat_deg, lon=self.lon_deg, alt_m=self.up_m)
        return out


@dataclass(frozen=True)
class Subgoal3DSettings:
    """Tolerances of the post-processing (module docstring)."""

    merge_horizontal_m: float = 8.0
    merge_vertical_m: float = 2.5
    merge_yaw_rad: float = math.pi
    min_support: float = 0.01
    min_visit_s: float = 2.0
    reach_horizontal_m: float = math.inf
    """A visit ending farther than this from its subgoal, at a turn, did not reach it (:func:`split_unreached`;
    off by default: with the locality term it only adds subgoals, see docs/learning3d.md; 15 m to try it)."""
    reach_vertical_m: float = math.inf


RAW_3D = Subgoal3DSettings(merge_horizontal_m=-1.0, merge_vertical_m=-1.0, min_support=0.0)
"""No merging and no dropping: the posterior mode's partitions as sampled (``gcs learn --raw``)."""


@dataclass(frozen=True)
class Subgoal3DResult:
    """Subgoals with the visit sequence and each observation's subgoal."""

    subgoals: tuple[Subgoal3D, ...]
    sequence: tuple[int, ...]
    observation_subgoal: np.ndarray
    """(N,) subgoal index of each observation, -1 where its partition was dropped."""


def merge_groups_3d(poses: np.ndarray, settings: Subgoal3DSettings) -> np.ndarray:
    """Group id of each partition's subgoal pose ``(K, 4)``: connected components of 'within tolerance'."""
    dh = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
    dv = np.abs(poses[:, None, 2] - poses[None, :, 2])
    dyaw = np.abs(wrap_angle(poses[:, None, 3] - poses[None, :, 3]))
    close = (dh <= settings.merge_horizontal_m) & (dv <= settings.merge_vertical_m) & (dyaw <= settings.merge_yaw_rad)
    from scipy.sparse.csgraph import connected_components  # 0.13 s to import: only when merging

    return connected_components(close, directed=False)[1]


def split_unreached(
    labels: np.ndarray,
    partition_pose: np.ndarray,
    obs_pose: np.ndarray,
    turning: np.ndarray,
    rate_hz: float,
    settings: Subgoal3DSettings,
) -> tuple[np.ndarray, np.ndarray]:
    """Give every visit that turns away before reaching its subgoal a subgoal of its own, where it turned.

    A visit is a run of consecutive observations of one partition lasting at least ``min_visit_s``. Under
    action comparison a point beyond a waypoint, on the same line, explains the leg to it as well as the
    waypoint does (another leg may pass there later); but a subgoal is a state the demonstrator reaches. A run
    that ends more than ``reach_horizontal_m`` or ``reach_vertical_m`` from its subgoal, at a turning point
    (``turning``, e.g. :func:`~groundstation.learning.candidates3d.turning_points`, within ``min_visit_s``) or at
    the end of the flight, is relabelled with a new partition whose subgoal is the run's last pose. A run that
    merely hands over to another partition mid-leg is left alone. Returns the new labels and partition poses.
    """
    n = labels.shape[0]
    min_len = max(1, int(math.ceil(settings.min_visit_s * rate_hz - 1e-9)))
    cuts = np.flatnonzero(np.diff(labels)) + 1
    starts, ends = np.concatenate([[0], cuts]), np.concatenate([cuts, [n]])
    out = labels.copy()
    poses = list(partition_pose)
    for start, end in zip(starts, ends, strict=True):
        goal, last = partition_pose[labels[start]], obs_pose[end - 1]
        far = (
            math.hypot(last[0] - goal[0], last[1] - goal[1]) > settings.reach_horizontal_m
            or abs(last[2] - goal[2]) > settings.reach_vertical_m
        )
        turned = end == n or turning[max(0, end - 1 - min_len) : end + min_len].any()
        if end - start >= min_len and far and turned:
            poses.append(last)
            out[start:end] = len(poses) - 1
    return out, np.array(poses).reshape(-1, 4)


def postprocess_3d(
    labels: np.ndarray,
    partition_pose: np.ndarray,
    obs_pose: np.ndarray,
    turning: np.ndarray,
    rate_hz: float,
    home: Home | None = None,
    settings: Subgoal3DSettings = Subgoal3DSettings(),
) -> Subgoal3DResult:
    """Split unreached visits, merge, filter and order the posterior mode's subgoals (module docstring).

    ``partition_pose`` (K, 4) is each partition's subgoal pose, ``obs_pose`` (N, 4) the observations' poses and
    ``turning`` (N,) where the motion changes (see :func:`split_unreached`).
    """
    n = labels.shape[0]
    labels, poses = split_unreached(labels, partition_pose, obs_pose, turning, rate_hz, settings)
    k = poses.shape[0]
    counts = np.bincount(labels, minlength=k).astype(float)
    group = merge_groups_3d(poses, settings)
    support = np.bincount(group, weights=counts) / n
    kept = support >= settings.min_support
    part_group = np.where(kept[group], group, -1)
    obs_group = part_group[labels]
    # the planar reading of the sequence (runs under min_visit_s are flicker), without its visit-radius check
    seq_groups = _visit_sequence(obs_group, None, {}, rate_hz, SubgoalSettings(min_visit_s=settings.min_visit_s))
    # number by first visit; kept groups never visited long enough go last, by first appearance
    order = list(dict.fromkeys(seq_groups))
    first_seen = {int(gr): int(np.argmax(obs_group == gr)) for gr in np.flatnonzero(kept)}
    order += sorted((gr for gr in first_seen if gr not in order), key=first_seen.__getitem__)
    subgoals = []
    for gr in order:
        members = np.flatnonzero(group == gr)
        pose = poses[members[np.argmax(counts[members])]]
        lat = lon = None
        if home is not None:
            lat_a, lon_a = global_from_offsets(pose[0], pose[1], home)
            lat, lon = float(lat_a), float(lon_a)
        subgoals.append(
            Subgoal3D(
                float(pose[0]), float(pose[1]), float(pose[2]), float(wrap_angle(pose[3])), float(support[gr]), lat, lon
            )
        )
    index_of = np.full(max(k, 1), -1, dtype=np.int64)
    for i, gr in enumerate(order):
        index_of[group == gr] = i
    return Subgoal3DResult(
        subgoals=tuple(subgoals),
        sequence=tuple(order.index(gr) for gr in seq_groups),
        observation_subgoal=index_of[labels] if k else np.full(n, -1, dtype=np.int64),
    )
