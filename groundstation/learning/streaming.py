"""Learning while the demonstration goes on: the one learner kept up to date as samples arrive.

:class:`StreamingLearner` takes raw samples in arrival order (:meth:`~StreamingLearner.extend`) and, on each
:meth:`~StreamingLearner.update`, brings its posterior mode up to date with everything received:

1. the whole raw track is resampled again (:func:`~groundstation.ingest.track.resample`, O(N): a demonstration at
   the learning rate is what the offline learner sees, samples near the end change as the smoothing window
   fills), on a smoothing grid whose step is held while the samples' median interval stays within
   :data:`DT_HOLD` of it (the offline learner's step is the final median, so observations already seen keep
   their values instead of all shifting a little with every sample);
2. candidates are reduced again from the resampled poses (bounded as always); the action-error matrix ``d2[N, G]``
   is carried over where both the observation and the candidate are unchanged, and only the new or changed rows
   and columns are evaluated, through the same compiled CasADi pair function. The demonstration's action scales
   (its speed and turn rate, which normalise every entry) are held while they stay within
   :data:`SCALE_HOLD` of the held ones, and all of ``d2`` is evaluated again when they move further;
3. the sampler continues from the previous mode: the observations seen before keep their partitions, the new
   ones join the last observation's, and a few sweeps (with merge-split moves and polish) move on from there.

:meth:`~StreamingLearner.finish` is the end of the demonstration: the mode the stream arrived at, compared with
what the offline learner (``gcs learn`` of the same recording, same settings and seed) finds. The offline pass
reuses the stream's ``d2`` (the demonstration, candidates and exact scales being the same, its entries are the
ones ``gcs learn`` evaluates; the entries that differ, as those of held scales, are evaluated again), so it costs
the offline sampler's time only. When the two agree (same subgoal count and visit order, subgoals within 2 cm and
5 degrees) the stream's mode was right; otherwise the offline result is the answer, and :class:`Finished` says
so.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bnirl.likelihood import action_comparison_loglik, with_outliers
from bnirl.sampler import gibbs_sample
from groundstation.frames import Frame
from groundstation.ingest.errors import MIN_SAMPLES, DemoFormatError
from groundstation.ingest.track import Demonstration, RawTrack, resample
from groundstation.learning.candidates import near_matrix, reduce_candidates
from groundstation.learning.controller import action_sq_distances
from groundstation.learning.pipeline import (
    ActionDistances,
    LearnResult,
    LearnSettings,
    learn_from_distances,
    sampler_settings,
    subgoal_distances_m,
)
from groundstation.learning.subgoals import postprocess
from groundstation.learning.turning import turning_points

UPDATE_SWEEPS = 3
"""Sweeps run per update, from the previous mode (the offline learner's default is 15-50 from scratch)."""
DT_HOLD = 0.01
"""Relative change of the samples' median interval within which the stream keeps its smoothing grid's step (and
with it the values of the observations already seen)."""
SCALE_HOLD = 0.1
"""Relative change of the action-scale parameters within which the stream keeps the held ones (and its ``d2``)."""
AGREE_POSITION_M = 0.02
AGREE_ANGLE_RAD = math.radians(5.0)
"""The stream's final mode agrees with the offline one when every subgoal is within these of its counterpart."""


@dataclass(frozen=True)
class StreamState:
    """What one update published: the current mode and how far behind the stream it was."""

    result: LearnResult
    samples: int
    """Raw samples included."""
    newest_t_s: float
    """Source time of the newest raw sample included."""
    update_s: float
    """Wall time the update took."""
    rows_evaluated: int
    """Entries of ``d2`` evaluated by this update (the rest were carried over)."""


@dataclass(frozen=True)
class Finished:
    """The end of a streamed demonstration: the answer, the stream's own last mode, whether they agreed."""

    result: LearnResult
    streamed: LearnResult | None
    agreed: bool
    """The stream's mode is the offline learner's (module docstring); when False the result is the offline one."""


def same_subgoals(a: LearnResult, b: LearnResult) -> bool:
    """Same count and visit order, every subgoal within :data:`AGREE_POSITION_M` / :data:`AGREE_ANGLE_RAD`."""
    if len(a.subgoals) != len(b.subgoals) or a.sequence != b.sequence:
        return False
    for s, t in zip(a.subgoals, b.subgoals, strict=True):
        p, q = np.array([s.north_m, s.east_m, s.up_m]), np.array([t.north_m, t.east_m, t.up_m])
        angles = (s.roll_rad - t.roll_rad, s.yaw_rad - t.yaw_rad)
        if (
            np.linalg.norm(p - q) > AGREE_POSITION_M
            or max(abs(math.remainder(d, 2 * math.pi)) for d in angles) > AGREE_ANGLE_RAD
        ):
            return False
    return True


class StreamingLearner:
    """The learner of one frame, fed raw samples as they arrive (module docstring)."""

    def __init__(self, settings: LearnSettings, source: str = "stream") -> None:
        self.settings = settings
        self.frame: Frame = settings.frame
        self.source = source
        self._t: list[float] = []
        self._pose: list[tuple[float, ...]] = []
        self._vel: list[tuple[float, ...]] | None = []
        self._demo: Demonstration | None = None
        self._cand_pose: np.ndarray | None = None
        self._d2: np.ndarray | None = None
        self._scales: Any = None
        self._p: np.ndarray | None = None
        self._dt_s: float | None = None
        self._labels: np.ndarray | None = None
        self._result: LearnResult | None = None
        self._seed_step = 0

    @property
    def samples(self) -> int:
        """Raw samples received."""
        return len(self._t)

    def extend(self, t_s: float, pose: tuple[float, ...], vel: tuple[float, ...] | None = None) -> None:
        """One raw sample (source time, the frame's pose columns, their measured rates or None); samples out of
        time order or repeated are ignored, as a CSV reader refuses them."""
        if self._t and t_s <= self._t[-1]:
            return
        self._t.append(float(t_s))
        self._pose.append(tuple(float(v) for v in pose))
        if self._vel is not None:
            if vel is None or not all(math.isfinite(v) for v in vel):
                self._vel = None  # rates for all samples or none (the CSV's rule)
            else:
                self._vel.append(tuple(float(v) for v in vel))

    def truncate(self, samples: int) -> None:
        """Keep only the first ``samples`` raw samples (the end of a demonstration that was not part of it); the
        next update still reuses what it can."""
        del self._t[samples:], self._pose[samples:]
        if self._vel is not None:
            del self._vel[samples:]

    def raw_track(self) -> RawTrack:
        """Everything received, as the CSV written from it reads back."""
        vel = np.array(self._vel) if self._vel else None
        return RawTrack(np.array(self._t), np.array(self._pose), vel, self.source, frame=self.frame)

    def update(self) -> StreamState | None:
        """Bring the mode up to date with every sample received (module docstring); None while there are too few
        samples for a demonstration."""
        if len(self._t) < MIN_SAMPLES:
            return None
        t0 = time.perf_counter()
        t = np.asarray(self._t)
        dt = float(np.median(np.diff(t)))
        if self._dt_s is None or abs(dt - self._dt_s) > DT_HOLD * self._dt_s:
            self._dt_s = dt
        try:
            demo = resample(self.raw_track(), **self.settings.ingest().resample_options(), source_dt_s=self._dt_s)
        except DemoFormatError:
            return None
        dist, evaluated = self._distances(demo)
        result = self._sample(demo, dist)
        self._demo, self._result = demo, result
        return StreamState(result, len(self._t), self._t[-1], time.perf_counter() - t0, evaluated)

    def _distances(self, demo: Demonstration, exact: bool = False) -> tuple[ActionDistances, int]:
        """Candidates and ``d2`` of the demonstration, reusing the previous update's entries where nothing moved
        (``exact``: with the demonstration's own scales, as the offline learner)."""
        st = self.settings
        t0 = time.perf_counter()
        turning = turning_points(demo.vel, demo.segment, demo.rate_hz) if st.turning_candidates else None
        cands = reduce_candidates(demo.pose, demo.frame, st.candidate_resolution, st.max_candidates, turning)
        scales = st.controller.action_scales(demo.vel)
        p = st.controller.parameters(scales)
        held = self._p
        if not exact and held is not None and np.all(np.abs(p - held) <= SCALE_HOLD * np.abs(held)):
            scales, p = self._scales, held
        old = self._demo
        reuse = self._d2 is not None and old is not None and held is not None and np.array_equal(p, held)
        n, g = demo.n, cands.g
        d2 = np.empty((n, g))
        rows = np.arange(n)
        cols = np.arange(g)
        if reuse:
            assert old is not None and self._d2 is not None and self._cand_pose is not None  # reuse says so
            m = min(old.n, n)
            same_obs = np.zeros(n, dtype=bool)
            same_obs[:m] = np.all(old.pose[:m] == demo.pose[:m], axis=1) & np.all(old.vel[:m] == demo.vel[:m], axis=1)
            index = {tuple(c): k for k, c in enumerate(self._cand_pose)}
            old_col = np.array([index.get(tuple(c), -1) for c in cands.pose])
            kept_obs, kept_cols = np.flatnonzero(same_obs), np.flatnonzero(old_col >= 0)
            d2[np.ix_(kept_obs, kept_cols)] = self._d2[np.ix_(kept_obs, old_col[kept_cols])]
            rows, cols = np.flatnonzero(~same_obs), np.flatnonzero(old_col < 0)
        evaluated = 0
        if rows.size:
            d2[rows] = action_sq_distances(
                st.controller, demo.pose[rows], demo.vel[rows], cands.pose, scales, st.backend
            )
            evaluated += rows.size * g
        if reuse and cols.size:
            done = np.setdiff1d(np.arange(n), rows)
            d2[np.ix_(done, cols)] = action_sq_distances(
                st.controller, demo.pose[done], demo.vel[done], cands.pose[cols], scales, st.backend
            )
            evaluated += done.size * cols.size
        self._d2, self._cand_pose, self._scales, self._p = d2, cands.pose.copy(), scales, p
        return ActionDistances(cands, scales, d2.copy(), turning, time.perf_counter() - t0), evaluated

    def _sample(self, demo: Demonstration, dist: ActionDistances) -> LearnResult:
        """A few sweeps from the previous mode (new observations join the last one's partition)."""
        st = self.settings
        t0 = time.perf_counter()
        loglik = action_comparison_loglik(dist.sq_dist, st.effective_alpha, out=dist.sq_dist)
        if st.locality_per_m > 0:
            loglik -= st.locality_per_m * subgoal_distances_m(demo, dist.candidates.pose)
        if st.effective_outlier_nats > 0:
            with_outliers(loglik, st.effective_outlier_nats, out=loglik)
        sampler = dataclasses.replace(sampler_settings(st, demo.n), sweeps=UPDATE_SWEEPS, chains=1)
        near = None
        if sampler.partition_moves:
            near = near_matrix(
                dist.candidates.pose, demo.frame, demo.frame.per_axis(st.near, "near") or demo.frame.merge_tolerance
            )
        init: str | np.ndarray = "sequential"
        if self._labels is not None:
            prev = self._labels[: demo.n]
            init = np.concatenate([prev, np.full(demo.n - prev.shape[0], prev[-1], dtype=np.int64)])
        self._seed_step += 1
        rng = np.random.default_rng([st.seed, 7_000_000 + self._seed_step])
        posterior = gibbs_sample(loglik, sampler, rng=rng, init=init, near=near)
        self._labels = posterior.labels
        result = postprocess(
            posterior.labels,
            posterior.subgoals,
            dist.candidates.pose,
            demo.rate_hz,
            st.subgoals,
            positions=demo.pose,
            frame=demo.frame,
            home=demo.home,
            turning=dist.turning,
        )
        elapsed = time.perf_counter() - t0
        return LearnResult(
            demo=demo,
            candidates=dist.candidates,
            scales=dist.scales,
            posterior=posterior,
            subgoals=result.subgoals,
            sequence=result.sequence,
            observation_subgoal=result.observation_subgoal,
            partition_subgoal=result.partition_subgoal,
            timing_s={
                "ingest": 0.0,
                "likelihood": dist.elapsed_s,
                "sampling": elapsed,
                "total": dist.elapsed_s + elapsed,
            },
            settings=st,
        )

    def finish(self, track: RawTrack | None = None) -> Finished:
        """The end of the demonstration (module docstring): a last update with every sample received, and the
        offline learner on ``track`` (the recording as written; by default what was received, which is the same
        when the samples were taken as the CSV writes them). DemoFormatError when it holds no demonstration."""
        track = track if track is not None else self.raw_track()
        state = self.update()
        demo = resample(track, **self.settings.ingest().resample_options())
        if self._demo is None or self._demo.n != demo.n:
            self._d2 = None  # not the stream's demonstration: every entry evaluated, as gcs learn does
        dist, _ = self._distances(demo, exact=True)
        offline = learn_from_distances(demo, dist, self.settings)
        streamed = state.result if state is not None else None
        agreed = streamed is not None and same_subgoals(streamed, offline)
        return Finished(streamed if agreed and streamed is not None else offline, streamed, agreed)


def warm_up(settings: LearnSettings) -> float:
    """Load what the first update would otherwise load while the person demonstrates (the compiled sampler and
    the frame's CasADi functions) by learning a short made-up track; returns the seconds it took."""
    t0 = time.perf_counter()
    learner = StreamingLearner(settings, "warm-up")
    dim = settings.frame.dim
    for k in range(int(4 * settings.frame.rate_hz) + MIN_SAMPLES):
        t_s = k / settings.frame.rate_hz
        learner.extend(t_s, tuple(0.1 * t_s if i == 0 else 0.0 for i in range(dim)))
    learner.update()
    return time.perf_counter() - t0
