"""The learning pipeline, in any frame: demonstration -> candidates -> loglik[N, G] -> sampler -> subgoals.

One learner for both frames: the frame of the demonstration picks the defaults (:meth:`LearnSettings.for_frame`)
and the controller family; everything else (candidate reduction, the likelihood, the sampler with its chains,
merge-split moves and polish, the post-processing) is the same code.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from bnirl.likelihood import action_comparison_loglik, with_outliers
from bnirl.sampler import Posterior, SamplerSettings, sample_chains
from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.ingest.flights import IngestSettings, load_flights
from groundstation.ingest.logstreams import FlightSettings, LogStreams
from groundstation.ingest.track import Demonstration
from groundstation.learning.candidates import Candidates, near_matrix, reduce_candidates
from groundstation.learning.controller import Controller, action_sq_distances, controller_for
from groundstation.learning.controller3d import Gains3D, Proportional3D
from groundstation.learning.controller_planar import PlanarProportional
from groundstation.learning.kinds import KindSettings, subgoal_kinds
from groundstation.learning.locate import locate_subgoals
from groundstation.learning.mission_match import log_mission_json
from groundstation.learning.subgoals import Subgoal, SubgoalResult, SubgoalSettings, merge_located, postprocess
from groundstation.learning.turning import turning_points

DEFAULT_SWEEPS = 50
MIN_SWEEPS = 15
SWEEP_BUDGET = 300_000
"""Default sweeps: ``DEFAULT_SWEEPS``, fewer for long demonstrations (``SWEEP_BUDGET / N``, at least
``MIN_SWEEPS``): with tens of thousands of observations each sweep moves many of them and the mode is
reached within a few sweeps."""
DEFAULT_PARTITION_MOVES = 2
"""Partition-targeted merge-split proposals per sweep on long demonstrations (more than
``PARTITION_MOVES_MIN_N`` observations, where a pair of observations drawn from the data rarely lands in
two same-subgoal partitions); on the planar tuning seeds (all shorter) they did not help, so none below."""
PARTITION_MOVES_MIN_N = 6000
MAX_CHAINS = 2
CHAIN_BUDGET = SWEEP_BUDGET
"""Default chains: two while both together fit ``CHAIN_BUDGET`` observation-sweeps (up to 3,000
observations), else one; the best of two modes had the right count more often on the tuning seeds
(docs/learning.md). They run in two threads (the compiled sweeps release the GIL)."""


@dataclass(frozen=True)
class LearnSettings:
    """Everything that determines a learning run (with ``seed``, it is reproducible). The defaults are the planar
    learner's; :meth:`for_frame` gives each frame's. None: the frame's or the demonstration's default."""

    alpha: float | None = None
    """Confidence of the action-comparison likelihood (eq. 9) on normalised action errors; None: the
    controller's default."""
    eta: float = 0.1
    """Concentration of the Chinese restaurant process prior (eq. 7)."""
    sweeps: int | None = None
    """Gibbs sweeps over all observations; None: :func:`default_sweeps` of the demonstration's length."""
    seed: int = 0
    """Seed of the sampler's random generator."""
    split_merge: int = 2
    """Merge-split proposals per Gibbs sweep (:mod:`bnirl.split_merge`); 0 for plain Gibbs."""
    partition_moves: int | None = None
    """Merge-split proposals per sweep targeted at partitions whose most probable subgoals are within ``near``
    of each other; 0 for none, None: :func:`default_partition_moves` of the demonstration's length."""
    chains: int | None = None
    """Independent chains (seeds ``seed``, then ``[seed, k]``); the mode is the best of their modes.
    None: :func:`default_chains` of the demonstration's length."""
    near: tuple[float, ...] | None = None
    """Per axis of the frame, how near two partitions' subgoals must be for a targeted move; None: the frame's
    merge tolerance."""
    polish: int = 10
    """At most this many sweeps of iterated conditional modes from the best sample to the mode (0: none)."""
    controller: Controller = field(default_factory=PlanarProportional)
    """Closed-loop controller used for action comparison; its frame is the frame these settings learn in."""
    rate_hz: float | None = None
    """Learning rate the demonstration is resampled to."""
    smooth_window_s: float | None = None
    """Savitzky-Golay window for smoothing and differentiation."""
    max_gap_s: float | None = None
    min_segment_s: float | None = None
    flights: FlightSettings = field(default_factory=FlightSettings)
    """How a flight log is split into flights (3-D logs)."""
    candidate_resolution: tuple[float, ...] | None = None
    """Candidate grid cell per axis of the frame."""
    max_candidates: int | None = None
    turning_candidates: bool = False
    """Candidates only where the motion changes (:func:`~groundstation.learning.turning.turning_points`)."""
    locality_per_m: float = 0.0
    """Log-likelihood lost per metre between an observation and a subgoal (:func:`subgoal_distances_m`)."""
    outlier_nats: float | None = None
    """An observation's log-likelihood under any subgoal is at least this far below a perfect match
    (:func:`bnirl.likelihood.with_outliers`); 0: no floor; None: the controller's default."""
    subgoals: SubgoalSettings = field(default_factory=SubgoalSettings)
    locate: Controller | None = None
    """After post-processing, each subgoal is located again by this controller's likelihood of its own
    observations (:mod:`~groundstation.learning.locate`); None: the sampled candidate stays. Not in the raw mode."""
    kinds: KindSettings | None = None
    """Label each subgoal take-off, waypoint, hover or land (:mod:`~groundstation.learning.kinds`); None: no labels."""
    backend: str = "auto"
    """Controller evaluation back end: auto, compiled or vm."""

    def __post_init__(self) -> None:
        for name, value, positive in (
            ("alpha", self.alpha, True),
            ("eta", self.eta, True),
            ("locality_per_m", self.locality_per_m, False),
            ("outlier_nats", self.outlier_nats, False),
        ):
            if value is not None and not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
                raise ValueError(f"{name} must be {'positive' if positive else 'non-negative'}, got {value}")
        if self.chains is not None and self.chains < 1:
            raise ValueError(f"chains must be at least 1, got {self.chains}")
        if self.sweeps is not None and self.sweeps < 1:
            raise ValueError(f"sweeps must be at least 1, got {self.sweeps}")

    @property
    def frame(self) -> Frame:
        """The frame these settings learn in (the controller's)."""
        return self.controller.frame

    @property
    def effective_alpha(self) -> float:
        """``alpha``, or the controller's default when it is None."""
        return self.alpha if self.alpha is not None else self.controller.default_alpha

    @property
    def effective_outlier_nats(self) -> float:
        """``outlier_nats``, or the controller's default when it is None (0: no floor)."""
        return self.outlier_nats if self.outlier_nats is not None else self.controller.default_outlier_nats

    def ingest(self) -> IngestSettings:
        """How files are read and resampled."""
        return IngestSettings(self.rate_hz, self.smooth_window_s, self.max_gap_s, self.min_segment_s, self.flights)

    @staticmethod
    def for_frame(frame: Frame, controller: str = "proportional", **changes: Any) -> LearnSettings:
        """The default settings of ``frame`` with ``controller``, then ``changes``."""
        base = DEFAULTS[frame.name]
        if controller != base.controller.name:  # the other controller, with the frame's tuned gains and weights
            other = controller_for(frame, controller)
            shared = {
                f.name: getattr(base.controller, f.name) for f in fields(other) if hasattr(base.controller, f.name)
            }
            base = replace(base, controller=replace(other, **shared))
        return replace(base, **changes)


