"""Runs of one method at one size and the result object they make (the JSON of Fig. 3).

A :class:`RunRecord` is one method on one demonstration; a :class:`Cell` holds a
method's runs at one size and summarises them (:meth:`Cell.as_json`): means
with Student-t 95 % CIs of the time, the paper's loss (exact Q*,
:mod:`bnirl.gridworld.evaluation`), the planner-fidelity loss, subgoal
agreement with the true target, RTDP's growth figures, and ``per_run`` (every
run's own figures, enough to pool cells run in parts: :func:`runs_from_result`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TypeVar, cast

import numpy as np

from bnirl.gridworld.methods import Method
from bnirl.gridworld.stats import summarize


@dataclass(frozen=True)
class RunRecord:
    """One method on one demonstration."""

    seconds: float
    """Wall time of the learning run, set-up and evaluation excluded."""
    loss: float
    """The paper's 0-1 loss (the learned reward's optimal actions, exact Q*), as a fraction."""
    loss_count: float
    """The same as a count of mismatched observations (the paper's form)."""
    candidates: int
    observations: int
    peak_mb: float
    planner_loss: float | None = None
    """Planner fidelity: 0-1 loss of the policy greedy in the planner's own Q (fraction)."""
    planner_loss_count: float | None = None
    eval_seconds: float = 0.0
    """Time of the exact solves that score the run (not part of ``seconds``)."""
    target_agreement: float | None = None
    """Fraction of observations whose learned subgoal is the true target."""
    target_distance: float | None = None
    """Mean king-move distance of the learned subgoal from the true target."""
    partitions: float | None = None
    """BNIRL: partitions in the posterior mode."""
    load_1min: float | None = None
    """The machine's 1-minute load average when the run ended (the machine is shared)."""
    rounds: float | None = None
    """RTDP: mean rounds per planner run (candidates / projection iterations)."""
    sample_states: float | None = None
    """RTDP: mean final sample-set size per planner run."""
    grew: float | None = None
    """RTDP: fraction of planner runs with more than one round."""
    loss_mixture: float | None = None
    """Abbeel: the mixture's expected planner-fidelity loss (fraction)."""
    loss_count_mixture: float | None = None
    subgoals: np.ndarray | None = None
    """(N,) learned subgoal state of each observation (Abbeel: its reward's best state)."""


COLUMNS: dict[str, str] = {
    "run_seconds": "seconds",
    "policy_loss": "loss",
    "policy_loss_count": "loss_count",
    "candidates": "candidates",
    "observations": "observations",
    "peak_mb": "peak_mb",
    "planner_loss": "planner_loss",
    "planner_loss_count": "planner_loss_count",
    "eval_seconds": "eval_seconds",
    "target_agreement": "target_agreement",
    "target_distance": "target_distance",
    "partitions": "partitions",
    "load_1min": "load_1min",
    "rounds": "rounds",
    "sample_states": "sample_states",
    "grew": "grew",
    "planner_loss_mixture": "loss_mixture",
    "planner_loss_count_mixture": "loss_count_mixture",
}
"""``per_run`` column -> :class:`RunRecord` field (every field but ``subgoals``, which goes as
``subgoals_rle``)."""


@dataclass
class Cell:
    """Accumulated runs of one method at one size."""

    method: Method
    states: int
    grid: str
    first_repeat: int = 0
    """Index of the demonstration of ``runs[0]`` (the others follow in order)."""
    setup_seconds: float = 0.0
    runs: list[RunRecord] = field(default_factory=list)
    extra: dict[str, object] = field(default_factory=dict)
    skipped: str | None = None

    def as_json(self) -> dict[str, object]:
        """The result object of this cell (field meanings: ``docs/gridworld.md``)."""
        base: dict[str, object] = {"method": self.method.name, "states": self.states, "grid": self.grid}
        if not self.runs:
            base.update({"skipped": True, "reason": self.skipped or "not run", "repeats": 0})
            return base
        runs = self.runs
        base.update(_time_fields(self))
        base.update(
            loss_fields("policy_loss", "policy_loss_count", [r.loss for r in runs], [r.loss_count for r in runs])
        )
        if _have(runs, "planner_loss"):
            base.update(
                loss_fields(
                    "planner_loss",
                    "planner_loss_count",
                    [r.planner_loss for r in runs],
                    [r.planner_loss_count for r in runs],
                )
            )
        base["eval_seconds"] = float(np.mean([r.eval_seconds for r in runs]))
        base["eval_seconds_max"] = float(max(r.eval_seconds for r in runs))
        if _have(runs, "target_agreement"):
            agree = summarize(_present(r.target_agreement for r in runs), lower=0.0, upper=1.0)
            base["target_agreement"] = agree.mean
            base["target_agreement_ci95"] = ci_list(agree.ci95)
            base["target_agreement_min"] = agree.min
            base["target_distance_mean"] = float(np.mean(_present(r.target_distance for r in runs)))
        if _have(runs, "partitions"):
            base["partitions_mean"] = float(np.mean(_present(r.partitions for r in runs)))
        if _have(runs, "load_1min"):
            base["load_average_mean"] = float(np.mean(_present(r.load_1min for r in runs)))
            base["load_average_max"] = float(max(_present(r.load_1min for r in runs)))
        base["peak_mb"] = max(r.peak_mb for r in runs)
        base["candidates_mean"] = float(np.mean([r.candidates for r in runs]))
        base["observations_mean"] = float(np.mean([r.observations for r in runs]))
        if self.method.uses_rtdp:
            base["rounds_mean"] = float(np.mean(_present(r.rounds for r in runs)))
            base["sample_states_mean"] = float(np.mean(_present(r.sample_states for r in runs)))
            base["grew_fraction"] = float(np.mean(_present(r.grew for r in runs)))
        if self.method.learner == "abbeel":
            mix = loss_fields(
                "planner_loss_mixture",
                "planner_loss_count_mixture",
                [r.loss_mixture for r in runs],
                [r.loss_count_mixture for r in runs],
            )
            base.update({k: v for k, v in mix.items() if not k.endswith(("_median", "_min", "_max"))})
        if self.skipped is not None:
            base["note"] = self.skipped
        base["first_repeat"] = self.first_repeat
        base["per_run"] = per_run_fields(runs)
        base.update(self.extra)
        return base


def _have(runs: list[RunRecord], name: str) -> bool:
    return all(getattr(r, name) is not None for r in runs)


_T = TypeVar("_T")


def _present(values: Iterable[_T | None]) -> list[_T]:
    """``values`` as a list, every one present (as :func:`_have` or the method checked before): typed without None."""
    out = list(values)
    assert all(v is not None for v in out), "a run lacks a figure its method records"
    return cast("list[_T]", out)


def per_run_fields(runs: list[RunRecord]) -> dict[str, list]:
    """Every run's own figures (``per_run`` of a result): the :data:`COLUMNS` every run has,
    and the subgoals run-length encoded (``subgoals_rle``) with their digest."""
    cols = {col: [getattr(r, attr) for r in runs] for col, attr in COLUMNS.items() if _have(runs, attr)}
    if _have(runs, "subgoals"):
        cols["subgoals_rle"] = [rle_encode(s) for s in _present(r.subgoals for r in runs)]
        cols["subgoals_sha1"] = [subgoals_digest(s) for s in _present(r.subgoals for r in runs)]
    return cols


def runs_from_result(result: dict, name: str) -> list[RunRecord]:
    """The run records of a result object, from its ``per_run`` columns (raises ``ValueError``
    naming ``name`` where a column the method reports is missing)."""
    per = result["per_run"]
    n = len(per["run_seconds"])
    need = ["policy_loss", "policy_loss_count", "planner_loss", "eval_seconds"]
    if result["method"].startswith("abbeel"):
        need.append("planner_loss_mixture")
    missing = [c for c in need if c not in per]
    if missing:
        raise ValueError(
            f"cannot pool {name}: a part has no per-run {', '.join(missing)} "
            "(written by an earlier version); re-run that part"
        )
    values = {attr: per[col] for col, attr in COLUMNS.items() if col in per}
    subgoals = [rle_decode(x) for x in per["subgoals_rle"]] if "subgoals_rle" in per else [None] * n
    return [RunRecord(**{attr: col[i] for attr, col in values.items()}, subgoals=subgoals[i]) for i in range(n)]


def subgoals_digest(subgoals: np.ndarray) -> str:
    """SHA-1 of a run's subgoal assignment (compares serial and parallel runs across files)."""
    return hashlib.sha1(np.ascontiguousarray(subgoals, dtype=np.int64).tobytes()).hexdigest()


def rle_encode(subgoals: np.ndarray) -> list[list[int]]:
    """``[[state, count], ...]``: a subgoal assignment as runs of equal states (a few per demonstration)."""
    x = np.asarray(subgoals, dtype=np.int64)
    if x.size == 0:
        return []
    starts = np.flatnonzero(np.concatenate([[True], x[1:] != x[:-1]]))
    counts = np.diff(np.append(starts, x.size))
    return [[int(x[s]), int(c)] for s, c in zip(starts, counts, strict=True)]


def rle_decode(pairs: list[list[int]]) -> np.ndarray:
    """The assignment of :func:`rle_encode`'s runs."""
    if not pairs:
        return np.empty(0, dtype=np.int64)
    arr = np.asarray(pairs, dtype=np.int64)
    return np.repeat(arr[:, 0], arr[:, 1])


def _time_fields(cell: Cell) -> dict[str, object]:
    run = summarize([r.seconds for r in cell.runs], lower=0.0)
    t = run.shifted(cell.setup_seconds)
    return {
        "repeats": t.n,
        "seconds": t.mean,
        "seconds_ci95": ci_list(t.ci95),
        "seconds_median": t.median,
        "seconds_min": t.min,
        "seconds_max": t.max,
        "run_seconds": run.mean,
        "setup_seconds": cell.setup_seconds,
    }


def loss_fields(name: str, count_name: str, fractions: list, counts: list) -> dict[str, object]:
    """Summary of a loss as fractions (mean, CI, median, range) and as counts (mean, CI)."""
    frac = summarize(fractions, lower=0.0, upper=1.0)
    cnt = summarize(counts, lower=0.0)
    return {
        name: frac.mean,
        f"{name}_ci95": ci_list(frac.ci95),
        f"{name}_median": frac.median,
        f"{name}_min": frac.min,
        f"{name}_max": frac.max,
        count_name: cnt.mean,
        f"{count_name}_ci95": ci_list(cnt.ci95),
    }


def ci_list(ci: tuple[float, float] | None) -> list[float] | None:
    """A confidence interval as JSON (a two-element list, or None)."""
    return None if ci is None else [ci[0], ci[1]]
