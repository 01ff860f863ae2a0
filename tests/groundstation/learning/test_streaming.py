"""The streaming learner: what it reuses between updates, and that its end is what ``gcs learn`` finds."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.frames import PLANAR
from groundstation.ingest.planar import read_csv
from groundstation.ingest.track import resample
from groundstation.learning.pipeline import LearnSettings, action_distances, learn_file
from groundstation.learning.streaming import StreamingLearner, same_subgoals

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def _stream(path: Path, every_s: float) -> tuple[StreamingLearner, list]:
    """Feed a demonstration file sample by sample, updating every ``every_s`` of its time."""
    raw = read_csv(path)
    learner = StreamingLearner(LearnSettings.for_frame(PLANAR), str(path))
    states, last = [], -math.inf
    for k in range(raw.t_s.shape[0]):
        vel = None if raw.vel is None else tuple(raw.vel[k])
        learner.extend(float(raw.t_s[k]), tuple(raw.pose[k]), vel)
        if raw.t_s[k] - last >= every_s:
            last = raw.t_s[k]
            state = learner.update()
            if state is not None:
                states.append(state)
    return learner, states


@pytest.mark.parametrize("name", ["square", "cluttered", "flip"])
def test_the_end_of_a_stream_is_what_gcs_learn_finds(name):
    learner, states = _stream(MISSIONS / f"{name}.csv", every_s=2.0)
    assert len(states) >= 3
    finished = learner.finish(read_csv(MISSIONS / f"{name}.csv"))
    offline = learn_file(MISSIONS / f"{name}.csv", LearnSettings.for_frame(PLANAR))[0]
    assert same_subgoals(finished.result, offline)
    assert finished.result.sequence == offline.sequence
    if finished.agreed:
        assert finished.streamed is finished.result


def test_updates_evaluate_only_new_rows_and_columns():
    _, states = _stream(MISSIONS / "cluttered.csv", every_s=1.0)
    later = states[len(states) // 2 :]
    full = [s.result.demo.n * s.result.candidates.g for s in later]
    assert sum(s.rows_evaluated for s in later) < 0.5 * sum(full)


def test_the_streams_distances_are_the_offline_ones_bit_for_bit():
    """The offline pass at the end reuses the stream's d2: it must hold what action_distances evaluates."""
    path = MISSIONS / "square.csv"
    learner, _ = _stream(path, every_s=1.0)
    settings = learner.settings
    demo = resample(read_csv(path), **settings.ingest().resample_options())
    streamed, _ = learner._distances(demo, exact=True)
    offline = action_distances(demo, settings)
    assert np.array_equal(streamed.candidates.pose, offline.candidates.pose)
    assert np.array_equal(streamed.sq_dist, offline.sq_dist)


def test_truncate_drops_the_end():
    learner, _ = _stream(MISSIONS / "flip.csv", every_s=1.0)
    n = learner.samples
    kept_t_s = learner.raw_track().t_s[n - 51]
    learner.truncate(n - 50)
    assert learner.samples == n - 50
    state = learner.update()
    assert state is not None and state.samples == n - 50
    assert state.newest_t_s == kept_t_s and state.result.demo.t_s[-1] <= kept_t_s


def test_too_few_samples_publish_nothing():
    learner = StreamingLearner(LearnSettings.for_frame(PLANAR))
    for k in range(3):
        learner.extend(k * 0.01, (0.0, 1.0, 0.0))
    assert learner.update() is None


def test_samples_out_of_time_order_are_ignored():
    learner = StreamingLearner(LearnSettings.for_frame(PLANAR))
    learner.extend(1.0, (0.0, 1.0, 0.0))
    learner.extend(0.5, (5.0, 1.0, 0.0))
    learner.extend(1.0, (5.0, 1.0, 0.0))
    assert learner.samples == 1
