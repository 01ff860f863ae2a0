"""Angle wrapping, one convention for the whole project: (-pi, pi], the range of atan2 and so of the roll an
autopilot reports (ArduPilot and PX4 derive Euler angles with atan2)."""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(theta_rad: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to (-pi, pi]; a float in, a float out; angles already inside come back bit for bit."""
    if isinstance(theta_rad, (float, int)) and not isinstance(theta_rad, bool):
        a = float(theta_rad)
        return a if -math.pi < a <= math.pi else math.pi - (math.pi - a) % (2.0 * math.pi)
    arr = np.asarray(theta_rad, dtype=np.float64)
    inside = (arr > -np.pi) & (arr <= np.pi)
    return np.where(inside, arr, np.pi - np.mod(np.pi - arr, 2.0 * np.pi))
