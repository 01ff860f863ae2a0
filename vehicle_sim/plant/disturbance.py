"""Seeded random processes that make a SITL flight look like a real one: wind gusts and a wandering GPS fix.

Both are Ornstein-Uhlenbeck (first-order Gauss-Markov) processes, stepped exactly for any time step: a
stationary standard deviation ``sigma`` and a correlation time ``tau_s``. A real GPS position wanders by
metres over tens of seconds rather than jumping sample to sample; gusts last seconds.
"""

from __future__ import annotations

import math

import numpy as np

GUST_TAU_S = 4.0
"""Correlation time of the gusts."""
GPS_TAU_S = 30.0
"""Correlation time of the GPS error (the slow wander of a consumer fix)."""
GPS_VERTICAL_RATIO = 1.5
"""A GPS is about 1.5 times worse vertically than horizontally."""


class OrnsteinUhlenbeck:
    """``dim`` independent OU processes with per-axis ``sigma`` (stationary std) and one correlation time."""

    def __init__(self, sigma: np.ndarray, tau_s: float, rng: np.random.Generator) -> None:
        self.sigma = np.asarray(sigma, dtype=float)
        self.tau_s = tau_s
        self.rng = rng
        self.value = self.sigma * rng.standard_normal(self.sigma.shape)

    def step(self, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` (exact discretisation) and return the new value (a view)."""
        if dt_s > 0.0:
            a = math.exp(-dt_s / self.tau_s)
            self.value = a * self.value + math.sqrt(1.0 - a * a) * self.sigma * self.rng.standard_normal(
                self.sigma.shape
            )
        return self.value


class Wind:
    """A steady wind of ``mean_m_s`` from a seeded direction plus gusts of std ``gust_m_s`` (vertical a third)."""

    def __init__(self, mean_m_s: float, gust_m_s: float, rng: np.random.Generator) -> None:
        toward = rng.uniform(-math.pi, math.pi)
        self.mean_neu = mean_m_s * np.array([math.cos(toward), math.sin(toward), 0.0])
        self.gusts = OrnsteinUhlenbeck(gust_m_s * np.array([1.0, 1.0, 1.0 / 3.0]), GUST_TAU_S, rng)

    def step(self, dt_s: float) -> np.ndarray:
        """The air's velocity (north, east, up, m/s) after ``dt_s`` more."""
        return self.mean_neu + self.gusts.step(dt_s)


class GpsError:
    """The error of a reported GPS position (north, east, up metres): horizontal std ``sigma_m``, wandering."""

    def __init__(self, sigma_m: float, rng: np.random.Generator) -> None:
        self.process = OrnsteinUhlenbeck(sigma_m * np.array([1.0, 1.0, GPS_VERTICAL_RATIO]), GPS_TAU_S, rng)
        self.t_s: float | None = None

    def at(self, t_s: float) -> np.ndarray:
        """The error at sim time ``t_s`` (non-decreasing calls)."""
        dt = 0.0 if self.t_s is None else max(0.0, t_s - self.t_s)
        self.t_s = t_s
        return self.process.step(dt)
