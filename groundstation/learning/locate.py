"""Where each learned subgoal is: once the partitions are found, each subgoal is located again, among the observed
poses near it, by the likelihood of its own observations under a sharper controller.

The sampler's likelihood is forgiving on purpose (in 3-D the horizontal and heading errors fade within
``Gains3D.arrival_m`` = 9 m of a subgoal: a vehicle that has arrived and turns toward the next waypoint says
nothing against this one), so that the partitions come out right; but within that radius it cannot tell the
corner the vehicle turned at from a point a few metres short of it, and the subgoal sampled is any candidate there
(2-5 m off on generated ArduCopter flights). With the partition fixed, its subgoal is the observed pose, within
the frame's merge tolerance of the sampled one, that maximises the summed log-likelihood of the partition's
observations under the locating controller (the same law with the fading shrunk to 2 m, ArduCopter's WPNAV_RADIUS,
within which a waypoint counts as reached), the locality term and the outlier floor as in the sampler. The poses
tried are the observed ones thinned on a fine grid (a quarter of the candidate cells, at most
:data:`MAX_POSES`), so every subgoal is still an observed state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from bnirl.likelihood import with_outliers
from groundstation.learning.candidates import reduce_candidates, within
from groundstation.learning.controller import action_sq_distances

if TYPE_CHECKING:
    from groundstation.ingest.track import Demonstration
    from groundstation.learning.controller import Controller

AFTER_S = 10.0
"""The observations near a subgoal in the seconds after each of its visits count too: the sampler's forgiving
likelihood often hands the last metres before a corner to the next subgoal, and those metres say where the corner
is."""
MAX_POSES = 120
"""Most poses tried per subgoal."""
MAX_OBSERVATIONS = 800
"""Most observations of a partition used (evenly spaced), so that long flights stay fast."""
FINE = 4.0
"""The grid of the poses tried is the candidate grid divided by this."""


def _just_after(mine: np.ndarray, segment: np.ndarray, samples: int) -> np.ndarray:
    """(N,) the samples within ``samples`` after the end of a run of ``mine`` (same segment)."""
    ends = np.flatnonzero(mine[:-1] & ~mine[1:]) + 1
    out = np.zeros(mine.shape[0], dtype=bool)
    for e in ends.tolist():
        stop = min(mine.shape[0], e + samples)
        out[e:stop] = segment[e:stop] == segment[e - 1]
    return out


def locate_subgoals(
    demo: Demonstration,
    observation_subgoal: np.ndarray,
    subgoal_pose: np.ndarray,
    controller: Controller,
    scales: Any,
    alpha: float,
    locality_per_m: float,
    outlier_nats: float,
    backend: str = "auto",
) -> np.ndarray:
    """``(K, D)`` the located pose of each subgoal (module docstring); a subgoal without observations or without
    observed poses near it keeps its pose."""
    frame = demo.frame
    located = np.array(subgoal_pose, dtype=np.float64, copy=True).reshape(-1, frame.dim)
    cols = list(frame.position_columns())
    resolution = tuple(r / FINE for r in frame.candidate_resolution)
    after = int(round(AFTER_S * demo.rate_hz))
    for k in range(located.shape[0]):
        mine = observation_subgoal == k
        if not mine.any():
            continue
        near = within(demo.pose, located[k][None, :], frame, frame.merge_tolerance)[:, 0]
        members = np.flatnonzero(mine | (near & _just_after(mine, demo.segment, after)))
        if members.size > MAX_OBSERVATIONS:
            members = members[np.linspace(0, members.size - 1, MAX_OBSERVATIONS).round().astype(np.int64)]
        poses = reduce_candidates(demo.pose, frame, resolution, MAX_POSES, near).pose
        d2 = action_sq_distances(controller, demo.pose[members], demo.vel[members], poses, scales, backend=backend)
        loglik = -alpha * d2
        if locality_per_m > 0:
            gap = demo.pose[members][:, None, cols] - poses[None, :, cols]
            loglik -= locality_per_m * np.sqrt(np.einsum("ngk,ngk->ng", gap, gap))
        if outlier_nats > 0:
            with_outliers(loglik, outlier_nats, out=loglik)
        located[k] = poses[int(np.argmax(loglik.sum(axis=0)))]
    return located
