"""Learning review: one learning run (demonstration, subgoals, sampler trace) as one Rerun recording."""

from __future__ import annotations

from pathlib import Path

from groundstation.review.layout import learn_blueprint
from groundstation.review.rerun_log import (
    atomic_recording,
    log_demonstration,
    log_learning_trace,
    log_subgoals,
    log_top_view_frame,
)
from groundstation.review.topview import LEGEND_DEMONSTRATION, LEGEND_SUBGOALS, plan_top_view


def write_learn_recording(path: str | Path, result) -> None:  # result: groundstation.learning.pipeline.LearnResult
    """Write the recording of one learning run: the top view of demonstration and subgoals, the sampler's
    log posterior and partition count per sweep, and the demonstration's altitude and roll over time."""
    demo, subgoals = result.demo, result.subgoals
    plan = plan_top_view([demo.pose[:, :2]], subgoals, (), [LEGEND_DEMONSTRATION, LEGEND_SUBGOALS])
    with atomic_recording(path, learn_blueprint(plan.bounds), f"learn {Path(demo.source).name}") as rec:
        log_top_view_frame(rec, plan)
        log_demonstration(rec, demo.t_s, demo.pose, result.observation_subgoal, result.posterior.labels)
        log_subgoals(rec, subgoals)
        log_learning_trace(rec, result.posterior.trace_log_posterior, result.posterior.trace_partitions)
