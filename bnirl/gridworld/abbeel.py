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
error of ``sum_j mu_j``). The same propagation serves every planner.

Projection method (Abbeel & Ng 2004, section 3.1): ``pi_0`` uniformly random,
``mu_bar_0 = mu(pi_0)``; iterate ``w_i = mu_E - mu_bar_{i-1}``, stop when
``||w_i|| <= eps``; ``pi_i`` greedy for ``R = w_i . phi``; project
``mu_bar_i = mu_bar_{i-1} + b (mu_i - mu_bar_{i-1})`` with
``b = (mu_i - mu_bar_{i-1}) . (mu_E - mu_bar_{i-1}) / ||mu_i - mu_bar_{i-1}||^2``
clipped to [0, 1], so that ``mu_bar`` stays a convex combination
``sum_i lambda_i mu_i`` (the weights are tracked).

Planners (``planner=``): ``"vi"`` exact value iteration, ``pi_i`` greedy
everywhere; ``"rtdp"`` the paper's RTDP (:mod:`bnirl.gridworld.planners.rtdp`)
from the demonstration's states, iteration ``i``'s simulations seeded by
``default_rng([seed, i])``; ``"rtdp-farfield"`` far-field RTDP
(:mod:`bnirl.gridworld.planners.rtdp_farfield`). With RTDP, ``pi_i`` is greedy
in the sample-set values and, off the sample set, in the planner's outside
values (0 for the paper's RTDP, the open-grid estimate for far-field); where
all nine successors are worth the same (under the paper's rule: all outside
the sample set) ``pi_i`` takes a uniformly random action.

Which policy is the answer. The method returns ``pi_1 .. pi_n`` and the
mixture weights ``lambda``; a user needs one policy. Abbeel & Ng offer two
readings: a person tests the policies and picks one, or the mixture (pick
``pi_i`` with probability ``lambda_i`` at the start, feature expectations
``mu_bar``). Without a person in the loop the one policy a user would take is
the component whose own feature expectations are closest to the expert's,
``argmin_i ||mu_E - mu_i||`` (``output_component``); its 0-1 loss is
``policy_loss`` (the paper's reading: the loss of one learned policy). The
mixture's *expected* loss ``sum_i lambda_i loss(pi_i)`` (``pi_0``, uniformly
random, counts 8/9) is reported as ``policy_loss_mixture``. With indicator
features the greedy policies of successive ``w_i`` jump between target states
and their individual losses oscillate (e.g. between 0.27 and 0.87 from one
iteration to the next on a 32 x 32 demonstration), so which component is
chosen matters. Defaults: ``max_iter = 20``, ``eps = 1e-3 ||mu_E||``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np

from bnirl.gridworld.demos import GridDemonstration
from bnirl.gridworld.mdp import STAY, GridWorld
from bnirl.gridworld.metrics import DEFAULT_TIE_TOL, policy_loss, policy_mismatches
from bnirl.gridworld.planners.farfield import far_field
from bnirl.gridworld.planners.rewards import linear_indicator_reward
from bnirl.gridworld.planners.rtdp import RTDPConfig, RTDPResult, rtdp
from bnirl.gridworld.planners.rtdp_farfield import FarFieldConfig, FarFieldResult, farfield_rtdp
from bnirl.gridworld.planners.sample_set import Targets, Workspace, make_targets, slip_model
from bnirl.gridworld.planners.targets import BRUTE_MAX, best_estimate, brute_best_estimate
from bnirl.gridworld.planners.value_iteration import DEFAULT_TOL, q_values, value_iteration

PLANNERS = ("vi", "rtdp", "rtdp-farfield")
DEFAULT_MAX_ITER = 20
DEFAULT_EPS_REL = 1e-3
DEFAULT_MASS_TOL = 1e-9
UNIFORM = -1
"""Policy entry meaning "uniformly random action"."""
UNKNOWN = -2
"""Policy entry meaning "greedy action not computed yet"."""
FARFIELD_CONFIG = FarFieldConfig(seed_radius=1)
"""Far-field RTDP for linear rewards (the subgoal box of BNIRL's candidates is not needed)."""


@dataclass(frozen=True)
class AbbeelOptions:
    """Options of the projection method."""

    planner: str = "vi"
    max_iter: int = DEFAULT_MAX_ITER
    eps_rel: float = DEFAULT_EPS_REL
    """Stop when ``||mu_E - mu_bar|| <= eps_rel * ||mu_E||``."""
    mass_tol: float = DEFAULT_MASS_TOL
    tie_tol: float = DEFAULT_TIE_TOL
    rtdp: RTDPConfig = field(default_factory=RTDPConfig)
    """The paper's RTDP; iteration ``i`` simulates with ``default_rng([rtdp.seed, i])``."""
    farfield: FarFieldConfig = FARFIELD_CONFIG

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        if self.max_iter < 1:
            raise ValueError(f"max_iter must be >= 1, got {self.max_iter}")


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
    """(iterations + 1,) 0-1 loss (fraction) of pi_0 (8/9) and of each greedy pi_i."""
    component_counts: np.ndarray
    """(iterations + 1,) 0-1 loss (count; pi_0 expected) of the same policies."""
    learned_q: np.ndarray
    """(iterations, N, A) Q of each component's reward at the observed states."""
    output_component: int
    """Index ``i`` (1..n) of the output policy: ``argmin_i ||mu_E - mu_i||``."""
    policy_loss: float
    """Planner fidelity: 0-1 loss (fraction) of the output policy, greedy in the planner's Q (the
    paper's loss, from exact Q* of ``output_weights``, is :mod:`bnirl.gridworld.evaluation`)."""
    policy_loss_count: int
    """The same as a count."""
    policy_loss_mixture: float
    """Expected planner-fidelity 0-1 loss (fraction) of the mixture, ``sum_i lambda_i loss_i``."""
    policy_loss_count_mixture: float
    """Expected 0-1 loss (count) of the mixture."""
    iterations: int
    margins: np.ndarray
    """(iterations,) ``||mu_E - mu_bar_{i-1}||`` per iteration (Abbeel's t_i)."""
    distances: np.ndarray
    """(iterations,) ``||mu_E - mu_i||``."""
    mu_expert: np.ndarray
    dropped_mass: float
    """Largest mass dropped by one propagation (see module docstring)."""
    planner_stats: np.ndarray
    """(iterations, 2) per component: sample-set size (VI: S), rounds (VI: 1)."""
    timing_s: dict[str, float]

    @property
    def output_weights(self) -> np.ndarray:
        """(m,) the output policy's reward weights ``w`` (its learned reward is ``w . phi``)."""
        return self.weights[self.output_component - 1]

    @property
    def output_subgoal(self) -> int:
        """The feature state the output reward peaks at (the nearest thing to a learned subgoal)."""
        return int(self.features[int(np.argmax(self.output_weights))])


class PropagationArrays(NamedTuple):
    """Full-size scratch arrays of the forward propagation (reset after every use)."""

    d: np.ndarray
    """(S,) state distribution at step t."""
    nd: np.ndarray
    """(S,) at step t + 1."""
    flag: np.ndarray
    """(S,) bool: state already listed for step t + 1."""
    feat_of: np.ndarray
    """(S,) int64 feature index of each state, -1 for none."""
    pol: np.ndarray
    """(S,) int8 lazily computed greedy action (``UNKNOWN`` until needed)."""
    vcache: np.ndarray
    """(S,) cached outside value, NaN when not computed."""


class GreedyValues(NamedTuple):
    """Values a lazily greedy policy reads: the sample set's and the outside rule's."""

    loc: np.ndarray
    """(S,) int32 sample-set slot of each state, -1 outside (empty: the policy is given)."""
    values: np.ndarray
    """(n,) sample-set values."""
    targets: Targets
    """Positive-reward states of the far-field rule (none: outside worth 0)."""
    table: np.ndarray
    window: np.ndarray
    prefactor: np.ndarray
    stay_put: bool = False
    """The paper RTDP's stay-put boundary: at a sample-set state an outside cell is worth that
    state's own value (a move there keeps the agent in place), and ties go to stay."""


class PropagationWorkspace:
    """Per-run scratch arrays for forward propagation (reset after every use)."""

    def __init__(self, n_states: int) -> None:
        self.arrays = PropagationArrays(
            d=np.zeros(n_states),
            nd=np.zeros(n_states),
            flag=np.zeros(n_states, dtype=np.bool_),
            feat_of=np.full(n_states, -1, dtype=np.int64),
            pol=np.full(n_states, UNKNOWN, dtype=np.int8),
            vcache=np.full(n_states, np.nan),
        )


@dataclass(frozen=True)
class _Problem:
    """What every iteration of the projection method shares."""

    world: GridWorld
    demo: GridDemonstration
    features: np.ndarray
    mu_expert: np.ndarray
    options: AbbeelOptions
    propagation: PropagationWorkspace
    rtdp_work: Workspace | None


class _Component(NamedTuple):
    """One greedy policy pi_i: Q at the observations, mu_i and planner statistics."""

    q: np.ndarray
    mu: np.ndarray
    dropped: float
    sample_states: int
    rounds: int
    plan_s: float
    propagate_s: float


def expert_feature_expectations(demo: GridDemonstration, features: np.ndarray, gamma: float) -> np.ndarray:
    """``mu_E = sum_t gamma^t phi(s_t)`` over the demonstration's states ``s_0 .. s_T``."""
    idx = np.searchsorted(features, demo.states)
    if np.any(features[np.minimum(idx, features.size - 1)] != demo.states):
        raise ValueError("every demonstration state must be a feature state")
    mu = np.zeros(features.size)
    np.add.at(mu, idx, gamma ** np.arange(demo.states.size))
    return mu


def learn_abbeel(
    world: GridWorld,
    demo: GridDemonstration,
    *,
    planner: str = "vi",
    max_iter: int = DEFAULT_MAX_ITER,
    options: AbbeelOptions | None = None,
) -> AbbeelResult:
    """Run the projection method on one demonstration (module docstring).

    ``planner`` and ``max_iter`` are shortcuts for ``options`` (which wins if given).
    """
    opts = options if options is not None else AbbeelOptions(planner=planner, max_iter=max_iter)
    if demo.n_observations < 1:
        raise ValueError("the demonstration has no state-action pairs")
    t_start = time.perf_counter()
    prob = _problem(world, demo, opts)
    t0 = time.perf_counter()
    uniform = np.full(world.n_states, UNIFORM, dtype=np.int8)
    mu_bar, worst_drop = _propagate_policy(prob, uniform, _given_policy())
    t_prop = time.perf_counter() - t0
    eps = opts.eps_rel * float(np.linalg.norm(prob.mu_expert))
    lam = [1.0]
    weights: list[np.ndarray] = []
    comps: list[_Component] = []
    margins: list[float] = []
    for i in range(opts.max_iter):
        w = prob.mu_expert - mu_bar
        if float(np.linalg.norm(w)) <= eps:
            break
        margins.append(float(np.linalg.norm(w)))
        comp = _component(prob, w, i)
        weights.append(w)
        comps.append(comp)
        worst_drop = max(worst_drop, comp.dropped)
        mu_bar, b = _project(mu_bar, comp.mu, w)
        lam = [x * (1.0 - b) for x in lam] + [b]
    if not weights:
        raise RuntimeError("the uniform policy already matches the demonstration's features")
    timing = {
        "planning": sum(c.plan_s for c in comps),
        "propagation": t_prop + sum(c.propagate_s for c in comps),
        "total": time.perf_counter() - t_start,
    }
    return _result(prob, np.array(weights), comps, np.array(lam), np.array(margins), worst_drop, timing)


def _problem(world: GridWorld, demo: GridDemonstration, opts: AbbeelOptions) -> _Problem:
    feats = np.unique(demo.states)
    return _Problem(
        world=world,
        demo=demo,
        features=feats,
        mu_expert=expert_feature_expectations(demo, feats, world.gamma),
        options=opts,
        propagation=PropagationWorkspace(world.n_states),
        rtdp_work=Workspace(world.n_states) if opts.planner != "vi" else None,
    )


def _project(mu_bar: np.ndarray, mu_i: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float]:
    """Abbeel & Ng's projection step: the new ``mu_bar`` and the step ``b`` in [0, 1]."""
    step = mu_i - mu_bar
    denom = float(step @ step)
    b = min(1.0, max(0.0, float(step @ w) / denom)) if denom > 0.0 else 0.0
    return mu_bar + b * step, b


def _component(prob: _Problem, w: np.ndarray, iteration: int) -> _Component:
    """Plan the greedy policy of ``R = w . phi`` and propagate it: one mixture component."""
    world, demo, opts = prob.world, prob.demo, prob.options
    obs = demo.observed_states
    t0 = time.perf_counter()
    if opts.planner == "vi":
        q_obs, policy = _plan_vi(world, prob.features, w, obs)
        t1 = time.perf_counter()
        mu, dropped = _propagate_policy(prob, policy, _given_policy())
        return _Component(q_obs, mu, dropped, world.n_states, 1, t1 - t0, time.perf_counter() - t1)
    res = _plan_rtdp(prob, w, iteration)
    t1 = time.perf_counter()
    stay_put = opts.planner == "rtdp" and opts.rtdp.boundary == "stay-put"
    mu, dropped = _propagate_policy(prob, prob.propagation.arrays.pol, _greedy_values(world, res, stay_put))
    return _Component(res.q, mu, dropped, int(res.states.size), res.rounds, t1 - t0, time.perf_counter() - t1)


def _plan_vi(world: GridWorld, feats: np.ndarray, w: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact VI for ``R = w . phi``: Q at the observations and the greedy policy everywhere."""
    rewards = linear_indicator_reward(feats, w, world.n_states)
    vi = value_iteration(world.next_state, world.outcome_prob, world.gamma, rewards, tol=DEFAULT_TOL)
    if not vi.converged:
        raise RuntimeError("value iteration did not converge in Abbeel's inner loop")
    q = q_values(world.next_state, world.outcome_prob, world.gamma, rewards, vi.values, obs)[0]
    v = vi.values[:, 0]
    # slip noise: argmax_a Q(s, a) = argmax_a V(intended successor of a)
    policy = np.argmax(v[world.next_state], axis=1).astype(np.int8)
    return q, policy


def _plan_rtdp(prob: _Problem, w: np.ndarray, iteration: int) -> RTDPResult:
    """RTDP (the paper's or far-field) for ``R = w . phi`` from the demonstration's states."""
    world, demo, opts = prob.world, prob.demo, prob.options
    args = (
        world.next_state,
        world.outcome_prob,
        world.gamma,
        world.width,
        prob.features,
        w,
        demo.states,
        demo.observed_states,
    )
    if opts.planner == "rtdp":
        res: RTDPResult = rtdp(
            *args, config=opts.rtdp, workspace=prob.rtdp_work, rng=np.random.default_rng([opts.rtdp.seed, iteration])
        )
    else:
        res = farfield_rtdp(*args, config=opts.farfield, workspace=prob.rtdp_work)
    if not res.converged:
        raise RuntimeError("RTDP did not converge in Abbeel's inner loop")
    return res


def _given_policy() -> GreedyValues:
    """No lazy values: the policy array is given at every state."""
    return GreedyValues(
        np.empty(0, dtype=np.int32), np.empty(0), _no_targets(), np.zeros(1), np.zeros((1, 1)), np.zeros((2, 2))
    )


def _no_targets() -> Targets:
    return make_targets(np.empty(0, dtype=np.int64), np.empty(0), 0.0, 1, 1)


def _greedy_values(world: GridWorld, res: RTDPResult, stay_put: bool = False) -> GreedyValues:
    """The values RTDP's greedy policy reads, with its outside rule (the paper's: ``stay_put``
    or 0 outside)."""
    loc = np.full(world.n_states, -1, dtype=np.int32)
    loc[res.states] = np.arange(res.states.size, dtype=np.int32)
    if not isinstance(res, FarFieldResult):
        empty = _given_policy()
        return empty._replace(loc=loc, values=res.values, stay_put=stay_put)
    ff = far_field(world.p_success, world.gamma)
    pos = res.outside_states
    posw = res.outside_weights
    assert pos is not None and posw is not None  # the far-field RTDP always records its outside rule
    w_max = float(posw.max()) * ff.axis_excess if posw.size else 0.0
    targets = make_targets(pos, posw, w_max, world.width, world.height)
    return GreedyValues(loc, res.values, targets, ff.ratio_table, ff.window, ff.prefactor)


def feature_expectations(
    world: GridWorld,
    start: int,
    horizon: int,
    features: np.ndarray,
    policy: np.ndarray,
    *,
    greedy: GreedyValues | None = None,
    mass_tol: float = DEFAULT_MASS_TOL,
    workspace: PropagationWorkspace | None = None,
) -> tuple[np.ndarray, float]:
    """``mu(pi)`` over ``horizon`` states from ``start``, and the mass dropped on the way.

    ``policy[s]`` is an action, ``UNIFORM``, or ``UNKNOWN`` (greedy in
    ``greedy``'s values, computed when first needed and reset afterwards).
    """
    if greedy is None:
        greedy = _given_policy()
    model = slip_model(world.next_state, world.outcome_prob, world.gamma, world.width)
    arrays = (workspace if workspace is not None else PropagationWorkspace(world.n_states)).arrays
    feats = np.asarray(features, dtype=np.int64)
    arrays.feat_of[feats] = np.arange(feats.size)
    try:
        mu, dropped = _propagate(model, int(start), int(horizon), feats.size, policy, mass_tol, greedy, arrays)
    finally:
        arrays.feat_of[feats] = -1
    return mu, float(dropped)


def _propagate_policy(prob: _Problem, policy: np.ndarray, greedy: GreedyValues) -> tuple[np.ndarray, float]:
    """:func:`feature_expectations` of a policy over the demonstration's start and horizon."""
    return feature_expectations(
        prob.world,
        int(prob.demo.states[0]),
        int(prob.demo.states.size),
        prob.features,
        policy,
        greedy=greedy,
        mass_tol=prob.options.mass_tol,
        workspace=prob.propagation,
    )


def _result(
    prob: _Problem,
    weights: np.ndarray,
    comps: list[_Component],
    mixture: np.ndarray,
    margins: np.ndarray,
    dropped: float,
    timing: dict[str, float],
) -> AbbeelResult:
    demo, tie_tol = prob.demo, prob.options.tie_tol
    n_obs = demo.n_observations
    k_count = prob.world.outcome_prob.shape[0]
    losses = [1.0 - 1.0 / k_count] + [policy_loss(c.q, demo.actions, tie_tol) for c in comps]
    counts = [n_obs * (1.0 - 1.0 / k_count)] + [float(policy_mismatches(c.q, demo.actions, tie_tol)) for c in comps]
    distances = np.array([float(np.linalg.norm(prob.mu_expert - c.mu)) for c in comps])
    out = int(np.argmin(distances)) + 1
    comp_losses = np.array(losses)
    comp_counts = np.array(counts)
    return AbbeelResult(
        features=prob.features,
        weights=weights,
        mixture=mixture,
        component_losses=comp_losses,
        component_counts=comp_counts,
        learned_q=np.array([c.q for c in comps]),
        output_component=out,
        policy_loss=float(comp_losses[out]),
        policy_loss_count=int(comp_counts[out]),
        policy_loss_mixture=float(mixture @ comp_losses),
        policy_loss_count_mixture=float(mixture @ comp_counts),
        iterations=len(comps),
        margins=margins,
        distances=distances,
        mu_expert=prob.mu_expert,
        dropped_mass=dropped,
        planner_stats=np.array([(c.sample_states, c.rounds) for c in comps], dtype=np.int64),
        timing_s=timing,
    )


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _outside_estimate(t, greedy, width):
    """The planner's outside value of ``t``: the best far-field estimate, 0 without targets."""
    tg = greedy.targets
    if tg.pos.shape[0] == 0:
        return 0.0
    if tg.pos.shape[0] <= BRUTE_MAX:
        return brute_best_estimate(t, tg.pos, tg.posw, width, greedy.table, greedy.window, greedy.prefactor)[0]
    return best_estimate(
        t,
        tg.pos,
        tg.posw,
        tg.w_max,
        width,
        tg.ptr,
        tg.order,
        tg.n_bx,
        tg.n_by,
        greedy.table,
        greedy.window,
        greedy.prefactor,
    )[0]


@numba.njit(cache=True)
def _value_at(t, greedy, arrays, touched, n_touched, width):
    """RTDP value of ``t``: its sample-set value, else the outside value (cached); new count."""
    j = greedy.loc[t]
    if j >= 0:
        return greedy.values[j], n_touched
    v = arrays.vcache[t]
    if np.isnan(v):
        v = _outside_estimate(t, greedy, width)
        arrays.vcache[t] = v
        touched[n_touched] = t
        n_touched += 1
    return v, n_touched


@numba.njit(cache=True)
def _grow_i(arr, need):
    cap = arr.shape[0]
    while cap < need:
        cap *= 2
    if cap == arr.shape[0]:
        return arr
    out = np.empty(cap, dtype=arr.dtype)
    out[: arr.shape[0]] = arr
    return out


@numba.njit(cache=True)
def _stay_put_greedy(s, here, nxt, greedy):
    """Greedy action at sample-set slot ``here`` (state ``s``) on the stay-put sample set: an
    outside cell is worth ``s``'s own value; ties to stay, then the lowest index."""
    v_here = greedy.values[here]
    best_a = STAY
    best_v = v_here
    for k in range(nxt.shape[1]):
        j = greedy.loc[nxt[s, k]]
        v = greedy.values[j] if j >= 0 else v_here
        if v > best_v:
            best_v = v
            best_a = k
    return best_a


@numba.njit(cache=True)
def _lazy_greedy(s, model, greedy, arrays, touched, n_touched):
    """Greedy action at ``s`` in the RTDP values (``UNIFORM`` if all successors tie); count.

    Stay-put (paper RTDP): at a sample-set state :func:`_stay_put_greedy`; off the set the
    planner has no values and the zero rule below applies.
    """
    nxt = model.next_state
    if greedy.stay_put and greedy.loc[s] >= 0:
        return _stay_put_greedy(s, greedy.loc[s], nxt, greedy), n_touched
    best_v = -np.inf
    low_v = np.inf
    best_a = 0
    for k in range(nxt.shape[1]):
        v, n_touched = _value_at(nxt[s, k], greedy, arrays, touched, n_touched, model.width)
        low_v = min(low_v, v)
        if v > best_v:
            best_v = v
            best_a = k
    return (UNIFORM if best_v == low_v else best_a), n_touched


@numba.njit(cache=True)
def _propagate(model, start, horizon, n_feat, policy, mass_tol, greedy, arrays):
    """Propagate the state distribution over ``horizon`` states; returns ``(mu, dropped)``.

    Written as one loop over time steps on purpose (~70 lines): the active-state
    lists, the lazily computed policy and the reset of every scratch array
    share its locals.
    """
    nxt = model.next_state
    k_count = nxt.shape[1]
    d, nd = arrays.d, arrays.nd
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
    for t in range(horizon):
        g_t = model.gamma**t
        big = 0.0
        for r in range(n_act):
            s = active[r]
            f = arrays.feat_of[s]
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
            if a == UNKNOWN:
                touched = _grow_i(touched, n_touched + k_count)
                a, n_touched = _lazy_greedy(s, model, greedy, arrays, touched, n_touched)
                policy[s] = a
                pol_set = _grow_i(pol_set, n_pol + 1)
                pol_set[n_pol] = s
                n_pol += 1
            nxt_active = _grow_i(nxt_active, n_next + k_count)
            for k in range(k_count):
                prob = 1.0 / k_count if a == UNIFORM else (model.p if k == a else model.q)
                u = nxt[s, k]
                if not arrays.flag[u]:
                    arrays.flag[u] = True
                    nxt_active[n_next] = u
                    n_next += 1
                nd[u] += m * prob
        for r in range(n_next):
            arrays.flag[nxt_active[r]] = False
        active, nxt_active = nxt_active, active
        d, nd = nd, d
        n_act = n_next
    for r in range(n_act):
        d[active[r]] = 0.0
        nd[active[r]] = 0.0
    for r in range(n_touched):
        arrays.vcache[touched[r]] = np.nan
    for r in range(n_pol):
        policy[pol_set[r]] = UNKNOWN
    return mu, dropped
