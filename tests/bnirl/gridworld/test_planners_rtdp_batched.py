"""The batched seed solve (all candidates of a block together) against the per-candidate one."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.demos import random_demonstration
from bnirl.gridworld.learn import candidate_states, learn_bnirl
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.planners import rtdp_kernels as kern
from bnirl.gridworld.planners.rtdp import RTDPConfig, rtdp_subgoal_q, seed_blocks
from bnirl.gridworld.planners.sample_set import Workspace, checked_goal_inputs

OLD = {"seed_solve": "per-candidate", "solve_kernel": "original"}
"""The earlier path: each candidate's seed solved alone, with the earlier kernel."""


def _demo(w: GridWorld, seed: int):
    return random_demonstration(w, np.random.default_rng(seed))


def _q(w: GridWorld, demo, goals, **cfg):
    return rtdp_subgoal_q(
        w.next_state,
        w.outcome_prob,
        w.gamma,
        w.width,
        goals,
        demo.states,
        demo.observed_states,
        config=RTDPConfig(seed=7, **cfg),
    )


@pytest.mark.parametrize("boundary", ["stay-put", "zero-outside"])
@pytest.mark.parametrize("updates", ["trial", "full"])
def test_batched_and_per_candidate_paths_give_the_same_runs_within_tolerance(boundary, updates):
    w = GridWorld(30, 30)
    for seed in range(4):
        demo = _demo(w, seed)
        goals = candidate_states(demo)
        q_old, st_old = _q(w, demo, goals, boundary=boundary, updates=updates, **OLD)
        for cfg in ({}, {"solve_kernel": "original"}, {"seed_solve": "per-candidate"}):
            q_new, st_new = _q(w, demo, goals, boundary=boundary, updates=updates, **cfg)
            # same trials (sample-set sizes and rounds), Q within a few tol of each other
            np.testing.assert_array_equal(st_new[:, :2], st_old[:, :2])
            assert np.abs(q_new - q_old).max() < 1e-4


def test_batched_seed_values_are_within_tol_of_the_seed_fixed_point():
    w = GridWorld(40, 40)
    demo = _demo(w, 3)
    goals = candidate_states(demo)
    ws = Workspace(w.n_states)
    inp = checked_goal_inputs(
        w.next_state, w.outcome_prob, w.gamma, w.width, goals, 1.0, demo.states, demo.observed_states, ws
    )
    arrays = ws.arrays
    n0 = int(kern.seed_set(inp.model, arrays, inp.starts))
    succ, n_self = kern.seed_problem(inp.model, arrays, n0, True)
    block = seed_blocks(demo.states, 8)[0]
    values = np.zeros((n0, block.size))
    tol = 1e-5
    sweeps = kern.batched_seed_solve(inp.model, arrays, n0, succ, n_self, block, np.ones(block.size), tol, values)
    assert np.all(sweeps >= 1)
    for col, g in enumerate(block):
        rs = np.array([g], dtype=np.int64)
        kern.load_rewards(arrays, rs, np.ones(1))
        targets = kern.reward_targets(inp.model, arrays, rs)
        arrays.values[:n0] = 0.0
        kern.solve(inp.model, arrays, n0, targets, 1e-12, True)
        assert np.abs(values[:, col] - arrays.values[:n0]).max() <= tol
        kern.release_growth(arrays, n0, n0, rs)
    kern.release_growth(arrays, 0, n0, np.empty(0, dtype=np.int64))
    assert ws.is_clean()


def test_batched_runs_do_not_depend_on_how_the_candidates_are_split():
    w = GridWorld(30, 30)
    demo = _demo(w, 1)
    goals = candidate_states(demo)
    q_all, st_all = _q(w, demo, goals)
    parts = [_q(w, demo, goals[i::3]) for i in range(3)]
    for i, (q_part, st_part) in enumerate(parts):
        np.testing.assert_array_equal(q_part, q_all[i::3])
        np.testing.assert_array_equal(st_part, st_all[i::3])
    # a goal that is not a demonstration state is a block of its own
    off = np.array([int(s) for s in range(w.n_states) if s not in set(demo.states.tolist())][:2])
    q_off, _ = _q(w, demo, off)
    q_off_old, _ = _q(w, demo, off, **OLD)
    assert np.abs(q_off - q_off_old).max() < 1e-4


def test_seed_blocks_follow_the_first_visits():
    starts = np.array([5, 3, 5, 9, 3, 1, 7])
    blocks = seed_blocks(starts, 2)
    assert [b.tolist() for b in blocks] == [[5, 3], [9, 1], [7]]


def test_learned_subgoals_are_the_same_with_either_path():
    w = GridWorld(25, 25)
    for seed in range(5):
        demo = random_demonstration(w, np.random.default_rng(100 + seed), n_subgoals=2)
        res = [
            learn_bnirl(w, demo, np.random.default_rng(seed), planner="rtdp", sweeps=50, rtdp=RTDPConfig(**cfg))
            for cfg in (OLD, {})
        ]
        np.testing.assert_array_equal(res[0].subgoal_of_observation, res[1].subgoal_of_observation)
        assert res[0].policy_loss_count == res[1].policy_loss_count
        assert np.abs(res[0].learned_q - res[1].learned_q).max() < 1e-4


def test_bad_options():
    with pytest.raises(ValueError, match="seed_solve"):
        RTDPConfig(seed_solve="together")
    with pytest.raises(ValueError, match="solve_kernel"):
        RTDPConfig(solve_kernel="fast")
    with pytest.raises(ValueError, match="seed_block"):
        RTDPConfig(seed_block=0)


def test_worker_chunks_are_cut_at_block_boundaries_and_put_back_in_order():
    from bnirl.gridworld.parallel import (
        PlanOptions,
        WorldSpec,
        join_results,
        ordered_tasks,
        plan_chunk,
        restore_order,
    )

    spec = WorldSpec(30, 30)
    w = GridWorld(30, 30)
    demo = _demo(w, 2)
    goals = candidate_states(demo)
    opts = PlanOptions("rtdp", rtdp=RTDPConfig(seed=3, seed_block=4))
    tasks, perm = ordered_tasks(spec, opts, goals, demo.states, demo.observed_states, 5)
    assert 1 < len(tasks) <= 5
    np.testing.assert_array_equal(np.concatenate([t.goals for t in tasks]), goals[perm])
    block_of = {int(g): b for b, blk in enumerate(seed_blocks(demo.states, 4)) for g in blk}
    seen = [{block_of[int(g)] for g in t.goals} for t in tasks]
    assert all(not (a & b) for i, a in enumerate(seen) for b in seen[i + 1 :])
    whole = plan_chunk(tasks[0].__class__(spec, opts, goals, demo.states, demo.observed_states))
    back = restore_order(join_results([plan_chunk(t) for t in tasks]), perm)
    np.testing.assert_array_equal(back.q, whole.q)
    np.testing.assert_array_equal(back.stats, whole.stats)
    # other planners keep the contiguous split
    _, ident = ordered_tasks(spec, PlanOptions("vi"), goals, demo.states, demo.observed_states, 5)
    np.testing.assert_array_equal(ident, np.arange(goals.size))
