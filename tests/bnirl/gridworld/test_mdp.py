"""The Grid World MDP: neighbour table, the 0.7 / 0.3 slip model, walls, memory."""

from __future__ import annotations

import numpy as np
import pytest

from bnirl.gridworld.mdp import DISPLACEMENTS, MAX_DENSE_STATES, N_ACTIONS, STAY, GridWorld


def test_actions_are_the_eight_king_moves_and_stay():
    moves = {tuple(d) for d in DISPLACEMENTS.tolist()}
    assert moves == {(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)}
    assert tuple(DISPLACEMENTS[STAY]) == (0, 0)


def test_outcome_split_is_07_on_the_chosen_move_and_00375_on_each_other():
    w = GridWorld(3, 3)
    m = w.outcome_prob
    assert np.allclose(np.diag(m), 0.7)
    off = m[~np.eye(N_ACTIONS, dtype=bool)]
    assert np.allclose(off, 0.3 / 8)
    assert np.allclose(m.sum(axis=1), 1.0)


@pytest.mark.parametrize("shape", [(1, 1), (1, 5), (4, 3), (7, 7)])
def test_dense_transition_rows_sum_to_one(shape):
    w = GridWorld(*shape)
    p = w.dense_transitions()
    assert p.shape == (N_ACTIONS, w.n_states, w.n_states)
    assert np.all(p >= 0)
    assert np.allclose(p.sum(axis=2), 1.0)


def test_interior_move_follows_the_displacement_and_walls_stay_put():
    w = GridWorld(5, 4)
    for s in range(w.n_states):
        x, y = (int(c) for c in w.coords(s))
        for k, (dx, dy) in enumerate(DISPLACEMENTS.tolist()):
            nx, ny = x + dx, y + dy
            inside = 0 <= nx < 5 and 0 <= ny < 4
            expect = int(w.state(nx, ny)) if inside else s
            assert w.next_state[s, k] == expect


def test_corner_stay_probability_collects_blocked_outcomes():
    w = GridWorld(4, 4)
    corner = int(w.state(0, 0))
    p = w.dense_transitions()
    # stay action in a corner: 0.7 plus the five outcomes that would leave the grid
    assert p[STAY, corner, corner] == pytest.approx(0.7 + 5 * 0.3 / 8)
    # moving into the corner's wall: blocked chosen move + stay outcome + 4 other blocked
    left = 3  # (-1, 0)
    assert tuple(DISPLACEMENTS[left]) == (-1, 0)
    assert p[left, corner, corner] == pytest.approx(0.7 + 5 * 0.3 / 8)


def test_step_samples_the_outcome_distribution():
    w = GridWorld(9, 9)
    rng = np.random.default_rng(5)
    s = int(w.state(4, 4))
    a = 2  # (+1, -1)
    n = 40_000
    counts = np.zeros(w.n_states)
    for _ in range(n):
        counts[w.step(s, a, rng)] += 1
    p = w.dense_transitions()[a, s]
    assert np.all(np.abs(counts / n - p) < 5 * np.sqrt(p * (1 - p) / n) + 1e-12)


def test_million_state_world_is_a_36_mb_neighbour_table():
    w = GridWorld(1000, 1000)
    assert w.next_state.dtype == np.int32
    assert w.next_state.nbytes == 10**6 * 9 * 4
    assert not w.next_state.flags.writeable
    with pytest.raises(ValueError, match="dense transitions refused"):
        w.dense_transitions()
    assert MAX_DENSE_STATES < w.n_states


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError):
        GridWorld(0, 3)
    with pytest.raises(ValueError):
        GridWorld(3, 3, p_success=1.5)
    with pytest.raises(ValueError):
        GridWorld(3, 3, gamma=1.0)


def test_chebyshev_is_the_king_move_distance():
    w = GridWorld(10, 10)
    assert w.chebyshev(w.state(1, 2), w.state(7, 4)) == 6
    assert w.chebyshev(w.state(3, 3), w.state(3, 3)) == 0
