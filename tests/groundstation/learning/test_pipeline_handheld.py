"""The default pipeline against the generator's truth on demonstrations of different families (tuning seeds)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.ingest.track import RawTrack, resample
from groundstation.learning.pipeline import LearnSettings, learn_demonstration
from groundstation.learning.subgoals import RAW
from groundstation.testing.handheld import generate
from groundstation.testing.quality import score_run


@pytest.mark.parametrize("seed", [14, 3, 4, 10, 41])
def test_defaults_recover_the_truth_in_the_raw_mode(seed):
    """14: banked level polygon; 3: flips, ends away; 4: pass-through corners; 10: partial rolls; 41: flips
    and pass-through corners, flight-like bank."""
    truth = generate(seed)
    demo = resample(RawTrack(t_s=truth.samples[:, 0], pose=truth.samples[:, 1:4], vel=None, source=str(seed)))
    for settings in (LearnSettings(), LearnSettings(subgoals=RAW)):
        res = learn_demonstration(demo, settings)
        learned = np.array([s.pose() for s in res.subgoals])
        s = score_run(learned, res.sequence, res.posterior.n_partitions, truth.task.stations, truth.task.visits)
        assert s["raw_count_ok"] and s["count_ok"], s
        assert s["sequence_exact"]
        # 5 cm where the person stops; a pass-through corner is cut (the next leg starts before it), so
        # its subgoal lies on the cut path: 10 cm
        passed = {v for v, d in zip(truth.task.visits, truth.task.dwell_s, strict=True) if d == 0.0}
        stopped = {v for v, d in zip(truth.task.visits, truth.task.dwell_s, strict=True) if d > 0.0}
        for k, station in enumerate(truth.task.stations):
            nearest = float(np.min(np.hypot(*(learned[:, :2] - station[:2]).T)))
            assert nearest < (0.05 if k in stopped or k not in passed else 0.10), (k, nearest)
        assert max(s["roll_err_rad"]) < math.radians(10)


def test_two_chains_return_the_better_mode():
    """Short demonstrations get two chains by default (seeds ``seed`` and ``[seed, 1]``) and keep the more
    probable mode. Tuning seed 125 (9 stations, 1,252 observations): the two chains end in different modes, and
    the result is the more probable of them, whichever chain found it."""
    truth = generate(125)
    demo = resample(RawTrack(t_s=truth.samples[:, 0], pose=truth.samples[:, 1:4], vel=None, source="125"))
    two = learn_demonstration(demo, LearnSettings())
    first = learn_demonstration(demo, LearnSettings(chains=1))
    assert len(two.posterior.chain_log_posteriors) == 2
    assert two.posterior.chain_log_posteriors[0] == first.posterior.log_posterior
    assert len(set(two.posterior.chain_log_posteriors)) == 2  # the chains end in different modes
    assert two.posterior.log_posterior == max(two.posterior.chain_log_posteriors)
    assert two.posterior.n_partitions == truth.task.stations.shape[0]
    with pytest.raises(ValueError, match="chains"):
        LearnSettings(chains=0)