LOCATE_ARRIVAL_M = 2.0
"""The locating controller's arrival radius (ArduCopter's WPNAV_RADIUS: within it a waypoint counts as reached)."""

DEFAULTS: dict[str, LearnSettings] = {
    PLANAR.name: LearnSettings(),
    FRAME_3D.name: LearnSettings(
        alpha=30.0,
        partition_moves=2,
        controller=Proportional3D(gains=Gains3D(yaw_weight=0.1, arrival_m=9.0, floor=0.4)),
        turning_candidates=True,
        locality_per_m=0.02,
        subgoals=SubgoalSettings(min_support=0.01, min_support_s=0.0, visit_radius_m=None, min_visit_s=2.0),
        locate=Proportional3D(gains=Gains3D(yaw_weight=0.1, arrival_m=LOCATE_ARRIVAL_M)),
        kinds=KindSettings(),
    ),
}
"""Each frame's defaults: planar tuned on the hand-held tuning seeds (docs/learning.md), 3-D on generated mission
flights (docs/learning3d.md)."""


def default_sweeps(n_observations: int) -> int:
    """Sweeps used when none are given (see :data:`SWEEP_BUDGET`)."""
    return max(MIN_SWEEPS, min(DEFAULT_SWEEPS, SWEEP_BUDGET // max(n_observations, 1)))


def default_chains(n_observations: int) -> int:
    """Chains used when none are given: as many as fit :data:`CHAIN_BUDGET`, at most :data:`MAX_CHAINS`."""
    per_chain = default_sweeps(n_observations) * max(n_observations, 1)
    return max(1, min(MAX_CHAINS, CHAIN_BUDGET // per_chain))


def default_partition_moves(n_observations: int) -> int:
    """Partition-targeted moves per sweep when none are given (see :data:`DEFAULT_PARTITION_MOVES`)."""
    return DEFAULT_PARTITION_MOVES if n_observations > PARTITION_MOVES_MIN_N else 0


LEARN_JSON_KEYS = {
    PLANAR.name: ("observations", "candidates", "subgoals", "sequence", "raw_partitions", "timing_s"),
    FRAME_3D.name: (
        "frame",
        "file",
        "flight",
        "observations",
        "candidates",
        "raw_partitions",
        "home",
        "subgoals",
        "sequence",
        "timing_s",
    ),
}
"""The ``gcs learn --json`` object of each frame, in order (the planar one is the design brief's)."""


@dataclass(frozen=True)
class LearnResult:
    """Everything a learning run produced, for the CLI, missions, reports and recordings."""

    demo: Demonstration
    candidates: Candidates
    scales: Any
    """The demonstration's action scales (the controller's normalisation)."""
    posterior: Posterior
    subgoals: tuple[Subgoal, ...]
    sequence: tuple[int, ...]
    """Subgoal indices in the order the demonstration visits them, consecutive repeats collapsed."""
    observation_subgoal: np.ndarray
    """(N,) subgoal index of each observation, -1 if unexplained."""
    partition_subgoal: np.ndarray
    """(K,) subgoal index of each posterior-mode partition, -1 if dropped."""
    timing_s: dict[str, float]
    settings: LearnSettings = field(default_factory=LearnSettings, compare=False)

    @property
    def frame(self) -> Frame:
        """The frame the demonstration was learned in."""
        return self.demo.frame

    def json_fields(self) -> dict[str, Any]:
        """Every field the JSON objects may hold (:meth:`as_json` picks the frame's)."""
        home = self.demo.home
        mission = self.demo.mission
        return {
            "frame": self.frame.name,
            "file": self.demo.source,
            "flight": self.demo.flight if self.demo.flight is not None else 1,
            "observations": self.demo.n,
            "candidates": self.candidates.g,
            "raw_partitions": self.posterior.n_partitions,
            "home": None
            if home is None
            else {"lat": home.lat_deg, "lon": home.lon_deg, "alt_m": home.alt_m, "source": self.demo.home_source},
            "subgoals": [s.as_json() for s in self.subgoals],
            "sequence": list(self.sequence),
            "timing_s": self.timing_s,
            "log_mission": None if mission is None else log_mission_json(mission, home, self.subgoals),
        }

    def as_json(self) -> dict[str, Any]:
        """The ``gcs learn --json`` object: planar, the design brief's (``observations, candidates, subgoals
        [y, z, theta, support], sequence, raw_partitions, timing_s``, ``raw_partitions`` being the partitions of
        the posterior mode as sampled); 3-D, the same with ``frame, file, flight, home`` and subgoals ``x, y, z,
        yaw, support`` (and ``lat, lon, alt_m`` when the log holds a home; ``kind`` and ``hold_s``), and
        ``log_mission`` when the log holds a mission (:func:`~groundstation.learning.mission_match.log_mission_json`)."""
        fields = self.json_fields()
        keys = LEARN_JSON_KEYS[self.frame.name] + (("log_mission",) if fields["log_mission"] is not None else ())
        return {k: fields[k] for k in keys}

    def as_json_line(self) -> dict[str, Any]:
        """The ``--jsonl`` object of one flight: :meth:`as_json` naming ``frame``, ``file`` and ``flight`` first
        (a planar demonstration is flight 1 of its file)."""
        fields = self.json_fields()
        head = {k: fields[k] for k in ("frame", "file", "flight")}
        return head | self.as_json()


ProgressFn = Callable[[int, int, float], None]


@dataclass(frozen=True)
class ActionDistances:
    """What the likelihood is made of before ``alpha``: candidates, scales and ``d2[N, G]``."""

    candidates: Candidates
    scales: Any
    sq_dist: np.ndarray
    """(N, G) weighted, normalised squared action errors (:func:`action_sq_distances`)."""
    turning: np.ndarray | None
    """(N,) where the motion changes, when the candidates were taken there."""
    elapsed_s: float


def subgoal_distances_m(demo: Demonstration, candidates: np.ndarray) -> np.ndarray:
    """``(N, G)`` distances in metres from each observation to each candidate subgoal.

    The pull of a subgoal may decay with distance (``-locality_per_m`` times this in the log-likelihood):
    action comparison alone cannot tell a waypoint from any point beyond it on the same line (a later leg,
    home), which explain the leg to it as well; the nearest of them, the waypoint, is the one the demonstrator
    reached.
    """
    cols = list(demo.frame.position_columns())
    d = demo.pose[:, None, cols] - candidates[None, :, cols]
    return np.sqrt(np.einsum("ngk,ngk->ng", d, d))


def _checked_frame(demo: Demonstration, settings: LearnSettings) -> None:
    if demo.frame is not settings.frame:
        raise ValueError(f"{demo.source}: a {demo.frame.name} demonstration with {settings.frame.name} settings")


def action_distances(demo: Demonstration, settings: LearnSettings = LearnSettings()) -> ActionDistances:
    """Candidates, scales and all-pairs action errors of a demonstration (independent of alpha and eta)."""
    _checked_frame(demo, settings)
    t0 = time.perf_counter()
    turning = turning_points(demo.vel, demo.segment, demo.rate_hz) if settings.turning_candidates else None
    cands = reduce_candidates(demo.pose, demo.frame, settings.candidate_resolution, settings.max_candidates, turning)
    scales = settings.controller.action_scales(demo.vel)
    d2 = action_sq_distances(settings.controller, demo.pose, demo.vel, cands.pose, scales, backend=settings.backend)
    return ActionDistances(cands, scales, d2, turning, time.perf_counter() - t0)


def sampler_settings(settings: LearnSettings, n_observations: int) -> SamplerSettings:
    """The sampler's settings for a demonstration of ``n_observations`` (defaults by its length)."""
    return SamplerSettings(
        eta=settings.eta,
        sweeps=settings.sweeps if settings.sweeps is not None else default_sweeps(n_observations),
        split_merge=settings.split_merge,
        partition_moves=settings.partition_moves
        if settings.partition_moves is not None
        else default_partition_moves(n_observations),
        polish=settings.polish,
        chains=settings.chains if settings.chains is not None else default_chains(n_observations),
    )


def learn_from_distances(
    demo: Demonstration,
    dist: ActionDistances,
    settings: LearnSettings = LearnSettings(),
    progress: ProgressFn | None = None,
    ingest_s: float = 0.0,
    reuse: bool = False,
) -> LearnResult:
    """Sample the posterior from precomputed distances and make the subgoals; ``reuse=False`` turns
    ``dist.sq_dist`` into the log-likelihood in place (one N x G array for long demonstrations)."""
    _checked_frame(demo, settings)
    frame = demo.frame
    t0 = time.perf_counter()
    loglik = action_comparison_loglik(dist.sq_dist, settings.effective_alpha, out=None if reuse else dist.sq_dist)
    if settings.locality_per_m > 0:
        loglik -= settings.locality_per_m * subgoal_distances_m(demo, dist.candidates.pose)
    if settings.effective_outlier_nats > 0:
        with_outliers(loglik, settings.effective_outlier_nats, out=loglik)
    t1 = time.perf_counter()
    sampler = sampler_settings(settings, demo.n)
    near = None
    if sampler.partition_moves:
        tolerance = frame.per_axis(settings.near, "near") or frame.merge_tolerance
        near = near_matrix(dist.candidates.pose, frame, tolerance)
    posterior = sample_chains(loglik, sampler, seed=settings.seed, near=near, progress=progress)
    result = postprocess(
        posterior.labels,
        posterior.subgoals,
        dist.candidates.pose,
        demo.rate_hz,
        settings.subgoals,
        positions=demo.pose,
        frame=frame,
        home=demo.home,
        turning=dist.turning,
    )
    result = finished_subgoals(demo, result, settings, dist.scales)
    t2 = time.perf_counter()
    timing = {
        "ingest": ingest_s,
        "likelihood": dist.elapsed_s + (t1 - t0),
        "sampling": t2 - t1,
        "total": ingest_s + dist.elapsed_s + (t2 - t0),
    }
    return LearnResult(
        demo=demo,
        candidates=dist.candidates,
        scales=dist.scales,
        posterior=posterior,
        subgoals=result.subgoals,
        sequence=result.sequence,
        observation_subgoal=result.observation_subgoal,
        partition_subgoal=result.partition_subgoal,
        timing_s=timing,
        settings=settings,
    )


def finished_subgoals(
    demo: Demonstration, result: SubgoalResult, settings: LearnSettings, scales: Any
) -> SubgoalResult:
    """The post-processed subgoals located again (``settings.locate``, not in the raw mode) and labelled
    (``settings.kinds``)."""
    subgoals = result.subgoals
    if not subgoals or (settings.locate is None and settings.kinds is None):
        return result
    poses = np.array([s.pose() for s in subgoals])
    if settings.locate is not None and not settings.subgoals.is_raw:
        poses = locate_subgoals(
            demo,
            result.observation_subgoal,
            poses,
            settings.locate,
            scales,
            settings.effective_alpha,
            settings.locality_per_m,
            settings.effective_outlier_nats,
            backend=settings.backend,
        )
        subgoals = tuple(
            Subgoal.from_pose(demo.frame, p, s.support, demo.home) for p, s in zip(poses, subgoals, strict=True)
        )
        tolerance = (
            demo.frame.per_axis(settings.subgoals.merge_tolerance, "merge tolerance") or demo.frame.merge_tolerance
        )
        result, poses = merge_located(replace(result, subgoals=subgoals), poses, demo.frame, tolerance, demo.home)
        subgoals = result.subgoals
    if settings.kinds is not None:
        kinds, holds = subgoal_kinds(demo, poses, result.sequence, settings.kinds)
        subgoals = tuple(replace(s, kind=k, hold_s=h) for s, k, h in zip(subgoals, kinds, holds, strict=True))
    return replace(result, subgoals=subgoals)


def learn_demonstration(
    demo: Demonstration,
    settings: LearnSettings | None = None,
    progress: ProgressFn | None = None,
    ingest_s: float = 0.0,
) -> LearnResult:
    """Learn subgoals from an already loaded demonstration (default settings: its frame's)."""
    settings = settings if settings is not None else LearnSettings.for_frame(demo.frame)
    return learn_from_distances(demo, action_distances(demo, settings), settings, progress, ingest_s)


def learn_file(
    path: str | Path,
    settings: LearnSettings = LearnSettings(),
    progress: ProgressFn | None = None,
    flight: int | None = None,
    streams: LogStreams | None = None,
) -> list[LearnResult]:
    """Read a demonstration file in the settings' frame and learn each of its flights (or only ``flight``);
    one result per flight (a planar file is one). DemoFormatError, one line naming the file and the reason,
    when the file cannot be read or holds no flight to learn from. ``streams``: a log's streams already read."""
    t0 = time.perf_counter()
    demos = load_flights(path, settings.frame, settings.ingest(), flight=flight, streams=streams)
    ingest_s = (time.perf_counter() - t0) / len(demos)
    return [learn_demonstration(d, settings, progress=progress, ingest_s=ingest_s) for d in demos]
