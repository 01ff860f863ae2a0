"""Summary statistics of repeated runs: mean with a 95 % confidence interval, median, range.

The interval is Student's t interval for the mean of independent runs,
``mean +- t_{0.975, n-1} s / sqrt(n)`` (``s`` the sample standard deviation),
clipped to the quantity's range where it has one (a loss fraction to [0, 1]);
with a single run there is no interval (``None``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Summary:
    """Mean, 95 % CI of the mean, median and range of ``n`` values."""

    n: int
    mean: float
    ci95: tuple[float, float] | None
    median: float
    min: float
    max: float

    def shifted(self, offset: float) -> Summary:
        """The summary of the values plus a constant (a one-off cost added to every run)."""
        ci = None if self.ci95 is None else (self.ci95[0] + offset, self.ci95[1] + offset)
        return Summary(self.n, self.mean + offset, ci, self.median + offset, self.min + offset, self.max + offset)


def summarize(values: Sequence[float], *, lower: float = -math.inf, upper: float = math.inf) -> Summary:
    """Summary of ``values``; the CI is clipped to ``[lower, upper]``."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError("summarize needs a non-empty list of values")
    mean = float(x.mean())
    ci = None
    if x.size > 1:
        half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
        ci = (max(lower, mean - half), min(upper, mean + half))
    return Summary(int(x.size), mean, ci, float(np.median(x)), float(x.min()), float(x.max()))
