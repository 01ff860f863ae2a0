"""The learning pipeline: demonstration -> candidates -> loglik[N, G] -> sampler -> subgoals."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bnirl.likelihood import action_comparison_loglik
from bnirl.sampler import Posterior, gibbs_sample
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
:mod:`groundstation.ingest.handheld` (see docs/learning.md); lqr: not re-tuned since the sample demonstrations."""
DEFAULT_ETA = 0.1
DEFAULT_SWEEPS = 50
DEFAULT_SPLIT_MERGE = 2


@dataclass(frozen=True)
class LearnSettings:
    """Everything that determines a learning run (with ``seed``, it is reproducible)."""

    alpha: float | None = None
    """Confidence of the action-comparison likelihood (eq. 9) on normalised action errors;
    None means the controller's default (:data:`DEFAULT_ALPHA`)."""
    eta: float = DEFAULT_ETA
    """Concentration of the Chinese restaurant process prior (eq. 7)."""
    sweeps: int = DEFAULT_SWEEPS
    """Gibbs sweeps over all observations."""
    seed: int = 0
    """Seed of the sampler's random generator."""
    split_merge: int = DEFAULT_SPLIT_MERGE
    """Merge-split proposals per Gibbs sweep (:mod:`bnirl.split_merge`); 0 for plain Gibbs."""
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
        if self.sweeps < 1:
            raise ValueError(f"sweeps must be at least 1, got {self.sweeps}")

    @property
    def effective_alpha(self) -> float:
        """``alpha``, or the controller's default when it is None."""
        return self.alpha if self.alpha is not None else DEFAULT_ALPHA[self.controller.name]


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
        """The ``gcs learn --json`` object of the design brief."""
        return {
            "observations": self.demo.n,
            "candidates": self.candidates.g,
            "subgoals": [s.as_json() for s in self.result.subgoals],
            "sequence": list(self.result.sequence),
            "timing_s": self.timing_s,
        }


ProgressFn = Callable[[int, int, float], None]


def learn_demonstration(
    demo: Demonstration,
    settings: LearnSettings = LearnSettings(),
    progress: ProgressFn | None = None,
    ingest_s: float = 0.0,
) -> LearnResult:
    """Learn subgoals from an already loaded demonstration."""
    t0 = time.perf_counter()
    cands = cand.reduce_candidates(
        demo.pose, settings.position_res_m, settings.roll_res_rad, settings.max_candidates
    )
    scales = ActionScales.from_velocities(demo.vel)
    d2 = action_sq_distances(
        settings.controller, demo.pose, demo.vel, cands.pose, scales, backend=settings.backend
    )
    loglik = action_comparison_loglik(d2, settings.effective_alpha)
    t1 = time.perf_counter()
    posterior = gibbs_sample(
        loglik,
        rng=np.random.default_rng(settings.seed),
        eta=settings.eta,
        sweeps=settings.sweeps,
        progress=progress,
        split_merge=settings.split_merge,
    )
    result = postprocess(posterior.labels, posterior.subgoals, cands.pose, demo.rate_hz, settings.subgoals,
                         positions=demo.pose)
    t2 = time.perf_counter()
    timing = {
        "ingest": ingest_s,
        "likelihood": t1 - t0,
        "sampling": t2 - t1,
        "total": ingest_s + (t2 - t0),
    }
    return LearnResult(
        demo=demo, candidates=cands, scales=scales, posterior=posterior, result=result, timing_s=timing
    )


def learn_file(
    path: str | Path, settings: LearnSettings = LearnSettings(), progress: ProgressFn | None = None
) -> LearnResult:
    """Load a demonstration file and learn its subgoals."""
    t0 = time.perf_counter()
    demo = load_demonstration(path, rate_hz=settings.rate_hz, smooth_window_s=settings.smooth_window_s)
    ingest_s = time.perf_counter() - t0
    return learn_demonstration(demo, settings, progress=progress, ingest_s=ingest_s)
