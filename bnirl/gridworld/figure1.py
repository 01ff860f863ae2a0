"""Fig. 1 of the paper: how RTDP's sample set and value function grow over the rounds.

One random demonstration on a 40 x 40 grid, the candidate subgoal its final
state, the paper's RTDP (:mod:`bnirl.gridworld.planners.rtdp`). The figure
shows growth over rounds, so it takes the first demonstration seed from
``seed`` on whose run has at least ``min_rounds`` rounds (three distinct
rounds to show) and says how many seeds it tried (``tried``); how often the
sample set grows at all is the benchmark's ``grew_fraction``.
The run records the sample-set size of each round; the values shown for a
round are that round's sample set (the first ``sizes[r]`` states) solved to
the tolerance under the run's boundary
(:func:`bnirl.gridworld.planners.rtdp.solve_sample_set`): the seed solve's
values in the first round, the run's own final values in the last, and in
between the fixed point that Barto's per-trial backups move toward (the run
itself solves only the seed and the final set). Panels (a)-(c): the first
round, a middle one and the last; (d): the size per round.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bnirl.gridworld.demos import GridDemonstration, random_demonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.planners.rtdp import RTDPConfig, RTDPResult, rtdp, solve_sample_set

FIGURE1_SIDE = 40
"""The paper's Fig. 1 grid."""
MIN_ROUNDS = 3
MAX_TRIES = 50


@dataclass(frozen=True)
class Figure1Data:
    """A demonstration, one RTDP run on its final state, and snapshots of three rounds."""

    world: GridWorld
    demo: GridDemonstration
    goal: int
    result: RTDPResult
    snapshots: list[tuple[int, np.ndarray, np.ndarray]]
    """``(round index, sample-set states, their values)`` for the rounds shown."""
    seed: int
    """The demonstration seed shown."""
    boundary: str
    """The paper RTDP's sample-set boundary of the run."""
    tried: int
    """Seeds tried to find one with ``min_rounds`` rounds."""

    def as_json(self) -> dict[str, object]:
        """What the figure shows, as numbers."""
        return {
            "grid": f"{self.world.width}x{self.world.height}",
            "observations": self.demo.n_observations,
            "goal": self.goal,
            "rounds": self.result.rounds,
            "converged": self.result.converged,
            "sizes": self.result.sizes.tolist(),
            "snapshot_rounds": [r + 1 for r, _, _ in self.snapshots],
            "seed": self.seed,
            "seeds_tried": self.tried,
            "boundary": self.boundary,
        }


def shown_rounds(rounds: int) -> list[int]:
    """Round indices of panels (a)-(c): first, middle, last (fewer if there are fewer rounds)."""
    return sorted({0, (rounds - 1) // 2, rounds - 1})


def figure1_data(
    *, seed: int = 0, subgoals: int = 1, side: int = FIGURE1_SIDE, min_rounds: int = MIN_ROUNDS
) -> Figure1Data:
    """Run the paper's RTDP on a seeded ``side`` x ``side`` demonstration and snapshot it."""
    world = GridWorld(side, side)
    for tried in range(1, MAX_TRIES + 1):
        s = seed + tried - 1
        demo = random_demonstration(world, np.random.default_rng([s, 1]), n_subgoals=subgoals)
        goal = int(demo.states[-1])
        config = RTDPConfig(seed=s)
        res = rtdp(
            world.next_state,
            world.outcome_prob,
            world.gamma,
            world.width,
            [goal],
            [1.0],
            demo.states,
            demo.observed_states,
            config=config,
        )
        if res.rounds >= min_rounds:
            break
    snaps = []
    for r in shown_rounds(res.rounds):
        states = res.states[: res.sizes[r]]
        values = solve_sample_set(
            world.next_state,
            world.outcome_prob,
            world.gamma,
            world.width,
            [goal],
            [1.0],
            states,
            tol=config.tol,
            boundary=config.boundary,
        )
        snaps.append((r, states, values))
    return Figure1Data(world, demo, goal, res, snaps, s, boundary=config.boundary, tried=tried)
