"""Abbeel & Ng (2004) apprenticeship learning via IRL, projection method: the paper's baseline.

Reward ``R(s) = w . phi(s)`` over indicator features of the candidate states
(the unique states the demonstration visits), ``phi_j(s) = [s == g_j]``. Why
these features: they span exactly the rewards BNIRL chooses from -- every
BNIRL subgoal reward (eq. 4) is one of them -- so both learners get the same
candidate set and the same information, and Abbeel can in addition combine
them linearly; macro-cell features (the original paper's) could not even
express a single-cell subgoal and would handicap the baseline.

Feature expectations ``mu(pi) = E[sum_{t=0}^{T} gamma^t phi(s_t) | s_0, pi]`` over
the demonstration's horizon (``T`` = its number of steps, ``s_0`` its start);
the expert's ``mu_E`` is the discounted feature count of the demonstration
itself. ``mu(pi)`` is computed by propagating the state distribution forward
(exactly, except that at each step states holding less than ``mass_tol`` times
the largest state mass are dropped; the dropped mass is reported and bounds the
error of ``sum_j mu_j``). The same propagation serves both planners.

Projection method (Abbeel & Ng 2004, section 3.1): ``pi_0`` uniformly random,
``mu_bar_0 = mu(pi_0)``; iterate ``w_i = mu_E - mu_bar_{i-1}``, stop when
``||w_i|| <= eps``; ``pi_i`` greedy for ``R = w_i . phi`` (exact value iteration,
or RTDP from the demonstration's states with the policy outside the sample set
greedy in the outside values of :mod:`bnirl.gridworld.planners.rtdp`); project
``mu_bar_i = mu_bar_{i-1} + b (mu_i - mu_bar_{i-1})`` with
``b = (mu_i - mu_bar_{i-1}) . (mu_E - mu_bar_{i-1}) / ||mu_i - mu_bar_{i-1}||^2``
clipped to [0, 1], so that ``mu_bar`` stays a convex combination
``sum_i lambda_i mu_i`` (the weights are tracked).

The method's output is that mixture: pick ``pi_i`` with probability
``lambda_i`` at the start, and its feature expectations are ``mu_bar``, the
closest to ``mu_E`` it found (Abbeel & Ng 2004, section 3). Its 0-1 policy
loss is the mixture's expected loss ``sum_i lambda_i loss(pi_i)``, each
``pi_i`` greedy in its learned reward ``w_i . phi`` (``pi_0``, uniformly random,
has expected loss 8/9). A single component is not a stable answer: with
indicator features the greedy policies of successive ``w_i`` jump between
target states and their individual losses oscillate (e.g. between 0.27 and
0.87 from one iteration to the next on a 32 x 32 demonstration); the loss of
the component closest to ``mu_E`` is reported as well (``loss_closest``).
Defaults: ``max_iter = 20``, ``eps = 1e-3 ||mu_E||``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba
import numpy as np

from bnirl.gridworld.demos import Demonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import DEFAULT_TIE_TOL, policy_loss
from bnirl.gridworld.planners.farfield import far_field
from bnirl.gridworld.planners.rewards import linear_indicator_reward
from bnirl.gridworld.planners.rtdp import DEFAULT_RTDP_TOL, RTDPResult, Workspace, rtdp
from bnirl.gridworld.planners.targets import BRUTE_MAX, best_estimate, brute_best_estimate, build_index
from bnirl.gridworld.planners.value_iteration import DEFAULT_TOL, q_values, value_iteration

DEFAULT_MAX_ITER = 20
DEFAULT_EPS_REL = 1e-3
DEFAULT_MASS_TOL = 1e-9
UNIFORM = -1
"""Policy entry meaning "uniformly random action"."""
UNKNOWN = -2
"""Policy entry meaning "greedy action not computed yet"."""


@dataclass(frozen=True)
class AbbeelResult:
    """Learned rewards, mixture, each component's Q at the observations, and the trace."""

    features: np.ndarray
    """(m,) feature states (the candidates)."""
    weights: np.ndarray
    """(iterations, m) reward weights ``w_i`` of the mixture's components 1..n."""
    mixture: np.ndarray
    """(iterations + 1,) mixture weights lambda of pi_0 (uniform) and pi_1..pi_n."""
    component_losses: np.ndarray
    """(iterations + 1,) 0-1 loss of pi_0 (8/9) and of each greedy pi_i."""
    learned_q: np.ndarray
    """(iterations, N, A) Q of each component's reward at the observed states."""
    policy_loss: float
    """Expected 0-1 loss of the mixture, ``sum_i lambda_i loss_i``."""
    loss_closest: float
    """Loss of the single component whose mu_i is closest to mu_E."""
    iterations: int
    margins: np.ndarray
    """(iterations,) ``||mu_E - mu_bar_{i-1}||`` per iteration (Abbeel's t_i)."""
    distances: np.ndarray
    """(iterations,) ``||mu_E - mu_i||``."""
    mu_expert: np.ndarray
    dropped_mass: float
    """Largest mass dropped by one propagation (see module docstring)."""
    timing_s: dict[str, float]


