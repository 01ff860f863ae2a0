"""How well a learning run recovered a demonstration's truth: count, poses, visit order.

Learned subgoals are matched one-to-one to the true stations visited (Hungarian
assignment on position distance, roll as a tie-break; stations are at least
0.35 m apart, so position decides). Scores of one run (:func:`score_run`):

* ``count_ok``: as many subgoals as distinct stations visited; ``raw_count_ok``:
  the same for the raw posterior mode's partitions (no post-processing);
* ``position_err_m`` / ``roll_err_rad``: per matched station (wrapped roll);
* ``sequence_exact``: the learned visit sequence, mapped through the matching,
  equals the true one (stations numbered by first visit, repeats collapsed);
  ``sequence_similarity`` = 1 - Levenshtein distance / longer length.

:func:`summarise` pools runs into the figures ``benchmarks/bench_quality.py`` prints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vehicle_sim.protocol.angles import wrap_angle

ROLL_TIE_BREAK_M_PER_RAD = 0.02


def _collapse(seq: Sequence[int]) -> list[int]:
    return [v for k, v in enumerate(seq) if k == 0 or v != seq[k - 1]]


def levenshtein(a: Sequence[int], b: Sequence[int]) -> int:
    """Edit distance (insertions, deletions, substitutions) between two sequences."""
    prev = list(range(len(b) + 1))
    for i, x in enumerate(a, start=1):
        cur = [i] + [0] * len(b)
        for j, y in enumerate(b, start=1):
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y))
        prev = cur
    return prev[-1]


def match_subgoals(learned: np.ndarray, truth: np.ndarray) -> list[tuple[int, int]]:
    """One-to-one ``(learned index, truth index)`` pairs minimising position error (+ a roll tie-break)."""
    from scipy.optimize import linear_sum_assignment

    if learned.shape[0] == 0 or truth.shape[0] == 0:
        return []
    d_pos = np.hypot(learned[:, None, 0] - truth[None, :, 0], learned[:, None, 1] - truth[None, :, 1])
    d_roll = np.abs(wrap_angle(learned[:, None, 2] - truth[None, :, 2]))
    rows, cols = linear_sum_assignment(d_pos + ROLL_TIE_BREAK_M_PER_RAD * d_roll)
    return list(zip(rows.tolist(), cols.tolist(), strict=True))


def score_run(
    learned: np.ndarray, sequence: Sequence[int], raw_partitions: int, stations: np.ndarray, visits: Sequence[int]
) -> dict:
    """Scores of one run: learned ``(K, 3)`` poses numbered as in ``sequence`` against the true ``stations``
    and ``visits`` (station index per visit)."""
    order: list[int] = []
    for v in visits:
        if v not in order:
            order.append(v)
    truth = np.asarray(stations, dtype=float)[order]  # true stations numbered by first visit
    true_seq = _collapse([order.index(v) for v in visits])
    pairs = match_subgoals(np.asarray(learned, dtype=float).reshape(-1, 3), truth)
    to_truth = dict(pairs)
    mapped = _collapse([to_truth.get(k, -1) for k in sequence])
    pos = [math.hypot(learned[a][0] - truth[b][0], learned[a][1] - truth[b][1]) for a, b in pairs]
    roll = [abs(float(wrap_angle(learned[a][2] - truth[b][2]))) for a, b in pairs]
    longest = max(len(mapped), len(true_seq), 1)
    return {
        "expected": len(order),
        "learned": len(learned),
        "raw_partitions": int(raw_partitions),
        "count_ok": len(learned) == len(order),
        "raw_count_ok": int(raw_partitions) == len(order),
        "position_err_m": pos,
        "roll_err_rad": roll,
        "sequence_exact": mapped == true_seq,
        "sequence_similarity": 1.0 - levenshtein(mapped, true_seq) / longest,
    }


def summarise(runs: Sequence[dict]) -> dict:
    """Pooled figures over runs of :func:`score_run`."""
    pos = np.array([e for r in runs for e in r["position_err_m"]])
    roll = np.array([e for r in runs for e in r["roll_err_rad"]])

    def q(x: np.ndarray, p: float) -> float | None:
        return float(np.quantile(x, p)) if x.size else None

    def q_deg(x: np.ndarray, p: float) -> float | None:
        v = q(x, p)
        return None if v is None else math.degrees(v)

    n = max(len(runs), 1)
    return {
        "demonstrations": len(runs),
        "exact_count_rate": sum(r["count_ok"] for r in runs) / n,
        "raw_count_rate": sum(r["raw_count_ok"] for r in runs) / n,
        "position_err_m": {"median": q(pos, 0.5), "p95": q(pos, 0.95), "max": q(pos, 1.0)},
        "roll_err_deg": {
            "median": q_deg(roll, 0.5),
            "p95": q_deg(roll, 0.95),
            "max": q_deg(roll, 1.0),
        },
        "sequence_exact_rate": sum(r["sequence_exact"] for r in runs) / n,
        "sequence_similarity_mean": float(np.mean([r["sequence_similarity"] for r in runs])) if runs else None,
    }
