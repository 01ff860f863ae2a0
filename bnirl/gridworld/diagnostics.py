"""Where a planner loses 0-1 accuracy: its Q for the demonstrator's own targets, without the sampler.

BNIRL's loss mixes two things: how well the planner's Q-values rank the
demonstrator's actions, and which subgoals the posterior picks. With the
true targets (the demonstration records which target each step pursued), the
planner's *oracle loss* is the 0-1 loss of the greedy policy of each step's
target's Q, the first part alone. For every observation the planner gets
wrong we also record whether its greedy move brings the agent exactly as
close to the target in king moves as the demonstrator's (a *geometric tie*:
under V* such moves differ by well under the loss's tie tolerance, so these
mismatches are the planner ranking near-equal moves differently, not heading
the wrong way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bnirl.gridworld.demos import GridDemonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import DEFAULT_TIE_TOL, greedy_sets
from bnirl.gridworld.parallel import PlanOptions, SerialPlanner, WorldSpec
from bnirl.gridworld.planners.rtdp import BOUNDARIES, RTDPConfig


@dataclass(frozen=True)
class OracleLoss:
    """One planner on one demonstration with the true targets."""

    planner: str
    """The planner, with the paper RTDP's boundary (``rtdp/stay-put``)."""
    observations: int
    mismatches: int
    """Observations whose demonstrated action is not in the greedy set of its target's Q."""
    geometric_ties: int
    """Of those, how many have a greedy move exactly as short (king moves) as the demonstrator's."""

    @property
    def loss(self) -> float:
        """Oracle 0-1 loss as a fraction."""
        return self.mismatches / self.observations if self.observations else 0.0


def oracle_loss(
    world: GridWorld,
    demo: GridDemonstration,
    planner: str,
    *,
    seed: int = 0,
    tie_tol: float = DEFAULT_TIE_TOL,
    boundary: str = BOUNDARIES[0],
) -> OracleLoss:
    """The planner's oracle 0-1 loss on ``demo`` (module docstring); ``boundary``: the paper RTDP's."""
    targets = demo.targets
    obs = demo.observed_states
    opts = PlanOptions(planner, rtdp=RTDPConfig(seed=seed, boundary=boundary))
    plan = SerialPlanner().plan(WorldSpec.of(world), opts, targets, demo.states, obs)
    q = plan.q[demo.target_of_step, np.arange(obs.size)]  # (N, A): each step's own target
    ok = greedy_sets(q, tie_tol)[np.arange(obs.size), demo.actions]
    wrong = np.flatnonzero(~ok)
    goal = targets[demo.target_of_step[wrong]]
    chosen = world.next_state[obs[wrong], np.argmax(q[wrong], axis=1)]
    shown = world.next_state[obs[wrong], demo.actions[wrong]]
    ties = int(np.count_nonzero(world.chebyshev(chosen, goal) == world.chebyshev(shown, goal)))
    name = f"{planner}/{boundary}" if planner == "rtdp" else planner
    return OracleLoss(name, int(obs.size), int(wrong.size), ties)
