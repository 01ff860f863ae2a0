"""Grid World of the ICRA 2013 paper as a neighbour-table MDP (no S x A x S tensor).

Cells ``(x, y)`` with ``0 <= x < width``, ``0 <= y < height`` are numbered
``s = y * width + x``. Nine actions: the eight king moves and "stay", given by
:data:`DISPLACEMENTS` (action ``k`` aims at displacement ``DISPLACEMENTS[k]``;
:data:`STAY` is the zero displacement).

Noise model (the paper's "0.7 chance of the chosen move"). The nine possible
*outcomes* of a step are the same nine displacements. The chosen action's
displacement happens with probability ``p_success`` (0.7); each of the other
eight displacements happens with probability ``(1 - p_success) / 8`` (0.0375),
so for the stay action the agent drifts to each neighbour with 0.0375 and stays
with 0.7. An outcome that would leave the grid keeps the agent where it is
("moves into a wall stay put"); its probability is added to staying, so every
transition row still sums to one. Because the outcome probabilities do not
depend on the state, the MDP is stored as

* ``next_state[s, k]`` (S, 9) int32: the cell reached by outcome ``k`` from ``s``
  (``s`` itself when ``k`` would cross the border), and
* ``outcome_prob[a, k]`` (9, 9): probability of outcome ``k`` under action ``a``,

i.e. ``P(s' | s, a) = sum_k outcome_prob[a, k] [next_state[s, k] == s']``. A
10^6-cell world takes 36 MB.

Rewards are state rewards ``R(s)`` received at every step spent in ``s``
(including the first), discounted by ``gamma`` (0.99): ``Q(s, a) = R(s) +
gamma * sum_s' P(s' | s, a) V(s')``. A subgoal reward (eq. 4) is ``R(s) = c`` at
the subgoal cell and 0 elsewhere; it is not absorbing (the optimal policy stays
there).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DISPLACEMENTS: np.ndarray = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], dtype=np.int64)
"""(9, 2) displacement ``(dx, dy)`` of each action / outcome; index 4 is stay."""
DISPLACEMENTS.setflags(write=False)
STAY: int = 4
"""Index of the stay action."""
N_ACTIONS: int = 9
MAX_DENSE_STATES: int = 4096
"""Largest world :meth:`GridWorld.dense_transitions` will build (tests only)."""


@dataclass(frozen=True)
class GridWorld:
    """W x H grid, 9 actions, slip noise, discount; transitions as a neighbour table."""

    width: int
    height: int
    p_success: float = 0.7
    gamma: float = 0.99
    next_state: np.ndarray = field(init=False, repr=False, compare=False)
    """(S, 9) int32 successor of each outcome (see module docstring)."""
    outcome_prob: np.ndarray = field(init=False, repr=False, compare=False)
    """(9, 9) probability of outcome k under action a."""

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"grid must be at least 1 x 1, got {self.width} x {self.height}")
        if self.width * self.height >= 2**31:
            raise ValueError("grid too large for int32 state indices")
        if not 0.0 <= self.p_success <= 1.0:
            raise ValueError(f"p_success must be in [0, 1], got {self.p_success}")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}")
        object.__setattr__(self, "next_state", _neighbour_table(self.width, self.height))
        object.__setattr__(self, "outcome_prob", slip_outcome_matrix(self.p_success))

    @property
    def n_states(self) -> int:
        """Number of cells S = W * H."""
        return self.width * self.height

    @property
    def p_slip(self) -> float:
        """Probability of each one of the eight unintended outcomes."""
        return (1.0 - self.p_success) / (N_ACTIONS - 1)

    def state(self, x: np.ndarray | int, y: np.ndarray | int) -> np.ndarray:
        """State index of cell(s) ``(x, y)``."""
        return np.asarray(y, dtype=np.int64) * self.width + np.asarray(x, dtype=np.int64)

    def coords(self, s: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """Cell ``(x, y)`` of state(s) ``s``."""
        s = np.asarray(s, dtype=np.int64)
        return s % self.width, s // self.width

    def chebyshev(self, s: np.ndarray | int, t: np.ndarray | int) -> np.ndarray:
        """King-move distance between states: the fewest steps without noise."""
        sx, sy = self.coords(s)
        tx, ty = self.coords(t)
        return np.maximum(np.abs(sx - tx), np.abs(sy - ty))

    def step(self, s: int, a: int, rng: np.random.Generator) -> int:
        """Sample the next state after action ``a`` in ``s``."""
        k = int(rng.choice(N_ACTIONS, p=self.outcome_prob[a]))
        return int(self.next_state[s, k])

    def dense_transitions(self) -> np.ndarray:
        """(A, S, S) transition tensor, for brute-force checks on small worlds only."""
        n = self.n_states
        if n > MAX_DENSE_STATES:
            raise ValueError(f"dense transitions refused for {n} > {MAX_DENSE_STATES} states")
        p = np.zeros((N_ACTIONS, n, n))
        rows = np.arange(n)
        for a in range(N_ACTIONS):
            for k in range(N_ACTIONS):
                np.add.at(p[a], (rows, self.next_state[:, k]), self.outcome_prob[a, k])
        return p


def slip_outcome_matrix(p_success: float) -> np.ndarray:
    """(9, 9) outcome probabilities: ``p_success`` on the diagonal, the rest spread evenly."""
    q = (1.0 - p_success) / (N_ACTIONS - 1)
    m = np.full((N_ACTIONS, N_ACTIONS), q)
    np.fill_diagonal(m, p_success)
    m.setflags(write=False)
    return m


def _neighbour_table(width: int, height: int) -> np.ndarray:
    """(S, 9) int32 successor of every outcome, border crossings staying put."""
    x = np.arange(width, dtype=np.int64)
    y = np.arange(height, dtype=np.int64)
    table = np.empty((height, width, N_ACTIONS), dtype=np.int32)
    for k, (dx, dy) in enumerate(DISPLACEMENTS):
        nx = x + dx
        ny = y + dy
        okx = (nx >= 0) & (nx < width)
        oky = (ny >= 0) & (ny < height)
        cx = np.where(okx, nx, x)  # blocked in x -> keep x
        cy = np.where(oky, ny, y)
        ok = oky[:, None] & okx[None, :]
        dest = cy[:, None] * width + cx[None, :]
        here = y[:, None] * width + x[None, :]
        table[:, :, k] = np.where(ok, dest, here)
    table.setflags(write=False)
    return table.reshape(width * height, N_ACTIONS)