class PropagationWorkspace:
    """Full-size scratch arrays for forward propagation (reset after every use)."""

    def __init__(self, n_states: int) -> None:
        self.d = np.zeros(n_states)
        self.nd = np.zeros(n_states)
        self.flag = np.zeros(n_states, dtype=np.bool_)
        self.feat_of = np.full(n_states, -1, dtype=np.int64)
        self.pol = np.full(n_states, UNKNOWN, dtype=np.int8)
        self.vcache = np.full(n_states, np.nan)


def expert_feature_expectations(demo: Demonstration, features: np.ndarray,
                                gamma: float) -> np.ndarray:
    """``mu_E = sum_t gamma^t phi(s_t)`` over the demonstration's states ``s_0 .. s_T``."""
    idx = np.searchsorted(features, demo.states)
    if np.any(features[np.minimum(idx, features.size - 1)] != demo.states):
        raise ValueError("every demonstration state must be a feature state")
    mu = np.zeros(features.size)
    np.add.at(mu, idx, gamma ** np.arange(demo.states.size))
    return mu


def learn_abbeel(
    world: GridWorld,
    demo: Demonstration,
    *,
    planner: str = "vi",
    max_iter: int = DEFAULT_MAX_ITER,
    eps_rel: float = DEFAULT_EPS_REL,
    mass_tol: float = DEFAULT_MASS_TOL,
    tie_tol: float = DEFAULT_TIE_TOL,
) -> AbbeelResult:
    """Run the projection method on one demonstration (module docstring)."""
    if planner not in ("vi", "rtdp"):
        raise ValueError(f"planner must be 'vi' or 'rtdp', got {planner!r}")
    if max_iter < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter}")
    if demo.n_observations < 1:
        raise ValueError("the demonstration has no state-action pairs")
    t_start = time.perf_counter()
    feats = np.unique(demo.states)
    gamma = world.gamma
    mu_e = expert_feature_expectations(demo, feats, gamma)
    eps = eps_rel * float(np.linalg.norm(mu_e))
    horizon = demo.states.size
    start = int(demo.states[0])
    obs = demo.observed_states
    pw = PropagationWorkspace(world.n_states)
    rw = Workspace(world.n_states) if planner == "rtdp" else None
    t_plan = 0.0
    t_prop = 0.0

    t0 = time.perf_counter()
    uniform = np.full(world.n_states, UNIFORM, dtype=np.int8)
    mu_bar, dropped = _feature_expectations(world, start, horizon, feats, uniform, pw)
    t_prop += time.perf_counter() - t0
    worst_drop = dropped
    margins: list[float] = []
    distances: list[float] = []
    weights: list[np.ndarray] = []
    qs: list[np.ndarray] = []
    losses: list[float] = [1.0 - 1.0 / world.outcome_prob.shape[0]]
    lam = [1.0]
    for _ in range(max_iter):
        w = mu_e - mu_bar
        margin = float(np.linalg.norm(w))
        if margin <= eps:
            break
        margins.append(margin)
        t0 = time.perf_counter()
        if planner == "vi":
            q_obs, policy = _plan_vi(world, feats, w, obs)
            t_plan += time.perf_counter() - t0
            t0 = time.perf_counter()
            mu_i, dropped = _feature_expectations(world, start, horizon, feats, policy, pw)
        else:
            assert rw is not None
            res = rtdp(world.next_state, world.outcome_prob, gamma, world.width, feats, w,
                       demo.states, obs, tol=DEFAULT_RTDP_TOL, workspace=rw)
            if not res.converged:
                raise RuntimeError("RTDP did not converge in Abbeel's inner loop")
            q_obs = res.q
            t_plan += time.perf_counter() - t0
            t0 = time.perf_counter()
            mu_i, dropped = _feature_expectations_rtdp(world, start, horizon, feats, w, res, pw)
        t_prop += time.perf_counter() - t0
        worst_drop = max(worst_drop, dropped)
        weights.append(w)
        qs.append(q_obs)
        losses.append(policy_loss(q_obs, demo.actions, tie_tol))
        distances.append(float(np.linalg.norm(mu_e - mu_i)))
        step = mu_i - mu_bar
        denom = float(step @ step)
        b = min(1.0, max(0.0, float(step @ w) / denom)) if denom > 0.0 else 0.0
        mu_bar = mu_bar + b * step
        lam = [x * (1.0 - b) for x in lam] + [b]
    if not weights:
        raise RuntimeError("the uniform policy already matches the demonstration's features")
    mixture = np.array(lam)
    comp = np.array(losses)
    best = int(np.argmin(distances))
    return AbbeelResult(
        features=feats,
        weights=np.array(weights),
        mixture=mixture,
        component_losses=comp,
        learned_q=np.array(qs),
        policy_loss=float(mixture @ comp),
        loss_closest=float(comp[best + 1]),
        iterations=len(weights),
        margins=np.array(margins),
        distances=np.array(distances),
        mu_expert=mu_e,
        dropped_mass=worst_drop,
        timing_s={"planning": t_plan, "propagation": t_prop,
                  "total": time.perf_counter() - t_start},
    )


