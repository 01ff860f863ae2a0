"""Grid World demonstrations as the paper makes them: a greedy controller between random cells.

The demonstrator heads for its current target with the *geometric greedy*
controller: of the nine actions it picks the one whose intended cell is
closest to the target in king-move (Chebyshev) distance, ties broken by
Euclidean distance and then by the lowest action index. The executed step
follows the world's slip noise (sampled from the passed generator). Under the
paper's noise model this controller is optimal for the target's subgoal reward
up to near-ties far below the policy loss's tie tolerance (checked against
exact value iteration in ``tests/bnirl/gridworld/test_demos.py``): with the
slip spread evenly, ``argmax_a Q(s, a) = argmax_a V(next_state[s, a])`` and the
optimal value falls off with Chebyshev distance first.

A demonstration is the visited states ``s_0 .. s_T`` (``s_T`` the last target)
and the action taken in each ``s_t``, ``t < T``; when a target is reached the
demonstrator turns to the next one without taking an action there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bnirl.gridworld.mdp import N_ACTIONS, GridWorld


@dataclass(frozen=True)
class GridDemonstration:
    """A Grid World demonstration: visited states, actions and the targets pursued.

    (The ground station's continuous demonstrations are
    ``groundstation.ingest.planar.Demonstration``.)
    """

    states: np.ndarray
    """(T+1,) visited states, ``states[-1]`` the final target."""
    actions: np.ndarray
    """(T,) action taken in ``states[t]``."""
    targets: np.ndarray
    """(K,) the states the demonstrator aimed at, in order."""
    target_of_step: np.ndarray
    """(T,) index into ``targets`` of the target pursued at step t."""

    @property
    def n_observations(self) -> int:
        """Number of observed state-action pairs T."""
        return int(self.actions.shape[0])

    @property
    def observed_states(self) -> np.ndarray:
        """(T,) the state of each observed state-action pair."""
        return self.states[:-1]


def greedy_action(world: GridWorld, s: int, target: int) -> int:
    """The geometric greedy controller's action from ``s`` toward ``target``."""
    dest = world.next_state[s, :N_ACTIONS].astype(np.int64)  # intended cell of each action
    dx, dy = world.coords(dest)
    tx, ty = world.coords(target)
    cheb = np.maximum(np.abs(dx - tx), np.abs(dy - ty))
    eucl = (dx - tx) ** 2 + (dy - ty) ** 2
    return int(np.lexsort((np.arange(N_ACTIONS), eucl, cheb))[0])


def demonstrate(
    world: GridWorld,
    start: int,
    targets: np.ndarray,
    rng: np.random.Generator,
    *,
    max_steps: int | None = None,
) -> GridDemonstration:
    """Run the greedy controller from ``start`` through ``targets`` in turn, with slip noise."""
    targets = np.asarray(targets, dtype=np.int64).ravel()
    if targets.size == 0:
        raise ValueError("at least one target is needed")
    n = world.n_states
    if not 0 <= start < n or np.any((targets < 0) | (targets >= n)):
        raise ValueError(f"start and targets must be states in [0, {n})")
    legs = np.concatenate([[start], targets])
    if np.any(legs[1:] == legs[:-1]):
        raise ValueError("each target must differ from the state it is approached from")
    if max_steps is None:
        max_steps = 20 * int(np.sum(world.chebyshev(legs[:-1], legs[1:]))) + 100
    p, q = world.p_success, world.p_slip
    states = [int(start)]
    actions: list[int] = []
    leg: list[int] = []
    s = int(start)
    for j, target in enumerate(targets.tolist()):
        while s != target:
            if len(actions) >= max_steps:
                raise RuntimeError(f"demonstration exceeded {max_steps} steps")
            a = greedy_action(world, s, target)
            u = rng.random()
            if u < p or q == 0.0:
                k = a
            else:
                k = min(int((u - p) / q), N_ACTIONS - 2)
                k = k if k < a else k + 1  # the k-th outcome other than a
            actions.append(a)
            leg.append(j)
            s = int(world.next_state[s, k])
            states.append(s)
    return GridDemonstration(
        states=np.array(states, dtype=np.int64),
        actions=np.array(actions, dtype=np.int64),
        targets=targets.copy(),
        target_of_step=np.array(leg, dtype=np.int64),
    )


def random_target(world: GridWorld, origin: int, rng: np.random.Generator, distance: int | None = None) -> int:
    """A uniformly random cell other than ``origin``, or one at exactly ``distance`` king moves."""
    n = world.n_states
    if n < 2:
        raise ValueError("a demonstration needs at least two cells")
    if distance is None:
        while True:
            t = int(rng.integers(n))
            if t != origin:
                return t
    if distance < 1:
        raise ValueError(f"demonstration distance must be >= 1, got {distance}")
    ox, oy = (int(c) for c in world.coords(origin))
    ring = _ring(distance)
    cx = ox + ring[:, 0]
    cy = oy + ring[:, 1]
    ok = (cx >= 0) & (cx < world.width) & (cy >= 0) & (cy < world.height)
    if not np.any(ok):
        raise ValueError(f"no cell at distance {distance} from ({ox}, {oy}) in a {world.width} x {world.height} grid")
    i = int(rng.choice(np.flatnonzero(ok)))
    return int(world.state(cx[i], cy[i]))


def random_demonstration(
    world: GridWorld,
    rng: np.random.Generator,
    *,
    n_subgoals: int = 1,
    distance: int | None = None,
) -> GridDemonstration:
    """From a random start through ``n_subgoals`` random targets in turn (the paper's demos).

    ``distance`` fixes the king-move distance of every leg (for length sweeps);
    by default targets are uniform over the grid.
    """
    if n_subgoals < 1:
        raise ValueError(f"n_subgoals must be >= 1, got {n_subgoals}")
    start = int(rng.integers(world.n_states))
    if distance is not None:
        # a start from which the first leg fits
        for _ in range(1000):
            try:
                random_target(world, start, rng, distance)
                break
            except ValueError:
                start = int(rng.integers(world.n_states))
    targets = []
    here = start
    for _ in range(n_subgoals):
        here = random_target(world, here, rng, distance)
        targets.append(here)
    return demonstrate(world, start, np.array(targets), rng)


def _ring(d: int) -> np.ndarray:
    """(8d, 2) offsets at Chebyshev distance exactly ``d``."""
    r = np.arange(-d, d + 1)
    top = np.stack([r, np.full_like(r, -d)], axis=1)
    bottom = np.stack([r, np.full_like(r, d)], axis=1)
    side = np.arange(-d + 1, d)
    left = np.stack([np.full_like(side, -d), side], axis=1)
    right = np.stack([np.full_like(side, d), side], axis=1)
    return np.concatenate([top, bottom, left, right])
