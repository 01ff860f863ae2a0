"""BNIRL on a Grid World demonstration: candidates, eq.-8 likelihood, sampler, learned policy.

1. Candidates ``G`` = the unique states the demonstration visits, its final
   state included (the subgoals must be observed states, eq. 5).
2. For every candidate ``g``, ``Q*(s_i, a; R_g)`` at every observed state under
   the eq.-4 reward ``R_g`` (``c`` at ``g``), by exact value iteration, the
   paper's RTDP or far-field RTDP (``planner="vi" | "rtdp" | "rtdp-farfield"``),
   serially or in parallel (:mod:`bnirl.gridworld.parallel`); independent per
   candidate. The paper RTDP's simulations are seeded by the first draw from
   the generator passed in (unless ``options`` carries its own seed).
3. ``loglik = q_value_loglik(q, actions, alpha)`` (eq. 8) and the Gibbs sampler
   (:func:`bnirl.sampler.gibbs_sample`) give the posterior mode.
4. The learned reward of observation ``i`` is the subgoal reward of ``i``'s
   partition in the mode. ``policy_loss`` here is the *planner fidelity* loss:
   the 0-1 loss (:mod:`bnirl.gridworld.metrics`) of the policy greedy in the
   planner's Q of that reward, on the demonstration itself (BNIRL's partitions
   are defined on the observations only). The paper's loss, the learned
   reward's optimal actions from exact Q*, is
   :func:`bnirl.gridworld.evaluation.bnirl_paper_loss`; with ``planner="vi"``
   the two agree.

Defaults: ``c = 1``, ``alpha = 10`` (per unit of ``c``: a step of distance
near a subgoal is worth ~0.9 in Q and far from it a few hundredths, so
``alpha = 10`` makes the demonstrated action decisive near a candidate and
still informative tens of steps away), ``eta = 0.1`` (CRP concentration),
200 Gibbs sweeps. Mean 0-1 loss of the posterior mode over alpha x eta
(RTDP Q-values; 12 / 8 / 6 random demonstrations)::

                        a3/e.01 a3/e.1 a3/e1  a5/e.01 a5/e.1 a5/e1  a10/e.01 a10/e.1 a10/e1
    32x32, 3 subgoals    0.212  0.163  0.151   0.117  0.085  0.081   0.042    0.039   0.035
    100x100, 3 subgoals  0.345  0.234  0.218   0.158  0.117  0.123   0.087    0.063   0.057
    10^6, 1 subgoal      0.001  0.001  0.001   0.000  0.002  0.012   0.000    0.007   0.026

Multi-subgoal demonstrations need a high alpha; with a high alpha and eta = 1
a single Gibbs chain started by sequential seating on long demonstrations
(~1000 observations) stays far below the mode (e.g. log posterior -2660
against -1780 for "one partition, the true goal") and the loss rises with the
grid; so two chains are run, one seated sequentially and one started from a
single partition, and the better mode is kept (on four 10^6-state, 850-935
observation demonstrations: loss 0.047-0.088 -> 0 at eta 1, 0.013-0.036 -> 0
at eta 0.1). The table above was measured with the sequential chain only, with the
far-field RTDP planner.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from bnirl.gridworld.demos import GridDemonstration
from bnirl.gridworld.mdp import GridWorld
from bnirl.gridworld.metrics import DEFAULT_TIE_TOL, policy_loss, policy_mismatches
from bnirl.gridworld.parallel import CandidatePlanner, PlanOptions, SerialPlanner, WorldSpec
from bnirl.gridworld.planners.rtdp import RTDPConfig
from bnirl.likelihood import q_value_loglik
from bnirl.sampler import Posterior, SamplerSettings, best_of, gibbs_sample

DEFAULT_ALPHA = 10.0
DEFAULT_ETA = 0.1
DEFAULT_SWEEPS = 200


@dataclass(frozen=True)
class BNIRLGridResult:
    """Posterior mode on a grid demonstration and the policy it implies."""

    candidates: np.ndarray
    """(G,) candidate subgoal states."""
    posterior: Posterior
    subgoal_states: np.ndarray
    """(K,) state of each partition's subgoal in the mode."""
    subgoal_of_observation: np.ndarray
    """(N,) subgoal state of each observation's partition."""
    learned_q: np.ndarray
    """(N, A) Q-values of each observation's subgoal at its state."""
    policy_loss: float
    """Planner fidelity: the 0-1 loss (fraction) of the policy greedy in the *planner's* Q of each
    observation's subgoal (the paper's loss, from exact Q*, is :mod:`bnirl.gridworld.evaluation`)."""
    policy_loss_count: int
    """The same as a count of observations whose action that policy does not take."""
    timing_s: dict[str, float]
    planner_stats: np.ndarray
    """(G, 3) per candidate: sample-set size (VI: S), rounds (VI: 1), sweeps."""


