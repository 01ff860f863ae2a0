"""Per-candidate planning in worker processes gives exactly the serial results, for every planner."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from bnirl.gridworld.demos import random_demonstration
from bnirl.gridworld.learn import candidate_states
from bnirl.gridworld.parallel import (
    PLANNERS,
    LocalPlanner,
    PlanOptions,
    SerialPlanner,
    WorldSpec,
    split_tasks,
    world_for,
)
from bnirl.gridworld.planners.rtdp import RTDPConfig

SPEC = WorldSpec(36, 30)


@pytest.fixture(scope="module")
def demo():
    return random_demonstration(world_for(SPEC), np.random.default_rng(11), n_subgoals=2)


def test_chunks_cover_the_candidates_in_order(demo):
    goals = candidate_states(demo)
    tasks = split_tasks(SPEC, PlanOptions(), goals, demo.states, demo.observed_states, 7)
    assert np.array_equal(np.concatenate([t.goals for t in tasks]), goals)
    assert len(tasks) == 7


def test_local_processes_equal_serial_for_every_planner(demo):
    goals = candidate_states(demo)
    before = {p.pid for p in multiprocessing.active_children()}
    with LocalPlanner(2, SPEC) as pool:
        workers = {p.pid for p in multiprocessing.active_children()} - before
        assert len(workers) == 2  # started (and warmed up) at construction
        for planner in PLANNERS:
            opts = PlanOptions(planner, rtdp=RTDPConfig(seed=4))
            serial = SerialPlanner().plan(SPEC, opts, goals, demo.states, demo.observed_states)
            par = pool.plan(SPEC, opts, goals, demo.states, demo.observed_states)
            assert np.array_equal(par.q, serial.q), planner
            assert np.array_equal(par.stats, serial.stats), planner
    assert not ({p.pid for p in multiprocessing.active_children()} & workers)


def test_unknown_planner_is_rejected():
    with pytest.raises(ValueError, match="planner"):
        PlanOptions("magic")
