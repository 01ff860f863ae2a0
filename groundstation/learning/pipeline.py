"""The learning pipeline: demonstration -> candidates -> loglik[N, G] -> sampler -> subgoals."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bnirl.likelihood import action_comparison_loglik
from bnirl.sampler import Posterior, SamplerSettings, sample_chains
from groundstation.ingest.demonstration import (
    DEFAULT_RATE_HZ,
    DEFAULT_SMOOTH_WINDOW_S,
    Demonstration,
    load_demonstration,
)
from groundstation.learning import candidates as cand
from groundstation.learning.controller import ActionScales, ControllerSpec, action_sq_distances
from groundstation.learning.subgoals import SubgoalResult, SubgoalSettings, postprocess

DEFAULT_ALPHA = {"proportional": 6.0, "lqr": 4.0}
"""Default confidence per controller. Proportional: chosen with ``DEFAULT_ETA`` on the tuning seeds of
:mod:`groundstation.testing.handheld` (see docs/learning.md); lqr: not re-tuned since the sample demonstrations."""
DEFAULT_ETA = 0.1
DEFAULT_SWEEPS = 50
MIN_SWEEPS = 15
SWEEP_BUDGET = 300_000
"""Default sweeps: ``DEFAULT_SWEEPS``, fewer for long demonstrations (``SWEEP_BUDGET / N``, at least
``MIN_SWEEPS``): with tens of thousands of observations each sweep moves many of them and the mode is
reached within a few sweeps."""
DEFAULT_SPLIT_MERGE = 2
DEFAULT_POLISH = 10
DEFAULT_PARTITION_MOVES = 2
"""Partition-targeted merge-split proposals per sweep on long demonstrations (more than
``PARTITION_MOVES_MIN_N`` observations, where a pair of observations drawn from the data rarely lands in
two same-subgoal partitions); on the tuning seeds (all shorter) they did not help, so none below."""
PARTITION_MOVES_MIN_N = 6000
MAX_CHAINS = 2
CHAIN_BUDGET = SWEEP_BUDGET
"""Default chains: two while both together fit ``CHAIN_BUDGET`` observation-sweeps (up to 3,000
observations), else one; the best of two modes had the right count more often on the tuning seeds
(docs/learning.md). They run in two threads (the compiled sweeps release the GIL)."""


@dataclass(frozen=True)
class LearnSettings:
    """Everything that determines a learning run (with ``seed``, it is reproducible)."""

    alpha: float | None = None
    """Confidence of the action-comparison likelihood (eq. 9) on normalised action errors;
    None means the controller's default (:data:`DEFAULT_ALPHA`)."""
    eta: float = DEFAULT_ETA
    """Concentration of the Chinese restaurant process prior (eq. 7)."""
    sweeps: int | None = None
    """Gibbs sweeps over all observations; None: :func:`default_sweeps` of the demonstration's length."""
    seed: int = 0
    """Seed of the sampler's random generator."""
    split_merge: int = DEFAULT_SPLIT_MERGE
    """Merge-split proposals per Gibbs sweep (:mod:`bnirl.split_merge`); 0 for plain Gibbs."""
    partition_moves: int | None = None
    """Merge-split proposals per sweep targeted at partitions whose most probable subgoals are within
    ``near_position_m`` and ``near_roll_rad`` of each other (:mod:`bnirl.split_merge`); 0 for none,
    None: :func:`default_partition_moves` of the demonstration's length."""
    chains: int | None = None
    """Independent chains (seeds ``seed``, then ``[seed, k]``); the mode is the best of their modes.
    None: :func:`default_chains` of the demonstration's length."""
    near_position_m: float = cand.NEAR_POSITION_M
    near_roll_rad: float = cand.NEAR_ROLL_RAD
    polish: int = DEFAULT_POLISH
    """At most this many sweeps of iterated conditional modes from the best sample to the mode (0: none)."""
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    """Closed-loop controller used for action comparison."""
    rate_hz: float = DEFAULT_RATE_HZ
    """Learning rate the demonstration is resampled to."""
    smooth_window_s: float = DEFAULT_SMOOTH_WINDOW_S
    """Savitzky-Golay window for smoothing and differentiation."""
    position_res_m: float = cand.DEFAULT_POSITION_RES_M
    roll_res_rad: float = cand.DEFAULT_ROLL_RES_RAD
    max_candidates: int = cand.DEFAULT_MAX_CANDIDATES
    subgoals: SubgoalSettings = field(default_factory=SubgoalSettings)
    backend: str = "auto"
    """Controller evaluation back end: auto, compiled or vm."""

    def __post_init__(self) -> None:
        if self.alpha is not None and (not self.alpha > 0 or not math.isfinite(self.alpha)):
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        if not self.eta > 0 or not math.isfinite(self.eta):
            raise ValueError(f"eta must be positive, got {self.eta}")
        if self.chains is not None and self.chains < 1:
            raise ValueError(f"chains must be at least 1, got {self.chains}")
        if self.sweeps is not None and self.sweeps < 1:
            raise ValueError(f"sweeps must be at least 1, got {self.sweeps}")

    @property
    def effective_alpha(self) -> float:
        """``alpha``, or the controller's default when it is None."""
        return self.alpha if self.alpha is not None else DEFAULT_ALPHA[self.controller.name]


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


