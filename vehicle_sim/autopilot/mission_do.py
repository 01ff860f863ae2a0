"""The DO and CONDITION items of a mission, run as ArduPilot's ``AP_Mission`` runs its "do command".

While a navigation item flies, the items after it up to the next navigation item (or DO_JUMP) run in order:
a DO item acts at once and is reported reached; a CONDITION item (CONDITION_DELAY p1 s, CONDITION_DISTANCE
within p1 m of the navigation target, CONDITION_YAW to a heading) holds back the DO items after it until it is
met. When the next navigation item starts, whatever is still waiting is dropped, as ArduPilot drops it
(``AP_Mission::advance_current_nav_cmd``). A mission started at a DO item (MAVSDK's missions begin with
DO_CHANGE_SPEED) runs those items first, with its first navigation item.

:class:`DoCommands` is a mixin of :class:`~vehicle_sim.autopilot.autopilot.Autopilot`: it reads and changes the
autopilot's state (speeds, home, region of interest, fence switch) and queues its events.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot import mission_exec as mx
from vehicle_sim.autopilot.events import ItemReached
from vehicle_sim.autopilot.modes import AUTO
from vehicle_sim.protocol.geodesy import horizontal_offset_m
from vehicle_sim.protocol.mission_commands import (
    CMD_CONDITION_DELAY,
    CMD_CONDITION_DISTANCE,
    CMD_CONDITION_YAW,
    CMD_DO_FENCE_ENABLE,
    CMD_DO_LAND_START,
    CMD_DO_SET_HOME,
    CMD_DO_SET_ROI_NONE,
    CONDITION_COMMANDS,
    EVENT_COMMANDS,
    NAV_COMMANDS,
    ROI_COMMANDS,
)
from vehicle_sim.protocol.mission_item import CMD_DO_CHANGE_SPEED, CMD_DO_JUMP, FRAMES_AMSL, MissionItem, command_name

if TYPE_CHECKING:
    import numpy as np

    from vehicle_sim.autopilot.kinematics import Kinematics
    from vehicle_sim.autopilot.params import ParamStore
    from vehicle_sim.protocol.geodesy import Home

YAW_DONE_RAD = math.radians(5.0)
"""CONDITION_YAW is met within this of its heading (ArduCopter: 2 degrees; the 3-D model's heading loop has
no integrator, so a little more)."""


def short_name(command: int) -> str:
    """MAV_CMD name without its prefix (``DO_SET_SERVO``)."""
    return command_name(command).removeprefix("MAV_CMD_")


class DoCommands:
    """Mixin of the autopilot: the DO / CONDITION chain of the navigation item in flight."""

    roi_ne: tuple[float, float] | None = None
    """Region of interest (metres north, east of the origin) the 3-D vehicle faces in AUTO, or None."""

    if TYPE_CHECKING:  # what this mixin uses of the Autopilot it is mixed into
        params: ParamStore
        home: Home
        home_location: Home
        kin: Kinematics
        mode: int
        mission: mx.Mission
        events: list[object]
        t_s: float
        x: np.ndarray
        n: float
        y: float
        z: float
        run: mx.ItemRun | None

        def say(self, text: str, severity: int = ...) -> None: ...
        def _horizontal_m(self, n: float, y: float) -> float: ...
        def set_home(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> str: ...
        def set_home_here(self) -> str: ...
        def change_speed(self, speed_type: float, speed_m_s: float) -> int: ...

    def _start_chain(self, first: int) -> None:
        """The items from ``first`` on run while the current navigation item flies."""
        m = self.mission
        m.do_next, m.condition = first, None

    def _run_chain(self) -> None:
        """Run the chain as far as it goes now (a condition not yet met stops it)."""
        m = self.mission
        for _ in range(m.n_flight + 2):
            if m.condition is not None:
                if not self._condition_met(m.condition):
                    return
                self._item_done(m.condition.seq)
                m.condition = None
            seq = m.do_next
            if seq is None or seq > m.n_flight:
                m.do_next = None
                return
            if seq == m.current:  # a start from a DO prefix passes its own navigation item
                m.do_next = seq + 1
                continue
            item = m.items[seq]
            if item.command in NAV_COMMANDS or item.command == CMD_DO_JUMP:
                m.do_next = None
                return
            m.do_next = seq + 1
            if item.command in CONDITION_COMMANDS:
                m.condition = self._start_condition(item)
                continue
            self._do(item)
            self._item_done(seq)

    def _item_done(self, seq: int) -> None:
        self.events.append(ItemReached(seq))

    # ----- conditions ----------------------------------------------------------------------
    def _start_condition(self, item: MissionItem) -> mx.ConditionRun:
        cond = mx.ConditionRun(item.seq, self.t_s)
        if item.command == CMD_CONDITION_YAW and not self.kin.planar:
            here = self.kin.yaw_rad(self.x)
            angle = math.radians(item.param1)
            if math.isfinite(item.param4) and item.param4 == 1:  # relative: p3 -1 counter-clockwise, else clockwise
                direction = -1.0 if math.isfinite(item.param3) and item.param3 < 0 else 1.0
                cond.yaw_rad = here + direction * angle
            else:
                cond.yaw_rad = angle
            if self.run is not None:
                self.run.yaw_rad = cond.yaw_rad  # the navigation item now holds this heading (AUTO_YAW_FIXED)
        return cond

    def _condition_met(self, cond: mx.ConditionRun) -> bool:
        item = self.mission.items[cond.seq]
        if item.command == CMD_CONDITION_DELAY:
            return self.t_s - cond.start_t_s >= item.param1 - 1e-9
        if item.command == CMD_CONDITION_DISTANCE:
            run = self.run
            if run is None:
                return True
            return math.hypot(self._horizontal_m(run.n_m, run.y_m), run.z_m - self.z) <= item.param1
        if math.isnan(cond.yaw_rad):  # CONDITION_YAW on the planar vehicle: it has no heading to turn
            return True
        error = math.remainder(self.kin.yaw_rad(self.x) - cond.yaw_rad, 2 * math.pi)
        return abs(error) <= YAW_DONE_RAD

    # ----- DO items ------------------------------------------------------------------------
    def _do(self, item: MissionItem) -> None:
        cmd = item.command
        if cmd == CMD_DO_CHANGE_SPEED:
            self.change_speed(item.param1, item.param2)
        elif cmd == CMD_DO_SET_HOME:
            self._do_set_home(item)
        elif cmd in ROI_COMMANDS:
            self.roi_ne = horizontal_offset_m(item.lat_deg, item.lon_deg, self.home) if item.has_position else None
        elif cmd == CMD_DO_SET_ROI_NONE:
            self.roi_ne = None
        elif cmd == CMD_DO_FENCE_ENABLE:
            self._do_fence_enable(int(item.param1))
        elif cmd == CMD_DO_LAND_START:
            self.say(f"Mission #{item.seq}: landing sequence")
        elif cmd in EVENT_COMMANDS:
            self.say(f"Mission #{item.seq}: {short_name(cmd)} {item.param1:g} {item.param2:g}")

    def _do_set_home(self, item: MissionItem) -> None:
        if item.param1 == 1 or not item.has_position:
            refusal = self.set_home_here()
        else:
            alt = item.z if item.frame in FRAMES_AMSL else self.home_location.alt_m + item.z
            refusal = self.set_home(item.lat_deg, item.lon_deg, alt)
        if refusal:
            self.say(f"Mission #{item.seq}: home not set: {refusal}", mavlink.MAV_SEVERITY_WARNING)

    def _do_fence_enable(self, value: int) -> None:
        """DO_FENCE_ENABLE: 0 off, 1 on, 2 the minimum-altitude fence off only (ArduPilot)."""
        if value == 2:
            self.floor_armed = False
        else:
            self.params.set("FENCE_ENABLE", float(value))
        self.say(f"Fence {'enabled' if value == 1 else 'disabled' if value == 0 else 'floor disabled'}")

    def _roi_yaw(self, yaw_rad: float) -> float:
        """The heading to hold in AUTO: toward the region of interest when one is set, else ``yaw_rad``."""
        if self.roi_ne is None or self.mode != AUTO:
            return yaw_rad
        dn, de = self.roi_ne[0] - self.n, self.roi_ne[1] - self.y
        return math.atan2(de, dn) if math.hypot(dn, de) > 0.5 else yaw_rad