def candidate_states(demo: GridDemonstration) -> np.ndarray:
    """The unique states of the demonstration (sorted), the BNIRL candidate subgoals."""
    return np.unique(demo.states)


def learn_bnirl(
    world: GridWorld,
    demo: GridDemonstration,
    rng: np.random.Generator,
    *,
    planner: str = "rtdp",
    alpha: float = DEFAULT_ALPHA,
    eta: float = DEFAULT_ETA,
    sweeps: int = DEFAULT_SWEEPS,
    c: float = 1.0,
    executor: CandidatePlanner | None = None,
    options: PlanOptions | None = None,
    tie_tol: float = DEFAULT_TIE_TOL,
    rtdp: RTDPConfig | None = None,
) -> BNIRLGridResult:
    """Learn subgoals from a grid demonstration with BNIRL (module docstring).

    ``rtdp`` sets the paper RTDP's options (boundary, updates); its seed is replaced
    by the run's draw. ``options`` (all planner options, seed included) wins over both.
    """
    if demo.n_observations < 1:
        raise ValueError("the demonstration has no state-action pairs")
    if alpha <= 0:
        raise ValueError(f"alpha must be positive, got {alpha}")
    sim_seed = int(rng.integers(2**32))  # drawn whatever the planner: same Gibbs stream for all
    opts = (
        options
        if options is not None
        else PlanOptions(planner=planner, c=c, rtdp=replace(rtdp or RTDPConfig(), seed=sim_seed))
    )
    runner = executor if executor is not None else SerialPlanner()
    t0 = time.perf_counter()
    cands = candidate_states(demo)
    obs = demo.observed_states
    plan = runner.plan(WorldSpec.of(world), opts, cands, demo.states, obs)
    t1 = time.perf_counter()
    loglik = q_value_loglik(plan.q, demo.actions, alpha)
    t2 = time.perf_counter()
    # two chains, from a sequential seating and from one partition; the better mode is kept
    # (single-site Gibbs merges large partitions slowly, see bnirl.sampler.gibbs_sample)
    post = best_of(
        [
            gibbs_sample(loglik, SamplerSettings(eta=eta, sweeps=sweeps), rng=rng, init=init)
            for init in ("sequential", "single")
        ]
    )
    t3 = time.perf_counter()
    goal_idx = post.subgoals[post.labels]
    learned_q = plan.q[goal_idx, np.arange(obs.shape[0]), :]
    return BNIRLGridResult(
        candidates=cands,
        posterior=post,
        subgoal_states=cands[post.subgoals],
        subgoal_of_observation=cands[goal_idx],
        learned_q=learned_q,
        policy_loss=policy_loss(learned_q, demo.actions, tie_tol),
        policy_loss_count=policy_mismatches(learned_q, demo.actions, tie_tol),
        timing_s={"planning": t1 - t0, "likelihood": t2 - t1, "sampling": t3 - t2, "total": t3 - t0},
        planner_stats=plan.stats,
    )
