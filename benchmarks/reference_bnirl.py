"""A straightforward BNIRL implementation, the yardstick for benchmarks/bench_learn.py.

What a first implementation of the paper looks like: every observed pose is a
candidate (an N x N likelihood matrix), eq. 10 evaluated with numpy
broadcasting, and Algorithm 1 as written: a Python loop over observations for
the reassignment (CRP counts recomputed), and each partition's subgoal
resampled from the sum of its members' log-likelihood rows recomputed every
sweep. Same model and same posterior as the project's sampler; it is only here
to be timed against it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from groundstation.learning.controller import DIRECTION_SOFTENING_M, ActionScales, ErrorWeights, ProportionalGains


def eq10_sq_dist_all_pairs(
    pose: np.ndarray,
    vel: np.ndarray,
    scales: ActionScales,
    gains: ProportionalGains = ProportionalGains(),
    weights: ErrorWeights = ErrorWeights(),
) -> np.ndarray:
    """Weighted, normalised ||a_i - a_CL(s_i, s_k)||^2 for every pair of observations, (N, N)."""
    d = pose[None, :, :2] - pose[:, None, :2]
    dist = np.sqrt(np.sum(d**2, axis=2) + 1e-18)
    v = d * np.minimum(gains.position_gain_1_s, scales.speed_m_s / dist)[:, :, None]
    e = (pose[None, :, 2] - pose[:, None, 2] + math.pi) % (2 * math.pi) - math.pi
    limit = gains.roll_rate_limit * scales.turn_rad_s
    w = np.clip(gains.roll_gain_1_s * e, -limit, limit)
    u = d / np.sqrt(np.sum(d**2, axis=2) + DIRECTION_SOFTENING_M**2)[:, :, None]
    err = (vel[:, None, :2] - v) / scales.speed_m_s
    along = np.sum(err * u, axis=2)
    across = err - along[:, :, None] * u
    return (
        along**2
        + weights.cross_track * np.sum(across**2, axis=2)
        + weights.roll * ((vel[:, None, 2] - w) / scales.turn_rad_s) ** 2
    )


def gibbs_reference(loglik: np.ndarray, eta: float, sweeps: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """Algorithm 1 in plain Python/numpy; returns the labels of the best sample."""
    n, g = loglik.shape
    z = np.zeros(n, dtype=int)
    goals = {0: int(np.argmax(loglik.sum(axis=0)))}
    best, best_z = -np.inf, z.copy()
    log_marg = np.log(np.mean(np.exp(loglik - loglik.max(axis=1, keepdims=True)), axis=1)) + loglik.max(axis=1)
    for _ in range(sweeps):
        for i in range(n):
            z[i] = -1
            labels, counts = np.unique(z[z >= 0], return_counts=True)
            logw = [math.log(c) + loglik[i, goals[int(lab)]] for lab, c in zip(labels, counts, strict=True)]
            logw.append(math.log(eta) + log_marg[i])
            w = np.exp(np.array(logw) - max(logw))
            pick = rng.choice(len(w), p=w / w.sum())
            if pick == len(labels):
                new = max(goals) + 1 if goals else 0
                p = np.exp(loglik[i] - loglik[i].max())
                goals[new] = int(rng.choice(g, p=p / p.sum()))
                z[i] = new
            else:
                z[i] = int(labels[pick])
            goals = {lab: goals[lab] for lab in np.unique(z[z >= 0]).tolist()}
        total = 0.0
        for lab in list(goals):
            s = loglik[z == lab].sum(axis=0)
            p = np.exp(s - s.max())
            goals[lab] = int(rng.choice(g, p=p / p.sum()))
            total += s[goals[lab]]
        if total > best:
            best, best_z = total, z.copy()
    return best_z, goals


def learn_reference(
    pose: np.ndarray, vel: np.ndarray, alpha: float, eta: float, sweeps: int, seed: int = 0
) -> dict[str, float]:
    """Time the straightforward pipeline: all-pairs likelihood, then Algorithm 1."""
    t0 = time.perf_counter()
    scales = ActionScales.from_velocities(vel)
    loglik = -alpha * eq10_sq_dist_all_pairs(pose, vel, scales)
    t1 = time.perf_counter()
    gibbs_reference(loglik, eta, sweeps, np.random.default_rng(seed))
    t2 = time.perf_counter()
    return {"likelihood": t1 - t0, "sampling": t2 - t1, "total": t2 - t0, "candidates": pose.shape[0]}
