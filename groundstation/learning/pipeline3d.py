"""The 3-D learning pipeline: flight -> candidates -> loglik[N, G] -> BNIRL sampler -> subgoals -> JSON.

Entry points (for the CLI of phase 2):

* :func:`learn_3d` ``(demo, settings) -> Result3D`` learns one :class:`Demonstration3D`;
* :func:`learn_file_3d` ``(path, settings, flight=None) -> list[Result3D]`` reads a CSV, ``.tlog``, ``.bin`` or
  ``.ulg`` and learns every flight (or only flight ``flight``, 1-based), one result each;
* :meth:`Result3D.as_json` is the output contract's object for one flight.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bnirl.likelihood import action_comparison_loglik
from bnirl.refine import merge_partitions
from bnirl.sampler import Posterior, SamplerSettings, gibbs_sample
from groundstation.ingest.flights3d import Ingest3DSettings, load_flights_3d
from groundstation.ingest.track3d import Demonstration3D
from groundstation.learning import candidates3d as cand
from groundstation.learning.controller3d import ActionScales3D, Controller3DSpec, action_sq_distances_3d
from groundstation.learning.subgoals3d import Subgoal3D, Subgoal3DSettings, postprocess_3d

DEFAULT_ALPHA_3D = {"proportional": 30.0, "lqr": 30.0}
"""Confidence per controller, chosen on generated mission flights (docs/learning3d.md)."""
DEFAULT_ETA_3D = 1.0
DEFAULT_SWEEPS_3D = 20


@dataclass(frozen=True)
class Learn3DSettings:
    """Everything that determines a 3-D learning run (with ``seed``, it is reproducible)."""

    alpha: float | None = None
    """Confidence of the action-comparison likelihood on normalised action errors; None: the controller's
    default (:data:`DEFAULT_ALPHA_3D`)."""
    eta: float = DEFAULT_ETA_3D
    """Concentration of the Chinese restaurant process prior."""
    sweeps: int = DEFAULT_SWEEPS_3D
    seed: int = 0
    controller: Controller3DSpec = field(default_factory=Controller3DSpec)
    ingest: Ingest3DSettings = field(default_factory=Ingest3DSettings)
    horizontal_res_m: float = cand.DEFAULT_HORIZONTAL_RES_M
    vertical_res_m: float = cand.DEFAULT_VERTICAL_RES_M
    yaw_res_rad: float = cand.DEFAULT_YAW_RES_RAD
    max_candidates: int = cand.DEFAULT_MAX_CANDIDATES_3D
    turning_candidates: bool = True
    """Candidates only where the motion changes (:func:`~groundstation.learning.candidates3d.turning_points`)."""
    locality_per_m: float = 0.02
    """Log-likelihood lost per metre between an observation and a subgoal (:func:`subgoal_distances_m`)."""
    merge: bool = True
    """Refine the sampler's mode by greedy merges that raise the joint posterior (:mod:`bnirl.refine`)."""
    subgoals: Subgoal3DSettings = field(default_factory=Subgoal3DSettings)
    backend: str = "auto"
    """Controller evaluation back end: auto, compiled or vm."""

    def __post_init__(self) -> None:
        for name, value, floor in (
            ("alpha", self.effective_alpha, 0.0),
            ("eta", self.eta, 0.0),
            ("sweeps", self.sweeps, 0.0),
            ("locality_per_m", self.locality_per_m, -1e-300),
        ):
            if not (value > floor and math.isfinite(value)):
                raise ValueError(f"{name} must be {'positive' if floor == 0 else 'non-negative'}, got {value}")

    @property
    def effective_alpha(self) -> float:
        """The confidence used: ``alpha``, or the controller's default (:data:`DEFAULT_ALPHA_3D`) when None."""
        return DEFAULT_ALPHA_3D[self.controller.name] if self.alpha is None else self.alpha


