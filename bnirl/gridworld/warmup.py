"""Load or compile every numba kernel of the Grid World methods before anything is timed.

The kernels are compiled on first use (and cached on disk by numba, so a later
process only loads them). The benchmark pays that once per process, for every
method alike, by running each method on a tiny world, and reports the cost
once (``jit_warmup_seconds``). The far-field table is *not* part of the
warm-up: it is the far-field methods' own set-up, built and timed separately
(:func:`far_field_setup`), after its kernels are compiled here.
"""

from __future__ import annotations

import time

import numpy as np

from bnirl.gridworld.abbeel import AbbeelOptions, learn_abbeel
from bnirl.gridworld.demos import random_demonstration
from bnirl.gridworld.learn import learn_bnirl
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.planners.farfield import FarField, compile_table_kernels, far_field

TINY_SIDE = 6
"""Side of the warm-up world (every code path runs, in milliseconds)."""


def _run_tiny(planners: tuple[str, ...], p_success: float, gamma: float) -> None:
    world = GridWorld(TINY_SIDE, TINY_SIDE, p_success=p_success, gamma=gamma)
    demo = random_demonstration(world, np.random.default_rng(0), n_subgoals=2)
    for planner in planners:
        learn_bnirl(world, demo, np.random.default_rng(0), planner=planner, sweeps=2)
        learn_abbeel(world, demo, options=AbbeelOptions(planner=planner, max_iter=2))


def compile_kernels(*, farfield: bool, p_success: float = 0.7, gamma: float = 0.99) -> float:
    """Run every method on a tiny world (far-field ones too if asked); returns the seconds taken.

    With ``farfield`` the far-field table of ``(p_success, gamma)`` must be built
    in between: this builds it (through :func:`far_field_setup`) but does not
    count its build in the returned time.
    """
    t0 = time.perf_counter()
    _run_tiny(("vi", "rtdp"), p_success, gamma)
    compile_table_kernels()
    seconds = time.perf_counter() - t0
    if farfield:
        far_field_setup(p_success, gamma)
        t1 = time.perf_counter()
        _run_tiny(("rtdp-farfield",), p_success, gamma)
        seconds += time.perf_counter() - t1
    return seconds


def far_field_setup(p_success: float = 0.7, gamma: float = 0.99) -> FarField:
    """The far-field table of a noise model (built now if this process has none yet).

    Its ``build_seconds`` is what a fresh run of a far-field method pays.
    """
    return far_field(p_success, gamma)
