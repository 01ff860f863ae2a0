"""Far-field estimate of a subgoal's value in an open grid, for states RTDP has not sampled.

Away from the subgoal the optimal value of the slip-noise grid world decays
exponentially, ``V*(x) ~ C exp(-phi(x))`` with ``x`` the offset from the
subgoal. Substituting ``V = exp(-k . x)`` into the Bellman equation (reward 0
there) gives the condition on the decay vector ``k``::

    H(k) = gamma * max_a sum_j outcome_prob[a, j] exp(-k . delta_j) = 1

``H`` is convex, so ``{k : H(k) <= 1}`` is convex and ``phi`` is its support
function ``phi(x) = max {k . x : H(k) <= 1}``, a norm (the large-deviation rate
of reaching the subgoal). It is tabulated once per noise model as
``phi(a, b) = a * f(b / a)``, ``a >= b >= 0`` the larger and smaller absolute
offsets (the grid's 8-fold symmetry).

Near the subgoal the estimate is exact for an open grid: the values of a
subgoal in the middle of a (2*128+1)^2 grid, solved once per noise model by
:func:`bnirl.gridworld.planners.value_iteration.value_iteration`, tabulated for offsets up
to ``WINDOW_RADIUS``. Beyond, ``V* exp(phi)`` is constant along the axes (to
~1e-7) but drifts slowly elsewhere (-0.5 % per unit of ``sqrt(r)`` on the
diagonal), so the prefactor is fitted per direction as
``ln(V* exp(phi)) = A + B sqrt(a)`` (``a`` the larger absolute offset) on
distances 24..112 of the solved grid and extrapolated. Checked against exact
value iteration to distance 200 in the tests (within about 1 %). Without noise
the estimate is exact everywhere (``phi = ln(1/gamma) * chebyshev``).

Walls. A subgoal next to a wall is worth more everywhere: slips into the wall
keep the agent at the subgoal. Exact value iteration shows that the ratio
``V* / V_open`` is then nearly the same constant over the whole grid (1.155 for
a subgoal on a wall, 1.281 in a corner, 1.002 two cells from a wall, 1.000 from
four on; 0.7 / 0.3 noise, gamma 0.99), so the estimate is multiplied by a
*wall factor* that depends only on the subgoal's distances to the nearest
vertical and horizontal walls, solved once per noise model on small grids.
Otherwise walls are ignored (a relaxation), and the estimate is not a bound;
:mod:`bnirl.gridworld.planners.rtdp_farfield` documents where it is used.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numba
import numpy as np

from bnirl.gridworld.mdp import DISPLACEMENTS, GridWorld, slip_outcome_matrix

if TYPE_CHECKING:
    from bnirl.gridworld.planners.value_iteration import VIResult

N_RATIO = 2049
"""Table points for f(r), r in [0, 1]."""
N_DIRECTIONS = 4096
"""Directions of k used to trace the boundary H(k) = 1."""
WINDOW_RADIUS = 32
"""Half-width of the tabulated exact open-grid values around the subgoal."""
SOLVE_RADIUS = 128
"""Half-width of the open grid actually solved (walls far from the table and the fit)."""
FIT_RADII = (24, 112)
"""King-move distances over which the far-field prefactor is fitted."""
N_FIT = 257
"""Directions (ratios b/a in [0, 1]) at which the prefactor is fitted."""
WALL_RADIUS = 6
"""Subgoals this close to a wall get a wall factor; farther ones count as open."""
WALL_MARGIN = 40
"""Open cells beyond the subgoal when solving for a wall factor."""


@dataclass(frozen=True)
class FarField:
    """Tabulated ``phi`` and prefactor ``C`` (per unit reward) of one noise model and discount."""

    p_success: float
    gamma: float
    ratio_table: np.ndarray
    """(N_RATIO,) ``f(r)`` on ``r = linspace(0, 1, N_RATIO)``."""
    window: np.ndarray
    """(2R+1, 2R+1) exact open-grid value per unit reward at offsets ``[dy + R, dx + R]``."""
    prefactor: np.ndarray
    """(2, N_FIT) ``(A, B)`` of ``ln(V exp(phi)) = A + B sqrt(a)`` per ratio ``b / a``."""
    axis_excess: float
    """Bound on ``estimate(a, b) / estimate(a, 0)`` (>= 1): how much an off-axis offset can
    exceed the axis one at the same king-move distance (search pruning uses it)."""
    wall_factor: np.ndarray
    """(W+1, W+1) ``V*(g) / V_open(g)`` for a subgoal ``a < W`` cells from a vertical and
    ``b < W`` from a horizontal wall; index ``W`` (= WALL_RADIUS) means "far from that wall"
    (``[W, W]`` is exactly 1)."""
    build_seconds: float = field(default=0.0, compare=False)
    """Wall time :func:`far_field` took to build this table (a fresh run pays it once)."""

    def phi(self, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """Decay exponent ``phi`` of offsets ``(dx, dy)``."""
        dx, dy = np.broadcast_arrays(np.asarray(dx, dtype=np.int64), np.asarray(dy, dtype=np.int64))
        out = np.empty(dx.shape)
        _phi_many(dx.ravel(), dy.ravel(), self.ratio_table, out.reshape(-1))
        return out

    def wall_factors(self, goals: np.ndarray, width: int, height: int) -> np.ndarray:
        """Wall factor of each goal state in a ``width`` x ``height`` grid (1 in the open)."""
        goals = np.asarray(goals, dtype=np.int64)
        gx = goals % width
        gy = goals // width
        a = np.minimum(np.minimum(gx, width - 1 - gx), WALL_RADIUS)
        b = np.minimum(np.minimum(gy, height - 1 - gy), WALL_RADIUS)
        return self.wall_factor[a, b]

    @property
    def radius(self) -> int:
        """Half-width R of the exact window."""
        return (self.window.shape[0] - 1) // 2

    def value(self, dx: np.ndarray, dy: np.ndarray, c: float = 1.0) -> np.ndarray:
        """Estimated open-grid value of offsets ``(dx, dy)`` from a subgoal with reward ``c``.

        Inside the window the exact table; beyond it the far field
        ``exp(A(t) + B(t) sqrt(a) - phi(x))`` with ``a >= b`` the absolute offsets
        and ``t = b / a`` (module docstring).
        """
        dx, dy = np.broadcast_arrays(np.asarray(dx, dtype=np.int64), np.asarray(dy, dtype=np.int64))
        out = np.empty(dx.shape)
        _estimate_many(dx.ravel(), dy.ravel(), self.ratio_table, self.window, self.prefactor, out.reshape(-1))
        return c * out


@numba.njit(cache=True, inline="always")
def phi_offset(dx, dy, table):
    """Far-field exponent of offset ``(dx, dy)`` from the ratio table."""
    ax = abs(dx)
    ay = abs(dy)
    a = max(ax, ay)
    if a == 0:
        return 0.0
    b = min(ax, ay)
    x = (b / a) * (table.shape[0] - 1)
    i = int(x)
    if i >= table.shape[0] - 1:
        return a * table[table.shape[0] - 1]
    f = x - i
    return a * (table[i] + f * (table[i + 1] - table[i]))


@numba.njit(cache=True, inline="always")
def estimate_offset(dx, dy, table, window, pref):
    """Open-grid value estimate (per unit reward) of ``(dx, dy)``; see :meth:`FarField.value`."""
    rad = (window.shape[0] - 1) // 2
    ax = abs(dx)
    ay = abs(dy)
    a = max(ax, ay)
    if a <= rad:
        return window[dy + rad, dx + rad]
    b = min(ax, ay)
    x = (b / a) * (pref.shape[1] - 1)
    i = min(int(x), pref.shape[1] - 2)
    f = x - i
    ca = pref[0, i] + f * (pref[0, i + 1] - pref[0, i])
    cb = pref[1, i] + f * (pref[1, i + 1] - pref[1, i])
    return math.exp(ca + cb * math.sqrt(a) - phi_offset(dx, dy, table))


@numba.njit(cache=True)
def _phi_many(dx, dy, table, out):
    for i in range(dx.shape[0]):
        out[i] = phi_offset(dx[i], dy[i], table)


@numba.njit(cache=True)
def _estimate_many(dx, dy, table, window, pref, out):
    for i in range(dx.shape[0]):
        out[i] = estimate_offset(dx[i], dy[i], table, window, pref)


def compile_table_kernels() -> None:
    """Compile (or load) the kernels :func:`far_field` uses, without building a table."""
    one = np.zeros(1, dtype=np.int64)
    _phi_many(one, one, np.zeros(3), np.empty(1))
    _estimate_many(one, one, np.zeros(3), np.zeros((3, 3)), np.zeros((2, 3)), np.empty(1))
    _support(np.zeros(2), np.zeros(2), np.zeros(2), np.empty(2))
    from bnirl.gridworld.planners.rewards import subgoal_rewards
    from bnirl.gridworld.planners.value_iteration import value_iteration_single

    tiny = GridWorld(3, 3)
    value_iteration_single(
        tiny.next_state, tiny.outcome_prob, tiny.gamma, subgoal_rewards([0], tiny.n_states), tol=1e-3
    )


_DX = DISPLACEMENTS[:, 0].astype(np.float64)
_DY = DISPLACEMENTS[:, 1].astype(np.float64)


def _hamiltonian(k: np.ndarray, p: float, q: float, gamma: float) -> np.ndarray:
    """``H(k)`` of the module docstring for each row ``k = (kx, ky)`` of ``k``."""
    # kx*dx + ky*dy without the (..., 9, 2) temporary: the same two products and one sum
    e = np.exp(-(k[..., 0, None] * _DX + k[..., 1, None] * _DY))
    return gamma * ((p - q) * e.max(-1) + q * e.sum(-1))


Solver = Callable[..., "VIResult"]
"""``value_iteration``-compatible solver of one reward (``(next_state, outcome_prob, gamma,
rewards, tol=...)`` -> :class:`VIResult`)."""


@functools.lru_cache(maxsize=8)
def far_field(p_success: float, gamma: float) -> FarField:
    """Tabulate the far-field estimate for a noise model (cached per process; ``build_seconds``)."""
    from bnirl.gridworld.planners.value_iteration import value_iteration_single

    return build_far_field(p_success, gamma, value_iteration_single)


def build_far_field(p_success: float, gamma: float, solve: Solver) -> FarField:
    """The table of :func:`far_field`, its open-grid and wall solves done by ``solve``.

    :func:`far_field` uses the compiled single-reward solver; the general
    :func:`bnirl.gridworld.planners.value_iteration.value_iteration` gives the same
    table bit for bit (tested), only slower.
    """
    t_start = time.perf_counter()
    m = slip_outcome_matrix(p_success)
    table = _ratio_table(float(m[0, 0]), float(m[0, 1]), gamma)
    from bnirl.gridworld.planners.rewards import subgoal_rewards

    side = 2 * SOLVE_RADIUS + 1
    world = GridWorld(side, side, p_success=p_success, gamma=gamma)
    centre = int(world.state(SOLVE_RADIUS, SOLVE_RADIUS))
    vi = solve(world.next_state, world.outcome_prob, gamma, subgoal_rewards([centre], world.n_states), tol=1e-9)
    v = vi.values[:, 0].reshape(side, side)
    lo_i, hi_i = SOLVE_RADIUS - WINDOW_RADIUS, SOLVE_RADIUS + WINDOW_RADIUS + 1
    window = np.ascontiguousarray(v[lo_i:hi_i, lo_i:hi_i])
    pref = _fit_prefactor(v, table)
    walls = _wall_factors(p_success, gamma, float(window[WINDOW_RADIUS, WINDOW_RADIUS]), solve)
    for arr in (table, window, walls, pref):
        arr.setflags(write=False)
    excess = _axis_excess(table, window, pref)
    return FarField(
        p_success=p_success,
        gamma=gamma,
        ratio_table=table,
        window=window,
        prefactor=pref,
        axis_excess=excess,
        wall_factor=walls,
        build_seconds=time.perf_counter() - t_start,
    )


def _ratio_table(p: float, q: float, gamma: float) -> np.ndarray:
    """``f(r)`` of ``phi(a, b) = a f(b / a)``: the support function of ``{H(k) <= 1}``."""
    psi = np.linspace(0.0, 2.0 * np.pi, N_DIRECTIONS, endpoint=False)
    dirs = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    # H(0) = gamma < 1 and H grows without bound along every direction: bisect H = 1
    lo = np.zeros(N_DIRECTIONS)
    hi = np.ones(N_DIRECTIONS)
    while np.any(_hamiltonian(hi[:, None] * dirs, p, q, gamma) <= 1.0):
        hi *= 2.0
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        inside = _hamiltonian(mid[:, None] * dirs, p, q, gamma) <= 1.0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    boundary = lo[:, None] * dirs  # (N_DIRECTIONS, 2) points of H(k) = 1
    table = np.empty(N_RATIO)
    _support(
        np.ascontiguousarray(boundary[:, 0]),
        np.ascontiguousarray(boundary[:, 1]),
        np.linspace(0.0, 1.0, N_RATIO),
        table,
    )
    return table


@numba.njit(cache=True)
def _support(kx, ky, r, out):
    """``out[i] = max_j (kx[j] + r[i] ky[j])``: the support function at ``(1, r[i])``."""
    for i in range(r.shape[0]):
        best = -np.inf
        for j in range(kx.shape[0]):
            best = max(best, kx[j] + r[i] * ky[j])
        out[i] = best


def _wall_factors(p_success: float, gamma: float, v_open: float, solve: Solver) -> np.ndarray:
    """``V*(g) / V_open(g)`` for subgoals near walls (see :attr:`FarField.wall_factor`)."""
    from bnirl.gridworld.planners.rewards import subgoal_rewards

    walls = np.ones((WALL_RADIUS + 1, WALL_RADIUS + 1))  # index WALL_RADIUS = "far from walls"
    for a in range(WALL_RADIUS + 1):
        for b in range(a, WALL_RADIUS + 1):
            if a == b == WALL_RADIUS:
                continue  # the open grid: exactly the window
            ax = a if a < WALL_RADIUS else WALL_MARGIN
            by = b if b < WALL_RADIUS else WALL_MARGIN
            box = GridWorld(ax + 1 + WALL_MARGIN, by + 1 + WALL_MARGIN, p_success=p_success, gamma=gamma)
            g = int(box.state(ax, by))
            vb = solve(box.next_state, box.outcome_prob, gamma, subgoal_rewards([g], box.n_states), tol=1e-9)
            walls[a, b] = walls[b, a] = float(vb.values[g, 0]) / v_open
    return walls


def _axis_excess(table: np.ndarray, window: np.ndarray, pref: np.ndarray) -> float:
    """Largest ``estimate(a, b) / estimate(a, 0)`` for ``a`` up to 10^5, plus a 2 % margin."""
    a = np.unique(np.concatenate([np.arange(0, 200), np.geomspace(200, 1e5, 400).astype(np.int64)]))
    worst = 1.0
    den = np.empty(a.size)
    _estimate_many(a, np.zeros_like(a), table, window, pref, den)
    ok = den > 1e-250  # far beyond that both underflow
    num = np.empty(a.size)
    for t in np.linspace(0.0, 1.0, 4 * N_FIT + 1):
        b = np.floor(t * a).astype(np.int64)
        _estimate_many(a, b, table, window, pref, num)
        worst = max(worst, float(np.max(num[ok] / den[ok])))
    return worst * 1.02


def _fit_prefactor(v: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Least-squares ``ln(V exp(phi)) = A + B sqrt(a)`` along rays of the solved open grid."""
    from scipy.ndimage import map_coordinates

    c = (v.shape[0] - 1) // 2
    radii = np.arange(FIT_RADII[0], FIT_RADII[1] + 1, dtype=np.float64)
    design = np.stack([np.ones_like(radii), np.sqrt(radii)], axis=1)
    ys_all, xs_all = np.mgrid[0 : v.shape[0], 0 : v.shape[1]]
    phi = np.empty(v.size)
    _phi_many((xs_all - c).ravel().astype(np.int64), (ys_all - c).ravel().astype(np.int64), table, phi)
    log_pref = np.log(v) + phi.reshape(v.shape)
    out = np.empty((2, N_FIT))
    for j, t in enumerate(np.linspace(0.0, 1.0, N_FIT)):
        vals = map_coordinates(log_pref, [c + t * radii, c + radii], order=1)
        coef = np.linalg.lstsq(design, vals, rcond=None)[0]
        if coef[1] > 0.0:
            # off the axis the prefactor only decays (B < 0 on the diagonal); a positive fitted
            # slope (a few 1e-4 near b/a ~ 0.8) would let off-axis estimates overtake the axis
            # ones far away, so fit a constant there instead
            coef = np.array([vals.mean(), 0.0])
        out[:, j] = coef
    return out