@dataclass(frozen=True)
class LearnResult:
    """Everything a learning run produced, for the CLI, missions and recordings."""

    demo: Demonstration
    candidates: cand.Candidates
    scales: ActionScales
    posterior: Posterior
    result: SubgoalResult
    timing_s: dict[str, float]

    def as_json(self) -> dict:
        """The ``gcs learn --json`` object of the design brief, plus ``raw_partitions``: the number of
        partitions in the posterior mode as sampled (``subgoals`` has them merged and filtered, unless
        ``--raw``)."""
        return {
            "observations": self.demo.n,
            "candidates": self.candidates.g,
            "subgoals": [s.as_json() for s in self.result.subgoals],
            "sequence": list(self.result.sequence),
            "raw_partitions": self.posterior.n_partitions,
            "timing_s": self.timing_s,
        }


ProgressFn = Callable[[int, int, float], None]


@dataclass(frozen=True)
class ActionDistances:
    """What the likelihood is made of before ``alpha``: candidates, scales and ``d2[N, G]``."""

    candidates: cand.Candidates
    scales: ActionScales
    sq_dist: np.ndarray
    """(N, G) weighted, normalised squared action errors (:func:`action_sq_distances`)."""
    elapsed_s: float


def action_distances(demo: Demonstration, settings: LearnSettings = LearnSettings()) -> ActionDistances:
    """Candidates, scales and all-pairs action errors of a demonstration (independent of alpha and eta)."""
    t0 = time.perf_counter()
    cands = cand.reduce_candidates(demo.pose, settings.position_res_m, settings.roll_res_rad, settings.max_candidates)
    scales = ActionScales.from_velocities(demo.vel)
    d2 = action_sq_distances(settings.controller, demo.pose, demo.vel, cands.pose, scales, backend=settings.backend)
    return ActionDistances(candidates=cands, scales=scales, sq_dist=d2, elapsed_s=time.perf_counter() - t0)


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
    t0 = time.perf_counter()
    loglik = action_comparison_loglik(dist.sq_dist, settings.effective_alpha, out=None if reuse else dist.sq_dist)
    t1 = time.perf_counter()
    moves = settings.partition_moves if settings.partition_moves is not None else default_partition_moves(demo.n)
    n_chains = settings.chains if settings.chains is not None else default_chains(demo.n)
    near = cand.near_matrix(dist.candidates.pose, settings.near_position_m, settings.near_roll_rad) if moves else None
    sweeps = settings.sweeps if settings.sweeps is not None else default_sweeps(demo.n)

    sampler = SamplerSettings(
        eta=settings.eta,
        sweeps=sweeps,
        split_merge=settings.split_merge,
        partition_moves=moves,
        polish=settings.polish,
        chains=n_chains,
    )
    posterior = sample_chains(loglik, sampler, seed=settings.seed, near=near, progress=progress)
    result = postprocess(
        posterior.labels, posterior.subgoals, dist.candidates.pose, demo.rate_hz, settings.subgoals, positions=demo.pose
    )
    t2 = time.perf_counter()
    timing = {
        "ingest": ingest_s,
        "likelihood": dist.elapsed_s + (t1 - t0),
        "sampling": t2 - t1,
        "total": ingest_s + dist.elapsed_s + (t2 - t0),
    }
    return LearnResult(
        demo=demo, candidates=dist.candidates, scales=dist.scales, posterior=posterior, result=result, timing_s=timing
    )


def learn_demonstration(
    demo: Demonstration,
    settings: LearnSettings = LearnSettings(),
    progress: ProgressFn | None = None,
    ingest_s: float = 0.0,
) -> LearnResult:
    """Learn subgoals from an already loaded demonstration."""
    return learn_from_distances(demo, action_distances(demo, settings), settings, progress, ingest_s)


def learn_file(
    path: str | Path, settings: LearnSettings = LearnSettings(), progress: ProgressFn | None = None
) -> LearnResult:
    """Load a demonstration file and learn its subgoals."""
    t0 = time.perf_counter()
    demo = load_demonstration(path, rate_hz=settings.rate_hz, smooth_window_s=settings.smooth_window_s)
    ingest_s = time.perf_counter() - t0
    return learn_demonstration(demo, settings, progress=progress, ingest_s=ingest_s)