@dataclass(frozen=True)
class Result3D:
    """Everything a 3-D learning run produced for one flight."""

    demo: Demonstration3D
    candidates: cand.Candidates3D
    scales: ActionScales3D
    posterior: Posterior
    subgoals: tuple[Subgoal3D, ...]
    sequence: tuple[int, ...]
    observation_subgoal: np.ndarray
    """(N,) subgoal index of each observation, -1 if unexplained."""
    timing_s: dict[str, float]

    def as_json(self) -> dict:
        """The ``gcs learn --json`` object for one 3-D flight (the issue's output contract)."""
        home = self.demo.home
        return {
            "frame": "3d",
            "file": self.demo.source,
            "flight": self.demo.flight,
            "observations": self.demo.n,
            "candidates": self.candidates.g,
            "raw_partitions": self.posterior.n_partitions,
            "home": None
            if home is None
            else {"lat": home.lat_deg, "lon": home.lon_deg, "alt_m": home.alt_m, "source": self.demo.home_source},
            "subgoals": [s.as_json() for s in self.subgoals],
            "sequence": list(self.sequence),
            "timing_s": self.timing_s,
        }


ProgressFn = Callable[[int, int, float], None]


def subgoal_distances_m(poses: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """``(N, G)`` distances in metres from each observation to each candidate subgoal.

    The pull of a subgoal decays with distance (``-locality_per_m`` times this in the log-likelihood): action
    comparison alone cannot tell a waypoint from any point beyond it on the same line (a later leg, home), which
    explain the leg to it as well; the nearest of them, the waypoint, is the one the demonstrator reached.
    """
    d = poses[:, None, :3] - candidates[None, :, :3]
    return np.sqrt(np.einsum("ngk,ngk->ng", d, d))


def learn_3d(
    demo: Demonstration3D,
    settings: Learn3DSettings = Learn3DSettings(),
    progress: ProgressFn | None = None,
    ingest_s: float = 0.0,
) -> Result3D:
    """Learn the subgoals of one 3-D flight."""
    t0 = time.perf_counter()
    turning = cand.turning_points(demo.vel, demo.segment, demo.rate_hz)
    cands = cand.reduce_candidates_3d(
        demo.pose,
        settings.horizontal_res_m,
        settings.vertical_res_m,
        settings.yaw_res_rad,
        settings.max_candidates,
        mask=turning if settings.turning_candidates else None,
    )
    scales = ActionScales3D.from_velocities(demo.vel)
    d2 = action_sq_distances_3d(settings.controller, demo.pose, demo.vel, cands.pose, scales, backend=settings.backend)
    loglik = action_comparison_loglik(d2, settings.effective_alpha)
    del d2
    if settings.locality_per_m > 0:
        loglik -= settings.locality_per_m * subgoal_distances_m(demo.pose, cands.pose)
    t1 = time.perf_counter()
    posterior = gibbs_sample(
        loglik,
        SamplerSettings(eta=settings.eta, sweeps=settings.sweeps),
        rng=np.random.default_rng(settings.seed),
        progress=progress,
    )
    labels, goals = posterior.labels, posterior.subgoals
    if settings.merge:
        labels, goals, _ = merge_partitions(labels, loglik, settings.eta)
    result = postprocess_3d(labels, cands.pose[goals], demo.pose, turning, demo.rate_hz, demo.home, settings.subgoals)
    t2 = time.perf_counter()
    timing = {"ingest": ingest_s, "likelihood": t1 - t0, "sampling": t2 - t1, "total": ingest_s + (t2 - t0)}
    return Result3D(
        demo=demo,
        candidates=cands,
        scales=scales,
        posterior=posterior,
        subgoals=result.subgoals,
        sequence=result.sequence,
        observation_subgoal=result.observation_subgoal,
        timing_s=timing,
    )


def learn_file_3d(
    path: str | Path,
    settings: Learn3DSettings = Learn3DSettings(),
    flight: int | None = None,
    progress: ProgressFn | None = None,
) -> list[Result3D]:
    """Read a flight log or 3-D CSV and learn each of its flights (or only ``flight``); one result per flight.

    Raises :class:`~groundstation.ingest.demonstration.DemoFormatError` (one line naming the file and the reason)
    when the file cannot be read or holds no flight to learn from.
    """
    t0 = time.perf_counter()
    demos = load_flights_3d(path, settings.ingest, flight=flight)
    ingest_s = (time.perf_counter() - t0) / len(demos)
    return [learn_3d(d, settings, progress=progress, ingest_s=ingest_s) for d in demos]
