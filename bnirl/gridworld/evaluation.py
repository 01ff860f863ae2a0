"""The paper's 0-1 loss: the learned reward's optimal actions, from exact Q* (not the planner's Q).

The ICRA 2013 paper scores "the learned policy (i.e. the optimal actions given
the learned reward function)". A learner's planner (RTDP) gives approximate
Q-values; scoring with them mixes what was learned with how well the planner
ranks near-equal moves. So every method is scored here the same way: the
learned reward is solved by exact value iteration on the whole grid
(:func:`~bnirl.gridworld.planners.value_iteration.value_iteration_single`,
``|V - V*| <= 1e-6``) and the loss of :mod:`bnirl.gridworld.metrics` is taken
from its Q at the observed states. For BNIRL the learned reward of observation
``i`` is the subgoal reward (eq. 4) of its partition, so a demonstration needs
one solve per distinct learned subgoal; for Abbeel & Ng it is the output
component's ``w . phi``. These solves are evaluation, not learning: they are
timed on their own (``eval_seconds``). Solved subgoal rewards are cached per
process (several methods often learn the same subgoals of a demonstration).

Subgoal agreement with the true target is :func:`target_agreement`; with
BNIRL-VI's subgoals, across results, :func:`bnirl.gridworld.agreement.annotate`.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from bnirl.gridworld.demos import GridDemonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import DEFAULT_TIE_TOL, policy_mismatches
from bnirl.gridworld.planners.rewards import SparseRewards, linear_indicator_reward, subgoal_rewards
from bnirl.gridworld.planners.value_iteration import DEFAULT_TOL, q_values, value_iteration_single

CACHE_ENTRIES = 64
"""Subgoal solves kept per process (Q at one demonstration's observations each)."""


@dataclass(frozen=True)
class PaperLoss:
    """The 0-1 loss of a learned reward's optimal policy on the demonstration."""

    count: int
    """Observations whose demonstrated action is not optimal for the learned reward (the paper's count)."""
    fraction: float
    """``count`` over the number of observations."""
    seconds: float
    """Time of the exact solves (evaluation, not learning)."""
    solves: int
    """Exact value iterations run (cache misses)."""


def exact_q(world: GridWorld, rewards: SparseRewards, query: np.ndarray) -> np.ndarray:
    """(len(query), A) exact Q* of one state reward at ``query``, by value iteration on the grid."""
    vi = value_iteration_single(world.next_state, world.outcome_prob, world.gamma, rewards, tol=DEFAULT_TOL)
    if not vi.converged:
        raise RuntimeError("exact value iteration did not converge")
    return q_values(world.next_state, world.outcome_prob, world.gamma, rewards, vi.values, query)[0]


class SubgoalQCache:
    """Exact Q* of subgoal rewards at a demonstration's observations, least recently used first out."""

    def __init__(self, entries: int = CACHE_ENTRIES) -> None:
        self._entries = entries
        self._store: OrderedDict[tuple, np.ndarray] = OrderedDict()

    def get(self, world: GridWorld, goal: int, c: float, query: np.ndarray) -> tuple[np.ndarray, bool]:
        """Q* of goal's eq.-4 reward at ``query``; True when it had to be solved now."""
        key = (world.width, world.height, world.p_success, world.gamma, int(goal), float(c), query.tobytes())
        hit = self._store.get(key)
        if hit is not None:
            self._store.move_to_end(key)
            return hit, False
        q = exact_q(world, subgoal_rewards([int(goal)], world.n_states, c), query)
        self._store[key] = q
        if len(self._store) > self._entries:
            self._store.popitem(last=False)
        return q, True


_CACHE = SubgoalQCache()


def bnirl_paper_loss(
    world: GridWorld,
    demo: GridDemonstration,
    subgoal_of_observation: np.ndarray,
    *,
    c: float = 1.0,
    tie_tol: float = DEFAULT_TIE_TOL,
    cache: SubgoalQCache | None = None,
) -> PaperLoss:
    """0-1 loss of BNIRL's learned policy: at ``s_i``, the optimal actions of ``i``'s subgoal reward."""
    store = cache if cache is not None else _CACHE
    obs = demo.observed_states
    sub = np.asarray(subgoal_of_observation, dtype=np.int64)
    if sub.shape != obs.shape:
        raise ValueError(f"subgoal_of_observation must have shape {obs.shape}, got {sub.shape}")
    t0 = time.perf_counter()
    q = np.empty((obs.size, world.outcome_prob.shape[0]))
    solves = 0
    for g in np.unique(sub):
        qg, solved = store.get(world, int(g), c, obs)
        rows = sub == g
        q[rows] = qg[rows]
        solves += int(solved)
    count = policy_mismatches(q, demo.actions, tie_tol)
    return PaperLoss(count, count / obs.size, time.perf_counter() - t0, solves)


def linear_paper_loss(
    world: GridWorld,
    demo: GridDemonstration,
    feature_states: np.ndarray,
    weights: np.ndarray,
    *,
    tie_tol: float = DEFAULT_TIE_TOL,
) -> PaperLoss:
    """0-1 loss of the optimal policy of the linear reward ``w . phi`` (Abbeel's output)."""
    t0 = time.perf_counter()
    q = exact_q(world, linear_indicator_reward(feature_states, weights, world.n_states), demo.observed_states)
    count = policy_mismatches(q, demo.actions, tie_tol)
    return PaperLoss(count, count / demo.n_observations, time.perf_counter() - t0, 1)


def true_subgoals(demo: GridDemonstration) -> np.ndarray:
    """(N,) the target the demonstrator pursued at each observation."""
    return demo.targets[demo.target_of_step]


def target_agreement(
    world: GridWorld, demo: GridDemonstration, subgoal_of_observation: np.ndarray
) -> tuple[float, float]:
    """Fraction of observations whose learned subgoal is the true target, and the mean king-move
    distance between them."""
    truth = true_subgoals(demo)
    sub = np.asarray(subgoal_of_observation, dtype=np.int64)
    return float(np.mean(sub == truth)), float(np.mean(world.chebyshev(sub, truth)))
