"""Per-candidate planning in parallel gives exactly the serial results (local processes and Dask)."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.demos import random_demonstration
from bnirl.gridworld.learn import candidate_states, learn_bnirl
from bnirl.gridworld.parallel import (
    DaskPlanner,
    LocalPlanner,
    PlanOptions,
    SerialPlanner,
    WorldSpec,
    split_tasks,
    world_for,
)

SPEC = WorldSpec(36, 30)


@pytest.fixture(scope="module")
def demo():
    return random_demonstration(world_for(SPEC), np.random.default_rng(11), n_subgoals=2)


def test_chunks_cover_the_candidates_in_order(demo):
    goals = candidate_states(demo)
    tasks = split_tasks(SPEC, PlanOptions(), goals, demo.states, demo.observed_states, 7)
    assert np.array_equal(np.concatenate([t.goals for t in tasks]), goals)
    assert len(tasks) == 7


@pytest.mark.parametrize("planner", ["rtdp", "vi"])
def test_local_processes_equal_serial(demo, planner):
    goals = candidate_states(demo)
    opts = PlanOptions(planner)
    serial = SerialPlanner().plan(SPEC, opts, goals, demo.states, demo.observed_states)
    with LocalPlanner(2, SPEC) as pool:
        par = pool.plan(SPEC, opts, goals, demo.states, demo.observed_states)
        assert len(pool.worker_pids()) == 2
    assert np.array_equal(par.q, serial.q)
    assert np.array_equal(par.stats, serial.stats)


def test_dask_local_cluster_on_loopback_equals_serial(demo):
    distributed = pytest.importorskip("distributed")
    world = world_for(SPEC)
    serial = learn_bnirl(world, demo, np.random.default_rng(5))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                                  ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        with DaskPlanner(cluster.scheduler_address) as dp:
            assert dp.n_workers == 2
            dp.warm_up(SPEC)
            par = learn_bnirl(world, demo, np.random.default_rng(5), executor=dp)
    assert np.array_equal(par.posterior.labels, serial.posterior.labels)
    assert np.array_equal(par.subgoal_states, serial.subgoal_states)
    assert np.array_equal(par.learned_q, serial.learned_q)
    assert par.policy_loss == serial.policy_loss