def _plan_vi(world: GridWorld, feats: np.ndarray, w: np.ndarray, obs: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Exact VI for ``R = w . phi``: Q at the observations and the greedy policy everywhere."""
    rewards = linear_indicator_reward(feats, w, world.n_states)
    vi = value_iteration(world.next_state, world.outcome_prob, world.gamma, rewards,
                         tol=DEFAULT_TOL)
    if not vi.converged:
        raise RuntimeError("value iteration did not converge in Abbeel's inner loop")
    q = q_values(world.next_state, world.outcome_prob, world.gamma, rewards, vi.values, obs)[0]
    v = vi.values[:, 0]
    # slip noise: argmax_a Q(s, a) = argmax_a V(intended successor of a)
    policy = np.argmax(v[world.next_state], axis=1).astype(np.int8)
    return q, policy


def _feature_expectations(world: GridWorld, start: int, horizon: int, feats: np.ndarray,
                          policy: np.ndarray, pw: PropagationWorkspace) -> tuple[np.ndarray, float]:
    """``mu(pi)`` for a policy given at every state (``UNIFORM`` allowed)."""
    empty_i = np.empty(0, dtype=np.int64)
    empty_f = np.empty(0)
    ff = far_field(world.p_success, world.gamma)
    tg = (empty_i, empty_f, 0.0, *build_index(empty_i, world.width, world.height))
    return _run_propagation(world, start, horizon, feats, policy, pw, np.full(0, -1, np.int32),
                            empty_f, tg, ff)


def _feature_expectations_rtdp(world: GridWorld, start: int, horizon: int, feats: np.ndarray,
                               w: np.ndarray, res: RTDPResult,
                               pw: PropagationWorkspace) -> tuple[np.ndarray, float]:
    """``mu(pi)`` for the greedy policy of RTDP values (outside values off the sample set)."""
    ff = far_field(world.p_success, world.gamma)
    pos = res.outside_states  # the outside rule RTDP ended with
    posw = res.outside_weights
    tg = (pos, posw, float(posw.max()) * ff.axis_excess if posw.size else 0.0,
          *build_index(pos, world.width, world.height))
    loc = np.full(world.n_states, -1, dtype=np.int32)
    loc[res.states] = np.arange(res.states.size, dtype=np.int32)
    return _run_propagation(world, start, horizon, feats, pw.pol, pw, loc, res.values, tg, ff)


def _run_propagation(world, start, horizon, feats, policy, pw, loc, val, tg, ff):
    pw.feat_of[feats] = np.arange(feats.size)
    try:
        mu, dropped = _propagate(
            world.next_state, world.p_success, world.p_slip, world.gamma, world.width,
            start, horizon, pw.feat_of, feats.size, policy, DEFAULT_MASS_TOL,
            loc, val, pw.vcache, tg, ff.ratio_table, ff.window, ff.prefactor, pw.d, pw.nd,
            pw.flag,
        )
    finally:
        pw.feat_of[feats] = -1
    return mu, float(dropped)


@numba.njit(cache=True)
def _value_at(t, loc, val, vcache, touched, n_touched, tg, table, window, pref, width):
    """RTDP value of ``t``: on the sample set its value, elsewhere the outside estimate (cached)."""
    if loc.shape[0] > 0 and loc[t] >= 0:
        return val[loc[t]], n_touched
    v = vcache[t]
    if np.isnan(v):
        v = _estimate(t, tg, table, window, pref, width)
        vcache[t] = v
        touched[n_touched] = t
        n_touched += 1
    return v, n_touched


@numba.njit(cache=True)
def _estimate(t, tg, table, window, pref, width):
    """RTDP's outside value (``outside="estimate"``): best estimate over the positive weights."""
    pos, posw, w_max, ptr, order, n_bx, n_by = tg
    if pos.shape[0] == 0:
        return 0.0
    if pos.shape[0] <= BRUTE_MAX:
        return brute_best_estimate(t, pos, posw, width, table, window, pref)[0]
    return best_estimate(t, pos, posw, w_max, width, ptr, order, n_bx, n_by, table, window,
                         pref)[0]


@numba.njit(cache=True)
def _propagate(nxt, p, q, gamma, width, start, horizon, feat_of, n_feat, policy, mass_tol,
               loc, val, vcache, tg, table, window, pref, d, nd, flag):
    """Propagate the state distribution over ``horizon`` states; returns ``(mu, dropped)``."""
    k_count = nxt.shape[1]
    mu = np.zeros(n_feat)
    active = np.empty(64, dtype=np.int64)
    nxt_active = np.empty(64, dtype=np.int64)
    touched = np.empty(64, dtype=np.int64)  # vcache entries to reset
    pol_set = np.empty(64, dtype=np.int64)  # lazily computed policy entries to reset
    n_touched = 0
    n_pol = 0
    active[0] = start
    n_act = 1
    d[start] = 1.0
    dropped = 0.0
    lazy = loc.shape[0] > 0
    for t in range(horizon):
        g_t = gamma ** t
        big = 0.0
        for r in range(n_act):
            s = active[r]
            f = feat_of[s]
            if f >= 0:
                mu[f] += g_t * d[s]
            big = max(big, d[s])
        if t == horizon - 1:
            break
        cut = mass_tol * big
        n_next = 0
        for r in range(n_act):
            s = active[r]
            m = d[s]
            d[s] = 0.0
            if m < cut:
                dropped += m
                continue
            a = policy[s]
            if a == -2:
                # greedy in the RTDP values: argmax_a V(intended successor) (slip noise)
                if touched.shape[0] < n_touched + k_count:
                    touched = _grow_i(touched, n_touched + k_count)
                best_v = -np.inf
                best_a = 0
                for k in range(k_count):
                    v, n_touched = _value_at(nxt[s, k], loc, val, vcache, touched, n_touched, tg,
                                             table, window, pref, width)
                    if v > best_v:
                        best_v = v
                        best_a = k
                a = best_a
                policy[s] = a
                if pol_set.shape[0] <= n_pol:
                    pol_set = _grow_i(pol_set, n_pol + 1)
                pol_set[n_pol] = s
                n_pol += 1
            if nxt_active.shape[0] < n_next + k_count:
                nxt_active = _grow_i(nxt_active, n_next + k_count)
            for k in range(k_count):
                if a == -1:
                    prob = 1.0 / k_count
                else:
                    prob = p if k == a else q
                u = nxt[s, k]
                if not flag[u]:
                    flag[u] = True
                    nxt_active[n_next] = u
                    n_next += 1
                nd[u] += m * prob
        for r in range(n_next):
            flag[nxt_active[r]] = False
        active, nxt_active = nxt_active, active
        d, nd = nd, d
        n_act = n_next
    for r in range(n_act):
        d[active[r]] = 0.0
        nd[active[r]] = 0.0
    for r in range(n_touched):
        vcache[touched[r]] = np.nan
    if lazy:
        for r in range(n_pol):
            policy[pol_set[r]] = -2
    return mu, dropped


@numba.njit(cache=True)
def _grow_i(arr, need):
    cap = arr.shape[0]
    while cap < need:
        cap *= 2
    out = np.empty(cap, dtype=arr.dtype)
    out[: arr.shape[0]] = arr
    return out
