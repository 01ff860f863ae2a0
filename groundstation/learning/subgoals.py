"""Subgoals a user can fly: the posterior mode, optionally merged and filtered, and its visit order (any frame).

From the posterior mode (a partition of the observations, one candidate subgoal per partition):

0. (optional, off by default) a visit that turns away farther than ``reach`` from its subgoal gets a subgoal of
   its own where it turned (:func:`split_unreached`);
1. partitions whose subgoals lie within ``merge_tolerance`` of each other on every axis of the frame (planar:
   15 cm in position and 30 degrees of roll; 3-D: 8 m horizontally, 2.5 m vertically, any heading) are merged,
   transitively (the merged subgoal is the pose of its best-supported member, so it stays an observed pose);
2. merged subgoals explaining less than ``min_support`` of the observations, or less than ``min_support_s``
   seconds of them, are dropped (their observations are left unexplained, label -1);
3. the demonstration is read in time order as runs of subgoal labels; a run is a visit if the demonstration
   comes within ``visit_radius_m`` of the subgoal during it (or in the ``VISIT_LOOKAHEAD_S`` after it: a
   pass-through corner is reached as the next leg's label takes over) and lasts at least ``min_visit_s``; the
   visits, with consecutive repeats collapsed, are the visit ``sequence``. Transit labelled with a subgoal it
   never reaches (two stations in line) is not a visit;
4. subgoals are numbered in order of first visit; those never visited long enough go last, by first appearance.

Steps 0-2 are the post-processing; :meth:`SubgoalSettings.raw` switches them off, so the result is the
posterior mode as sampled (``gcs learn --raw``). Step 3 only reads the mode.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from groundstation.frames import PLANAR, Frame
from groundstation.learning.candidates import within
from vehicle_sim.protocol.angles import wrap_angle
from vehicle_sim.protocol.geodesy import Home, global_from_offsets

VISIT_LOOKAHEAD_S = 0.25


@dataclass(frozen=True)
class Subgoal:
    """One learned subgoal: a pose in the world (metres east, up, north of home; roll, yaw), its share of the
    demonstration, its frame, and its latitude/longitude when the home is known.

    The planar frame's ``(y, z, theta)`` are ``(east_m, up_m, roll_rad)``, the 3-D frame's ``(x, y, z, yaw)``
    ``(north_m, east_m, up_m, yaw_rad)``; the other world quantities are 0."""

    east_m: float
    up_m: float
    roll_rad: float
    """Roll, radians, wrapped to (-pi, pi] (the planar frame's theta)."""
    support: float
    """Fraction of the observations explained by this subgoal, in (0, 1]."""
    north_m: float = 0.0
    yaw_rad: float = 0.0
    """Heading from north toward east, wrapped to (-pi, pi] (the 3-D frame's yaw)."""
    frame: Frame = field(default=PLANAR)
    lat_deg: float | None = None
    lon_deg: float | None = None
    kind: str | None = None
    """What the subgoal is to the flight (:mod:`~groundstation.learning.kinds`: ``takeoff``, ``waypoint``,
    ``hover``, ``land``), when the frame's settings label subgoals (3-D); None otherwise."""
    hold_s: float = 0.0
    """The longest time the vehicle held at the subgoal in one stretch (with ``kind``)."""

    @classmethod
    def from_pose(cls, frame: Frame, pose: np.ndarray, support: float, home: Home | None = None) -> Subgoal:
        """The subgoal at a pose in ``frame``'s columns (the angle wrapped), with its lat/lon when ``home`` is given."""
        world = {name: float(pose[k]) for k, name in enumerate(frame.world)}
        angle = frame.world[frame.angle]
        world[angle] = float(wrap_angle(world[angle]))
        lat = lon = None
        if home is not None:
            lat_a, lon_a = global_from_offsets(world.get("north", 0.0), world.get("east", 0.0), home)
            lat, lon = float(lat_a), float(lon_a)
        return cls(
            east_m=world.get("east", 0.0),
            up_m=world.get("up", 0.0),
            roll_rad=world.get("roll", 0.0),
            support=float(support),
            north_m=world.get("north", 0.0),
            yaw_rad=world.get("yaw", 0.0),
            frame=frame,
            lat_deg=lat,
            lon_deg=lon,
        )

    def pose(self) -> tuple[float, ...]:
        """The subgoal in its frame's columns."""
        world = {
            "north": self.north_m,
            "east": self.east_m,
            "up": self.up_m,
            "roll": self.roll_rad,
            "yaw": self.yaw_rad,
        }
        return tuple(world[name] for name in self.frame.world)

    def as_json(self) -> dict[str, float | str]:
        """The ``gcs learn --json`` form: the frame's pose names (planar ``y, z, theta``; 3-D ``x, y, z, yaw``),
        ``support``, ``lat, lon, alt_m`` (degrees, metres above home) when the home is known, and ``kind`` and
        ``hold_s`` when the subgoal is labelled."""
        out: dict[str, float | str] = dict(zip(self.frame.pose_names, self.pose(), strict=True))
        out["support"] = self.support
        if self.lat_deg is not None and self.lon_deg is not None:
            out.update(lat=self.lat_deg, lon=self.lon_deg, alt_m=self.up_m)
        if self.kind is not None:
            out.update(kind=self.kind, hold_s=round(self.hold_s, 2))
        return out


@dataclass(frozen=True)
class SubgoalSettings:
    """Tolerances of the post-processing (module docstring); per-axis values follow the frame's axes, None: the
    frame's default."""

    merge_tolerance: tuple[float, ...] | None = None
    """Merge partitions whose subgoals are this close on every axis (None: the frame's)."""
    merge: bool = True
    """False: never merge (the raw mode)."""
    min_support: float = 0.0
    """Drop subgoals explaining less than this fraction of the observations."""
    min_support_s: float = 0.25
    """Drop subgoals explaining less than this many seconds of observations."""
    visit_radius_m: float | None = 0.1
    """A visit must come this close to its subgoal (None: any run long enough is a visit)."""
    min_visit_s: float = 0.1
    reach: tuple[float, ...] | None = None
    """Step 0 (:func:`split_unreached`): a visit ending farther than this from its subgoal on an axis, at a turn,
    did not reach it. None: off."""

    def raw(self) -> SubgoalSettings:
        """The same visit rule without merging, dropping or splitting: the posterior mode's partitions as sampled."""
        return SubgoalSettings(
            merge=False,
            min_support=0.0,
            min_support_s=0.0,
            visit_radius_m=self.visit_radius_m,
            min_visit_s=self.min_visit_s,
        )

    @property
    def is_raw(self) -> bool:
        """Nothing merged, dropped or split."""
        return not self.merge and self.min_support <= 0 and self.min_support_s <= 0 and self.reach is None


RAW = SubgoalSettings().raw()
"""The planar post-processing switched off: the posterior mode's partitions as sampled."""


@dataclass(frozen=True)
class SubgoalResult:
    """Subgoals with the visit sequence and each observation's subgoal."""

    subgoals: tuple[Subgoal, ...]
    sequence: tuple[int, ...]
    observation_subgoal: np.ndarray
    """(N,) subgoal index of each observation, -1 where its partition was dropped."""
    partition_subgoal: np.ndarray
    """(K,) subgoal index of each posterior-mode partition, -1 if dropped (split partitions not included)."""


def merge_groups(poses: np.ndarray, frame: Frame, tolerance: tuple[float, ...] | None) -> np.ndarray:
    """Group id of each partition's subgoal pose ``(K, D)``: connected components of 'within ``tolerance``'
    (:func:`~groundstation.learning.candidates.within`), each named by its lowest member; None: no merging."""
    k = poses.shape[0]
    group = np.arange(k)
    if tolerance is None or k < 2:
        return group
    close = within(poses, poses, frame, tolerance)
    for a in range(k):  # label propagation: every member takes the lowest label it is connected to
        if group[a] != a:
            continue
        members = np.zeros(k, dtype=bool)
        members[a] = True
        frontier = members.copy()
        while frontier.any():
            reached = close[frontier].any(axis=0) & ~members
            members |= reached
            frontier = reached
        group[members] = a
    return group


def split_unreached(
    labels: np.ndarray,
    partition_pose: np.ndarray,
    obs_pose: np.ndarray,
    turning: np.ndarray,
    rate_hz: float,
    frame: Frame,
    reach: tuple[float, ...],
    min_visit_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Give every visit that turns away before reaching its subgoal a subgoal of its own, where it turned.

    A visit is a run of consecutive observations of one partition lasting at least ``min_visit_s``. Under
    action comparison a point beyond a waypoint, on the same line, explains the leg to it as well as the
    waypoint does (another leg may pass there later); but a subgoal is a state the demonstrator reaches. A run
    that ends farther than ``reach`` from its subgoal on some axis, at a turning point (``turning`` within
    ``min_visit_s``) or at the end of the demonstration, is relabelled with a new partition whose subgoal is the
    run's last pose. A run that merely hands over to another partition mid-leg is left alone. Returns the new
    labels and partition poses."""
    n = labels.shape[0]
    min_len = max(1, int(math.ceil(min_visit_s * rate_hz - 1e-9)))
    cuts = np.flatnonzero(np.diff(labels)) + 1
    starts, ends = np.concatenate([[0], cuts]), np.concatenate([cuts, [n]])
    out = labels.copy()
    poses = list(partition_pose)
    for start, end in zip(starts, ends, strict=True):
        goal, last = partition_pose[labels[start]], obs_pose[end - 1]
        far = not within(last[None, :], goal[None, :], frame, reach)[0, 0]
        turned = end == n or turning[max(0, end - 1 - min_len) : end + min_len].any()
        if end - start >= min_len and far and turned:
            poses.append(last)
            out[start:end] = len(poses) - 1
    return out, np.array(poses).reshape(-1, frame.dim)


def visit_sequence(
    obs_group: np.ndarray,
    positions: np.ndarray | None,
    group_pose: dict[int, np.ndarray],
    position_columns: tuple[int, ...],
    rate_hz: float,
    settings: SubgoalSettings,
) -> list[int]:
    """Groups visited in time order (module docstring, step 3), repeats collapsed."""
    min_len = max(1, int(math.ceil(settings.min_visit_s * rate_hz - 1e-9)))
    ahead = int(round(VISIT_LOOKAHEAD_S * rate_hz))
    change = np.flatnonzero(np.diff(obs_group)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [obs_group.shape[0]]])
    check = settings.visit_radius_m is not None
    cols = list(position_columns)
    seq: list[int] = []
    for s, e in zip(starts, ends, strict=True):
        g = int(obs_group[s])
        if g < 0 or e - s < min_len:
            continue
        if check and positions is not None:
            near = positions[s : e + ahead][:, cols] - group_pose[g][None, cols]
            dist = np.hypot(near[:, 0], near[:, 1]) if len(cols) == 2 else np.sqrt(np.sum(near * near, axis=1))
            if np.min(dist) > settings.visit_radius_m:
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
    frame: Frame = PLANAR,
    home: Home | None = None,
    turning: np.ndarray | None = None,
) -> SubgoalResult:
    """Merge, filter and order the posterior mode's subgoals (module docstring). ``positions`` (N, D) are the
    observations' poses, for the visit rule and step 0 (without them every run long enough is a visit and step
    0 is skipped), ``turning`` (N,) where the motion changes (step 0), ``home`` gives the subgoals their latitude
    and longitude."""
    n = labels.shape[0]
    k_mode = partition_candidate.shape[0]
    poses = candidate_pose[partition_candidate]
    if settings.reach is not None and positions is not None:
        reach = frame.per_axis(settings.reach, "reach")
        mask = turning if turning is not None else np.zeros(n, dtype=bool)
        labels, poses = split_unreached(labels, poses, positions, mask, rate_hz, frame, reach, settings.min_visit_s)
    k = poses.shape[0]
    counts = np.bincount(labels, minlength=k).astype(float)
    tolerance = (
        (frame.per_axis(settings.merge_tolerance, "merge tolerance") or frame.merge_tolerance)
        if settings.merge
        else None
    )
    group = merge_groups(poses, frame, tolerance)
    roots = np.unique(group)
    group_support = {int(r): counts[group == r].sum() / n for r in roots}
    min_frac = max(settings.min_support, settings.min_support_s * rate_hz / max(n, 1))
    kept = [int(r) for r in roots if group_support[int(r)] >= min_frac - 1e-12]
    group_pose = {}  # a merged group's pose: its best-supported member partition's subgoal
    for r in kept:
        members = np.flatnonzero(group == r)
        group_pose[r] = poses[members[np.argmax(counts[members])]]
    part_group = np.array([int(group[j]) if int(group[j]) in group_pose else -1 for j in range(k)], dtype=np.int64)
    obs_group = part_group[labels] if k else np.full(n, -1, dtype=np.int64)
    visits = settings if positions is not None else dataclasses.replace(settings, visit_radius_m=None)
    seq_groups = visit_sequence(obs_group, positions, group_pose, frame.position_columns(), rate_hz, visits)
    order = list(dict.fromkeys(seq_groups))
    first_seen = {r: int(np.argmax(obs_group == r)) for r in kept}
    order += sorted((r for r in kept if r not in order), key=first_seen.__getitem__)
    index_of = {g: i for i, g in enumerate(order)}
    subgoals = tuple(Subgoal.from_pose(frame, group_pose[g], group_support[g], home) for g in order)
    remap = np.array([index_of.get(int(g), -1) for g in part_group], dtype=np.int64)
    return SubgoalResult(
        subgoals=subgoals,
        sequence=tuple(index_of[g] for g in seq_groups),
        observation_subgoal=remap[labels] if k else np.full(n, -1, dtype=np.int64),
        partition_subgoal=remap[:k_mode],
    )


def merge_located(
    result: SubgoalResult, poses: np.ndarray, frame: Frame, tolerance: tuple[float, ...], home: Home | None = None
) -> tuple[SubgoalResult, np.ndarray]:
    """Subgoals whose new poses ``(K, D)`` (located after post-processing) came within ``tolerance`` of each other
    merged as in step 1 (the best-supported member's pose, supports added); renumbered by first visit, the
    sequence mapped and collapsed. Returns the result and its poses."""
    k = len(result.subgoals)
    group = merge_groups(poses, frame, tolerance)
    if np.unique(group).shape[0] == k:
        return result, poses
    support = np.array([s.support for s in result.subgoals])
    mapped = [int(group[j]) for j in result.sequence]
    sequence_groups = [g for i, g in enumerate(mapped) if i == 0 or g != mapped[i - 1]]
    order = list(dict.fromkeys(sequence_groups)) + [int(g) for g in dict.fromkeys(group.tolist()) if g not in mapped]
    new_index = {g: i for i, g in enumerate(order)}
    merged, merged_poses = [], []
    for g in order:
        members = np.flatnonzero(group == g)
        best = members[np.argmax(support[members])]
        merged_poses.append(poses[best])
        merged.append(
            dataclasses.replace(
                Subgoal.from_pose(frame, poses[best], float(support[members].sum()), home),
                kind=result.subgoals[best].kind,
                hold_s=result.subgoals[best].hold_s,
            )
        )
    remap = np.array([new_index[int(group[j])] for j in range(k)] + [-1], dtype=np.int64)
    return (
        SubgoalResult(
            subgoals=tuple(merged),
            sequence=tuple(new_index[g] for g in sequence_groups),
            observation_subgoal=remap[result.observation_subgoal],
            partition_subgoal=remap[result.partition_subgoal],
        ),
        np.array(merged_poses).reshape(-1, frame.dim),
    )
