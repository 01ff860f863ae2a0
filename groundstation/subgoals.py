"""Subgoals a user can fly: the posterior mode merged, filtered and ordered."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Subgoal:
    """One learned subgoal pose in the planar frame, with its share of the demonstration."""

    y_m: float
    """East offset from home, metres."""
    z_m: float
    """Height above home, metres."""
    theta_rad: float
    """Roll, radians, wrapped to [-pi, pi)."""
    support: float
    """Fraction of the observations explained by this subgoal, in (0, 1]."""
