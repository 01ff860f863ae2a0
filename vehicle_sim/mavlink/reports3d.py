"""Telemetry of the 3-D vehicle: the planar :class:`~vehicle_sim.mavlink.reports.Reporter` with the pose messages
of :mod:`vehicle_sim.mavlink.telemetry3d` (HEARTBEAT, SYS_STATUS, MISSION_CURRENT, HOME_POSITION... are shared)."""

from __future__ import annotations

import math

import numpy as np

from vehicle_sim.mavlink import telemetry3d as tm3
from vehicle_sim.mavlink.reports import Reporter
from vehicle_sim.model.quad3d import DEFAULT_PARAMS
from vehicle_sim.plant.disturbance import GpsError


class Reporter3D(Reporter):
    """Pose messages from the quad3d state, with a wandering GPS error and white noise (SIM_NOISE_POS/ATT)."""

    builders = tm3

    def __init__(self, *args, gps: GpsError, rng: np.random.Generator, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.gps = gps
        self.rng = rng

    def _pose(self) -> tm3.Pose3D:
        pos_sigma = self.params["SIM_NOISE_POS"]
        att_sigma = math.radians(self.params["SIM_NOISE_ATT"])
        white = self.rng.standard_normal(6)
        pos_err = self.gps.at(self._t_s()) + pos_sigma * white[:3]
        return tm3.reported_pose_3d(self.plant.state, pos_err, att_sigma * white[3:])

    @property
    def thrust_max_n(self) -> float:
        """One rotor's maximum thrust (the Iris')."""
        return DEFAULT_PARAMS.thrust_max_n
