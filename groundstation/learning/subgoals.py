"""Subgoals a user can fly: the posterior mode, optionally merged and filtered, and its visit order.

From the posterior mode (a partition of the observations, one candidate
subgoal per partition):

1. partitions whose subgoals lie within ``merge_position_m`` in position and
   ``merge_roll_rad`` in wrapped roll of each other are merged (the merged
   subgoal is the pose of its best-supported member, so it stays an observed
   pose);
2. merged subgoals explaining less than ``min_support`` of the observations,
   or less than ``min_support_s`` seconds of them, are dropped (their
   observations are left unexplained, label -1);
3. the demonstration is read in time order as runs of subgoal labels; a run
   is a visit if the demonstration comes within ``visit_radius_m`` of the
   subgoal during it (or in the ``VISIT_LOOKAHEAD_S`` after it: a pass-through
   corner is reached as the next leg's label takes over) and lasts at least
   ``min_visit_s``; the visits, with consecutive repeats collapsed, are the
   visit ``sequence``. Transit labelled with a subgoal it never reaches (two
   stations in line) is not a visit;
4. subgoals are numbered in order of first visit.

Steps 1 and 2 are the post-processing; :data:`RAW` switches them off, so the
result is the posterior mode as sampled (``gcs learn --raw``). Step 3 only
reads the mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle_sim.protocol.angles import wrap_angle


@dataclass(frozen=True)
class Subgoal:
    """One learned subgoal pose in the planar frame, with its share of the demonstration."""

    y_m: float
    """East offset from home, metres."""
    z_m: float
    """Height above home, metres."""
    theta_rad: float
    """Roll, radians, wrapped to [-pi, pi)."""
    support: float
    """Fraction of the observations explained by this subgoal, in (0, 1]."""

    def as_json(self) -> dict[str, float]:
        """The ``gcs learn --json`` form: ``{"y", "z", "theta", "support"}``."""
        return {"y": self.y_m, "z": self.z_m, "theta": self.theta_rad, "support": self.support}


@dataclass(frozen=True)
class SubgoalSettings:
    """Tolerances of the post-processing, documented in the module docstring."""

    merge_position_m: float = 0.15
    """Merge partitions whose subgoals are this close (negative: never merge)."""
    merge_roll_rad: float = math.radians(30.0)
    min_support: float = 0.0
    """Drop subgoals explaining less than this fraction of the observations."""
    min_support_s: float = 0.25
    """Drop subgoals explaining less than this many seconds of observations."""
    visit_radius_m: float = 0.1
    min_visit_s: float = 0.1


RAW = SubgoalSettings(merge_position_m=-1.0, min_support=0.0, min_support_s=0.0)
"""No merging and no dropping: the posterior mode's partitions as sampled."""
VISIT_LOOKAHEAD_S = 0.25


@dataclass(frozen=True)
class SubgoalResult:
    """Subgoals with the visit sequence and each observation's subgoal."""

    subgoals: tuple[Subgoal, ...]
    sequence: tuple[int, ...]
    observation_subgoal: np.ndarray
    """(N,) subgoal index of each observation, -1 where its partition was dropped."""
    partition_subgoal: np.ndarray
    """(K,) subgoal index of each posterior-mode partition, -1 if dropped."""


def _merge_groups(poses: np.ndarray, settings: SubgoalSettings) -> np.ndarray:
    """Union-find over partitions whose subgoal poses are within tolerance; group id per partition."""
    k = poses.shape[0]
    parent = np.arange(k)

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a in range(k):
        for b in range(a + 1, k):
            dpos = math.hypot(poses[a, 0] - poses[b, 0], poses[a, 1] - poses[b, 1])
            droll = abs(float(wrap_angle(poses[a, 2] - poses[b, 2])))
            if dpos <= settings.merge_position_m and droll <= settings.merge_roll_rad:
                ra, rb = find(a), find(b)
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
    return np.array([find(a) for a in range(k)])


def _visit_sequence(
    obs_group: np.ndarray, positions: np.ndarray | None, group_pose: dict, rate_hz: float, settings: SubgoalSettings
) -> list[int]:
    """Groups visited in time order (module docstring, step 3), repeats collapsed."""
    min_len = max(1, int(math.ceil(settings.min_visit_s * rate_hz - 1e-9)))
    ahead = int(round(VISIT_LOOKAHEAD_S * rate_hz))
    change = np.flatnonzero(np.diff(obs_group)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [obs_group.shape[0]]])
    seq: list[int] = []
    for s, e in zip(starts, ends, strict=True):
        g = int(obs_group[s])
        if g < 0 or e - s < min_len:
            continue
        if positions is not None:
            near = positions[s : e + ahead] - group_pose[g][None, :2]
            if np.min(np.hypot(near[:, 0], near[:, 1])) > settings.visit_radius_m:
                continue
        if not seq or seq[-1] != g:
            seq.append(g)
    return seq


def postprocess(
    labels: np.ndarray,
    partition_candidate: np.ndarray,
    candidate_pose: np.ndarray,
    rate_hz: float,
    settings: SubgoalSettings = SubgoalSettings(),
    positions: np.ndarray | None = None,
) -> SubgoalResult:
    """Merge, filter and order the posterior mode's subgoals (see module docstring).

    ``positions`` (N, 2 or 3) are the observations' poses, for the visit rule; without them every run is
    taken to reach its subgoal.
    """
    n = labels.shape[0]
    k = partition_candidate.shape[0]
    poses = candidate_pose[partition_candidate]
    counts = np.bincount(labels, minlength=k).astype(float)
    group = _merge_groups(poses, settings)
    roots = np.unique(group)
    group_support = {int(r): counts[group == r].sum() / n for r in roots}
    min_frac = max(settings.min_support, settings.min_support_s * rate_hz / max(n, 1))
    kept = [int(r) for r in roots if group_support[int(r)] >= min_frac - 1e-12]
    # pose of a merged group: its best-supported member partition's subgoal
    group_pose = {}
    for r in kept:
        members = np.flatnonzero(group == r)
        group_pose[r] = poses[members[np.argmax(counts[members])]]
    part_group = np.array([int(group[j]) if int(group[j]) in group_pose else -1 for j in range(k)])
    obs_group = part_group[labels]
    seq_groups = _visit_sequence(
        obs_group, None if positions is None else np.asarray(positions)[:, :2], group_pose, rate_hz, settings
    )
    # number subgoals by first visit; groups never visited for long enough go last, by first appearance
    order: list[int] = []
    for g in seq_groups:
        if g not in order:
            order.append(g)
    first_seen = {r: int(np.argmax(obs_group == r)) for r in kept}
    order += sorted((r for r in kept if r not in order), key=first_seen.__getitem__)
    index_of = {g: i for i, g in enumerate(order)}
    subgoals = tuple(
        Subgoal(
            y_m=float(group_pose[g][0]),
            z_m=float(group_pose[g][1]),
            theta_rad=float(wrap_angle(group_pose[g][2])),
            support=float(group_support[g]),
        )
        for g in order
    )
    remap = np.array([index_of.get(int(g), -1) for g in part_group], dtype=np.int64)
    return SubgoalResult(
        subgoals=subgoals,
        sequence=tuple(index_of[g] for g in seq_groups),
        observation_subgoal=remap[labels] if k else np.full(n, -1, dtype=np.int64),
        partition_subgoal=remap,
    )
