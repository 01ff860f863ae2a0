"""Telemetry messages built from the planar vehicle's current state (plant + autopilot), on demand or when due.

A second vehicle model would bring its own reporter; the schedule, the endpoint and the handlers stay.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.autopilot import Autopilot
from vehicle_sim.autopilot.modes import AUTO
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.mavlink import telemetry as tm
from vehicle_sim.model.planar import DEFAULT_PARAMS
from vehicle_sim.plant.physics import BlockPlant
from vehicle_sim.protocol.geodesy import Home

if TYPE_CHECKING:
    from vehicle_sim.mavlink.telemetry3d import Pose3D

M = mavlink
POSE_MESSAGES = frozenset(
    {
        tm.ID_ATTITUDE,
        tm.ID_ATTITUDE_QUATERNION,
        tm.ID_LOCAL_POSITION_NED,
        tm.ID_GLOBAL_POSITION_INT,
        tm.ID_GPS_RAW_INT,
        tm.ID_VFR_HUD,
    }
)
"""Messages built from the (noisy) reported pose; one pose sample is shared by those due at the same tick."""
MISSION_MODE_IN_AUTO, MISSION_MODE_SUSPENDED = 1, 2
"""MISSION_CURRENT.mission_mode values (MAVLink: 1 in mission mode, 2 suspended)."""


class Reporter:
    """Builds HEARTBEAT, MISSION_CURRENT and the other streams from the state at sim time ``t_s()``."""

    builders = tm
    """The module whose ``attitude``, ``attitude_quaternion``, ``local_position_ned``, ``global_position_int``,
    ``gps_raw_int`` and ``vfr_hud`` build the pose messages (the 3-D reporter's: :mod:`~vehicle_sim.mavlink.telemetry3d`)."""

    def __init__(
        self,
        ap: Autopilot,
        plant: BlockPlant,
        params: ParamStore,
        home: Home,
        noise: tm.Noise,
        t_s: Callable[[], float],
        boot_unix_s: float,
    ) -> None:
        self.ap, self.plant, self.params, self.home, self.noise = ap, plant, params, home, noise
        self._t_s = t_s
        self.boot_unix_s = boot_unix_s

    def heartbeat(self):
        """HEARTBEAT as ArduCopter sends it (mode number in custom_mode; MAV_STATE_CRITICAL in a failsafe)."""
        ap = self.ap
        status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
        if ap.failsafe_active:
            status = M.MAV_STATE_CRITICAL
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, ap.base_mode(), ap.mode, status, 3
        )

    def mission_current(self):
        """MISSION_CURRENT: current item, total (excluding home), mission state and mode."""
        m = self.ap.mission
        mode = MISSION_MODE_IN_AUTO if self.ap.mode == AUTO else MISSION_MODE_SUSPENDED
        return M.MAVLink_mission_current_message(m.current, m.total, m.state, mode)

    def _pose(self) -> tm.Pose | Pose3D:
        pos_sigma = self.params["SIM_NOISE_POS"]
        att_sigma = math.radians(self.params["SIM_NOISE_ATT"])
        return tm.reported_pose(self.plant.state, self.noise.sample(pos_sigma, att_sigma))

    def _state_message(self, msg_id: int, t_s: float):
        ap = self.ap
        if msg_id == tm.ID_HEARTBEAT:
            return self.heartbeat()
        if msg_id == tm.ID_MISSION_CURRENT:
            return self.mission_current()
        if msg_id == tm.ID_SYS_STATUS:
            return tm.sys_status(
                not ap.prearm_failure() and not ap.carried,
                ap.armed,
                bool(self.params["FENCE_ENABLE"]),
                ap.fence_breached,
            )
        if msg_id == tm.ID_EXTENDED_SYS_STATE:
            return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, ap.landed_state)
        if msg_id == tm.ID_SYSTEM_TIME:
            return tm.system_time(int(round((self.boot_unix_s + t_s) * 1e6)), int(round(t_s * 1000.0)))
        if msg_id == tm.ID_HOME_POSITION:
            return tm.home_position(self.ap.home_location, int(t_s * 1e6))
        if msg_id == tm.ID_AUTOPILOT_VERSION:
            return tm.autopilot_version()
        return None

    def _pose_message(self, msg_id: int, t_s: float, p):
        b = self.builders
        t_ms = int(round(t_s * 1000.0))
        if msg_id == tm.ID_ATTITUDE:
            return b.attitude(t_ms, p)
        if msg_id == tm.ID_ATTITUDE_QUATERNION:
            return b.attitude_quaternion(t_ms, p)
        if msg_id == tm.ID_LOCAL_POSITION_NED:
            return b.local_position_ned(t_ms, p)
        if msg_id == tm.ID_GLOBAL_POSITION_INT:
            return b.global_position_int(t_ms, p, self.home, self.ap.home_up_m)
        if msg_id == tm.ID_GPS_RAW_INT:
            return b.gps_raw_int(int(t_s * 1e6), p, self.home)
        return b.vfr_hud(p, self.home, self.throttle_pct())

    def throttle_pct(self) -> int:
        """VFR_HUD throttle: the mean rotor thrust over the block as a percentage of the maximum."""
        thr = abs(float(self.plant.thrust_mean_n.sum())) / (len(self.plant.thrust_mean_n) * self.thrust_max_n) * 100.0
        return int(round(min(100.0, thr)))

    @property
    def thrust_max_n(self) -> float:
        """One rotor's maximum thrust."""
        return DEFAULT_PARAMS.thrust_max_n

    def build(self, msg_id: int, pose: tm.Pose | Pose3D | None = None):
        """Message ``msg_id`` from the current state (None if this vehicle cannot produce it)."""
        if msg_id in POSE_MESSAGES:
            return self._pose_message(msg_id, self._t_s(), pose or self._pose())
        return self._state_message(msg_id, self._t_s())

    def messages(self, due: list[int]) -> list:
        """The messages for the ids due now (one pose sample shared by all pose messages)."""
        pose = self._pose() if any(k in POSE_MESSAGES for k in due) else None
        out = []
        for k in due:
            msg = self.build(k, pose)
            if msg is not None:
                out.append(msg)
        return out
