"""The SITL autopilot: ArduCopter-numbered flight modes, arming, fence, mission execution.

Runs at 50 Hz of sim time between physics blocks and produces the inner
loops' setpoint (through :class:`vehicle_sim.autopilot.guidance.Guidance`). It talks to
the MAVLink side only through method calls that return MAV_RESULT values and
through ``events`` (status texts, reached items, mission-current changes) the
endpoint drains and broadcasts.
"""

from __future__ import annotations

import math
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot import failsafe as fs
from vehicle_sim.autopilot import fence as fn
from vehicle_sim.autopilot import guidance as gd
from vehicle_sim.autopilot import mission_exec as mx
from vehicle_sim.autopilot.events import ItemReached, MissionCurrentChanged, StatusText
from vehicle_sim.autopilot.kinematics import PLANAR, Kinematics
from vehicle_sim.autopilot.mission_do import DoCommands
from vehicle_sim.autopilot.modes import AUTO, FLOWN, GUIDED, LAND, LOITER, RTL, mode_name
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.protocol.geodesy import Home, global_from_offsets, horizontal_offset_m
from vehicle_sim.protocol.geofence import NO_FENCE, Fence, LocalFence, RallyPoint
from vehicle_sim.protocol.mission_commands import (
    CMD_DO_LAND_START,
    CMD_NAV_ARC_WAYPOINT,
    CMD_NAV_DELAY,
    CMD_NAV_LOITER_TO_ALT,
    CMD_NAV_LOITER_TURNS,
    CMD_NAV_SPLINE_WAYPOINT,
    NAV_COMMANDS,
)
from vehicle_sim.protocol.mission_item import (
    CMD_DO_JUMP,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    MissionItem,
)

ARMABLE_MODES = frozenset({AUTO, GUIDED, LOITER})
HOVERABLE_ROLL_RAD = math.radians(10.0)
"""CMD_NAV_ATTITUDE_TIME with a roll this close to upright or inverted (and climb rate 0) holds position there."""
AUTOPILOT_MODES = frozenset({AUTO, GUIDED, RTL, LAND})
"""Modes that set MAV_MODE_FLAG_GUIDED_ENABLED in the heartbeat, as ArduCopter does."""
FORCE_ARM_MAGIC = 2989.0
"""COMPONENT_ARM_DISARM param2 that arms without the pre-arm checks: ArduPilot's ``magic_force_arm_value``
(``libraries/GCS_MAVLink/GCS.h``); it forces arming only."""
FORCE_DISARM_MAGIC = 21196.0
"""COMPONENT_ARM_DISARM param2 that disarms in the air: ArduPilot's ``magic_force_disarm_value``; it forces
disarming only (an arm with it runs the checks as usual)."""

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED

TOUCHDOWN_S = 0.3
"""Time on the floor during a landing before touchdown is declared (then disarm)."""
GUIDED_VEL_TIMEOUT_S = 3.0
"""A GUIDED velocity target expires after this long without a new one (ArduCopter: 3 s)."""
LEVEL_LIMIT_RAD = math.radians(30.0)
"""Pre-arm check: the vehicle must be within this of upright."""
MAX_HOME_FROM_ORIGIN_M = 50_000.0
"""DO_SET_HOME farther than this from the origin fails (ArduCopter's ``far_from_EKF_origin``, 50 km)."""
MAX_GUIDED_SPEED_M_S = 5.0
"""Largest GUIDED velocity target per axis (the top of WPNAV_SPEED's range); larger requests are clamped."""


__all__ = ["Autopilot", "ItemReached", "MissionCurrentChanged", "StatusText"]


class Autopilot(DoCommands):
    """Flight modes, arming, fence and the mission executor; outputs the setpoint vector."""

    def __init__(
        self, params: ParamStore, home: Home, carried: bool = False, kinematics: Kinematics = PLANAR, guidance=None
    ) -> None:
        """``kinematics`` reads the model's state (planar by default); ``guidance`` turns goals into that model's
        setpoint vector (``update(goal, x, dt_s)``; default the planar :class:`~vehicle_sim.autopilot.guidance.Guidance`)."""
        self.params = params
        self.home = home
        self.carried = carried
        self.kin = kinematics
        self.mode = LOITER
        self.armed = False
        self.mission = mx.Mission()
        self.events: list[object] = []
        self.guidance = guidance if guidance is not None else gd.Guidance(math.radians(params["FLIP_RATE"]))
        self.t_s = 0.0
        self.x = np.zeros(8)
        self.n, self.y, self.z = 0.0, 0.0, 0.0
        """Position (metres north, east, up of home) at the last tick."""
        self.on_ground = True
        self._ground_since: float | None = 0.0
        self._armed_landed_since: float | None = None
        self.hold_n = 0.0
        self.hold_y = 0.0
        self.hold_z = 0.0
        self.taking_off_to: float | None = None
        self.guided_vel: tuple[float, float, float, float] | None = None  # vy, vz, expiry, vn
        self.rtl_phase = ""
        self.rtl_z = 0.0
        self.land_n = 0.0
        self.land_y = 0.0
        self.speed_h_m_s: float | None = None  # CMD_DO_CHANGE_SPEED overrides
        self.speed_up_m_s: float | None = None
        self.speed_dn_m_s: float | None = None
        self.run: mx.ItemRun | None = None
        self.fence_breached = False
        self.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
        self.failsafe_active = False
        """True from a GCS failsafe until the ground station's heartbeats return."""
        self.home_location = home
        """Home as HOME_POSITION reports it (DO_SET_HOME moves it; ``home`` stays the origin of the frame)."""
        self.home_n_m = self.home_y_m = self.home_up_m = 0.0
        """Home north, east and up of the origin (the floor is at the origin's altitude: flat terrain)."""
        self.fence = Fence()
        self.zones: LocalFence = NO_FENCE
        self.rally: tuple[RallyPoint, ...] = ()
        self.rtl_n = self.rtl_y = 0.0
        """Where RTL returns and lands (home, or the nearest rally point)."""
        self.floor_armed = False
        """The minimum-altitude fence is armed (the vehicle has been above FENCE_ALT_MIN in this flight)."""
        self.roi_ne = None
        self.unix_s = time.time
        """Wall clock of NAV_DELAY's time-of-day form (the SITL sets the simulated one)."""

    # ----- helpers -------------------------------------------------------------------------
    def say(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """Queue a STATUSTEXT (truncated to the 50-character field)."""
        self.events.append(StatusText(severity, text[:50]))

    def _mc_changed(self) -> None:
        self.events.append(MissionCurrentChanged())

    @property
    def wp_radius_m(self) -> float:
        """Default waypoint acceptance radius (WPNAV_RADIUS, metres)."""
        return self.params["WPNAV_RADIUS"] / 100.0

    def _speeds(self) -> tuple[float, float, float]:
        h = self.speed_h_m_s if self.speed_h_m_s is not None else self.params["WPNAV_SPEED"] / 100.0
        up = self.speed_up_m_s if self.speed_up_m_s is not None else self.params["WPNAV_SPEED_UP"] / 100.0
        dn = self.speed_dn_m_s if self.speed_dn_m_s is not None else self.params["WPNAV_SPEED_DN"] / 100.0
        return h, up, dn

    def _pos(self, n: float, y: float, z: float, yaw: float = math.nan) -> gd.Goal:
        h, up, dn = self._speeds()
        yaw = self._roi_yaw(yaw)
        return gd.Goal(gd.POS, n_m=n, y_m=y, z_m=z, yaw_rad=yaw, v_h_m_s=h, v_up_m_s=up, v_dn_m_s=dn)

    def _land_goal(self, n: float, y: float) -> gd.Goal:
        h, up, dn = self._speeds()
        # as ArduCopter's LAND: the descent speed (WPNAV_SPEED_DN) above LAND_ALT_LOW, LAND_SPEED below
        low = self.z <= self.params["LAND_ALT_LOW"] / 100.0
        rate = self.params["LAND_SPEED"] / 100.0 if low else max(dn, self.params["LAND_SPEED"] / 100.0)
        return gd.Goal(gd.LAND, n_m=n, y_m=y, climb_m_s=rate, v_h_m_s=h, v_up_m_s=up, v_dn_m_s=rate)

    def _capture_hold(self) -> None:
        self.hold_n, self.hold_y, self.hold_z = self.n, self.y, self.z

    def _horizontal_m(self, n: float, y: float) -> float:
        """Horizontal distance from the vehicle to (n, y)."""
        return math.hypot(n - self.n, y - self.y)

    @property
    def flying(self) -> bool:
        """Armed and off the ground."""
        return self.armed and not self.on_ground

    def _where(self, n_m: float, y_m: float, z_m: float) -> fn.Where:
        """A position (metres north, east, up of the origin) as the fence judges it (altitude above home)."""
        return fn.Where(n_m, y_m, z_m - self.home_up_m)

    def _breach(self, n_m: float, y_m: float, z_m: float) -> str:
        return fn.fence_breach(
            self.params, self._where(n_m, y_m, z_m), (self.home_n_m, self.home_y_m), self.zones, self.floor_armed
        )

    def fence_violation(self) -> str:
        """Which fence the vehicle is outside ("" if inside or the fence is off)."""
        return self._breach(self.n, self.y, self.z)

    def prearm_failure(self) -> str:
        """The first failing pre-arm check, or "" when the vehicle may arm."""
        if self.mode not in ARMABLE_MODES:
            return f"Arm: Mode {mode_name(self.mode)} not armable"
        if self.mode == AUTO and not int(self.params["AUTO_OPTIONS"]) & 1:
            return "Arm: Mode AUTO not armable (AUTO_OPTIONS)"
        if self.mode == AUTO and self.mission.n_flight == 0:
            return "PreArm: Mission empty"
        if not self.on_ground:
            return "Arm: not landed"
        if self.kin.tilt_rad(self.x) > LEVEL_LIMIT_RAD:
            return "PreArm: not level"
        fence = self.fence_violation()
        if fence:
            return f"PreArm: outside {fence} fence"
        return ""

    # ----- commands from the ground station ------------------------------------------------
    def set_mode(self, mode: int) -> int:
        """Switch flight mode (DO_SET_MODE / SET_MODE); MAV_RESULT."""
        if mode not in FLOWN:
            # ArduCopter's set_mode fails for a number it has no mode for, and GCS_MAVLINK::_set_mode_common
            # answers that FAILED (``libraries/GCS_MAVLink/GCS_Common.cpp``)
            self.say(f"No such mode {mode}", mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        if mode == AUTO and self.mission.n_flight == 0:
            self.say("Mode change to AUTO failed: no mission", mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        if mode == self.mode:
            return ACCEPTED  # re-selecting the current mode changes nothing (ArduCopter)
        if self.carried and mode not in (LOITER, GUIDED):
            self.say("Mode change refused: vehicle is carried", mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        self._enter_mode(mode)
        return ACCEPTED

    def _enter_mode(self, mode: int) -> None:
        old = self.mode
        if old == AUTO and mode != AUTO and self.mission.state == mx.ACTIVE:
            self.mission.state = mx.PAUSED
            self._mc_changed()
        self.mode = mode
        self.taking_off_to = None if mode != GUIDED else self.taking_off_to
        self.guided_vel = None
        self._capture_hold()
        if mode == RTL:
            self._start_rtl()
        elif mode == LAND:
            self.land_n, self.land_y = self.n, self.y
        elif mode == AUTO and self.armed:
            self._mission_start_or_resume()
        if mode != old:
            self.say(f"Mode {mode_name(mode)}")

    def arm(self, force: bool = False) -> int:
        """COMPONENT_ARM_DISARM p1 = 1; MAV_RESULT (pre-arm failures are explained in a STATUSTEXT)."""
        if self.armed:
            return ACCEPTED
        if self.carried:
            self.say("PreArm: vehicle is carried (--carry)", mavlink.MAV_SEVERITY_CRITICAL)
            return FAILED
        if self.mode not in ARMABLE_MODES:  # a mandatory check: forcing does not skip it (AP_Arming_Copter)
            self.say(f"Arm: Mode {mode_name(self.mode)} not armable", mavlink.MAV_SEVERITY_CRITICAL)
            return FAILED
        reason = self.prearm_failure() if self.params["ARMING_CHECK"] else ""
        if reason and not force:
            self.say(reason, mavlink.MAV_SEVERITY_CRITICAL)
            return FAILED
        self.armed = True
        self._armed_landed_since = self.t_s
        self._capture_hold()
        self.say("Arming motors")
        if self.mode == AUTO and int(self.params["AUTO_OPTIONS"]) & 2:
            self._mission_start_or_resume()
        return ACCEPTED

    def disarm(self, force: bool = False, reason: str = "") -> int:
        """COMPONENT_ARM_DISARM p1 = 0; refused in the air unless forced."""
        if not self.armed:
            return ACCEPTED
        if not self.on_ground and not force:
            self.say("Disarm refused: in the air (use force)", mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        self.armed = False
        self.taking_off_to = None
        self.say(f"Disarming motors{': ' + reason if reason else ''}")
        if self.mission.state == mx.ACTIVE:
            self.mission.state = mx.PAUSED if self.mission.current <= self.mission.n_flight else mx.COMPLETE
            self._mc_changed()
        return ACCEPTED

    def takeoff(self, alt_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF as a command: GUIDED, armed, landed; climb to ``alt_m`` above home."""
        if not math.isfinite(alt_m) or alt_m <= 0.0:
            return DENIED
        z_m = alt_m + self.home_up_m
        if self._breach(self.n, self.y, z_m) == fn.ALTITUDE:
            self.say("Takeoff: altitude above fence", mavlink.MAV_SEVERITY_WARNING)
            return DENIED
        if self.mode != GUIDED or not self.armed or not self.on_ground:
            self.say("Takeoff: needs GUIDED, armed, landed", mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        self.taking_off_to = z_m
        self.hold_n, self.hold_y, self.hold_z = self.n, self.y, z_m
        return ACCEPTED

    def destination_refusal(self, y_m: float, z_m: float, n_m: float | None = None) -> str:
        """Why a destination may not be flown to ("" if it may): below the floor, or outside an enabled fence
        (ArduCopter refuses a guided destination outside the fence)."""
        if z_m < 0.0:
            return "below home"
        breach = self._breach(self.hold_n if n_m is None else n_m, y_m, z_m)
        return f"outside the {breach} fence" if breach else ""

    def _guided_refusal(self) -> str:
        if self.mode != GUIDED:
            return "not in GUIDED"
        if not self.flying:
            return "not flying"
        return ""

    def guided_position(self, y_m: float | None, z_m: float | None, n_m: float | None = None) -> str:
        """A GUIDED position target (None keeps that axis), in GUIDED while flying and inside the fence;
        "" if taken, else why not (nothing is changed then)."""
        y = self.hold_y if y_m is None else y_m
        z = self.hold_z if z_m is None else z_m
        n = self.hold_n if n_m is None else n_m
        refusal = self._guided_refusal() or self.destination_refusal(y, z, n)
        if refusal:
            return refusal
        self.hold_n, self.hold_y, self.hold_z = n, y, z
        self.taking_off_to = None
        self.guided_vel = None
        return ""

    def guided_velocity(self, vy_m_s: float, vz_m_s: float, vn_m_s: float = 0.0) -> str:
        """A GUIDED velocity target (each axis clamped to MAX_GUIDED_SPEED_M_S), held for GUIDED_VEL_TIMEOUT_S;
        "" if taken, else why not."""
        refusal = self._guided_refusal()
        if refusal:
            return refusal
        vy = max(-MAX_GUIDED_SPEED_M_S, min(MAX_GUIDED_SPEED_M_S, vy_m_s))
        vz = max(-MAX_GUIDED_SPEED_M_S, min(MAX_GUIDED_SPEED_M_S, vz_m_s))
        vn = max(-MAX_GUIDED_SPEED_M_S, min(MAX_GUIDED_SPEED_M_S, vn_m_s))
        self.guided_vel = (vy, vz, self.t_s + GUIDED_VEL_TIMEOUT_S, vn)
        self.taking_off_to = None
        return ""

    # ----- home, fence zones, rally points ------------------------------------------------------
    def set_home(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> str:
        """Move home (DO_SET_HOME with a location); "" if moved, else why not (nothing changes then).

        As ArduCopter's ``set_home``: the location must be a valid latitude/longitude within 50 km of the origin
        (``far_from_EKF_origin``); the planar vehicle's home must also lie on its flight line."""
        if not all(math.isfinite(v) for v in (lat_deg, lon_deg, alt_amsl_m)):
            return "location not finite"
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            return "latitude/longitude out of range"
        n, e = horizontal_offset_m(lat_deg, lon_deg, self.home)
        if math.hypot(n, e) > MAX_HOME_FROM_ORIGIN_M:
            return "more than 50 km from the origin"
        if self.kin.planar and abs(n) > 1.0:
            return f"{n:.0f} m off the flight line"
        self.home_location = Home(lat_deg, lon_deg, alt_amsl_m)
        self.home_n_m, self.home_y_m = (0.0 if self.kin.planar else n), e
        self.home_up_m = alt_amsl_m - self.home.alt_m
        self.say("Home set")
        return ""

    def set_home_here(self) -> str:
        """DO_SET_HOME with param1 = 1 (or lat = lon = 0): home at the current position."""
        glat, glon = global_from_offsets(self.n, self.y, self.home)
        return self.set_home(float(glat), float(glon), self.home.alt_m + self.z)

    def new_fence(self, fence: Fence) -> None:
        """A MISSION_TYPE_FENCE upload was accepted (or cleared with an empty one)."""
        self.fence = fence
        self.zones = LocalFence.of(fence, self.home)

    def new_rally(self, points: tuple[RallyPoint, ...]) -> None:
        """A MISSION_TYPE_RALLY upload was accepted (or cleared)."""
        self.rally = points

    def gcs_failsafe(self, action: int) -> None:
        """The ground station's heartbeats stopped (FS_GCS_ENABLE = ``action``): as ArduCopter, disarm if landed,
        go on with a mission in AUTO for action 2, keep landing in LAND, else RTL or LAND (see failsafe.py)."""
        self.failsafe_active = True
        if not self.armed:
            self.say("GCS Failsafe", mavlink.MAV_SEVERITY_WARNING)
        elif (
            self.on_ground
            and self.taking_off_to is None
            and not (self.mode == AUTO and self.mission.state == mx.ACTIVE)
        ):
            self.say("GCS Failsafe - Disarming", mavlink.MAV_SEVERITY_CRITICAL)
            self.disarm(force=True, reason="GCS failsafe")
        elif action == fs.CONTINUE_IN_AUTO and self.mode == AUTO:
            self.say("GCS Failsafe - Continuing Auto Mode", mavlink.MAV_SEVERITY_WARNING)
        elif self.mode == LAND:
            self.say("GCS Failsafe - Continuing Landing", mavlink.MAV_SEVERITY_WARNING)
        elif action == fs.LAND_START and self.mission.n_flight and self.jump_to_landing():
            self.say("GCS Failsafe: DO_LAND_START", mavlink.MAV_SEVERITY_CRITICAL)
        else:
            target = fs.ACTION_MODE.get(action, RTL)
            self.say(f"GCS Failsafe: {mode_name(target)}", mavlink.MAV_SEVERITY_CRITICAL)
            if self.mode != target:
                self._enter_mode(target)

    def gcs_failsafe_cleared(self) -> None:
        """The ground station's heartbeats are back (the mode stays what the failsafe chose, as ArduCopter)."""
        self.failsafe_active = False
        self.say("GCS Failsafe Cleared", mavlink.MAV_SEVERITY_WARNING)

    def change_speed(self, speed_type: float, speed_m_s: float) -> int:
        """CMD_DO_CHANGE_SPEED: p1 type (0/1 horizontal, 2 climb, 3 descent), p2 m/s (-1 keep, -2 default)."""
        kind = int(speed_type) if math.isfinite(speed_type) else 1
        if kind not in (0, 1, 2, 3) or not math.isfinite(speed_m_s):
            return DENIED
        if speed_m_s == -1.0:
            return ACCEPTED
        value = None if speed_m_s == -2.0 else speed_m_s
        if value is not None and value <= 0.0:
            return DENIED
        if value is not None:
            value = min(value, 5.0)
        if kind in (0, 1):
            self.speed_h_m_s = value
        elif kind == 2:
            self.speed_up_m_s = value
        else:
            self.speed_dn_m_s = value
        return ACCEPTED

    def mission_start(self, first: int) -> int:
        """MAV_CMD_MISSION_START: AUTO from ``first`` (0 = current), starts now if armed."""
        if self.mission.n_flight == 0:
            self.say("Mission start failed: no mission", mavlink.MAV_SEVERITY_WARNING)
            return FAILED
        if first > self.mission.n_flight or first < 0:
            return DENIED
        if self.mode != AUTO:
            result = self.set_mode(AUTO)
            if result != ACCEPTED:
                return result
        if first >= 1:
            self.mission.current = first
        if self.mission.state == mx.COMPLETE:
            self.mission.current = first if first >= 1 else 1
            self.mission.state = mx.NOT_STARTED
        if self.armed:
            self._start_at(self.mission.current)
        self._mc_changed()
        return ACCEPTED

    def set_current(self, seq: int, reset: bool = False) -> bool:
        """DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT; does not change mode."""
        m = self.mission
        if m.n_flight == 0 or seq > m.n_flight or seq < -1:
            self.say(f"Set current: no item {seq}", mavlink.MAV_SEVERITY_WARNING)
            return False
        if reset:
            m.reset_jumps()
        if seq >= 0:
            m.current = max(1, seq)
        if m.state == mx.COMPLETE:
            m.state = mx.NOT_STARTED
        if self.mode == AUTO and self.armed:
            self._start_at(m.current)
        self._mc_changed()
        return True

    def new_mission(self, items: tuple[MissionItem, ...], plan_id: int) -> None:
        """A mission upload was accepted (or the mission cleared): swap it in."""
        running = self.mode == AUTO and self.armed and self.mission.state == mx.ACTIVE
        self.mission.replace(items, plan_id)
        self.run = None
        if running and self.mission.n_flight > 0:
            self._start_at(1)
        elif running:
            self._enter_mode(LOITER)
        self._mc_changed()

    def can_clear_mission(self) -> bool:
        """ArduPilot refuses to clear the mission while flying it in AUTO."""
        return not (self.mode == AUTO and self.armed and self.mission.state == mx.ACTIVE)

    # ----- mission execution ---------------------------------------------------------------
    def _mission_start_or_resume(self) -> None:
        m = self.mission
        if m.n_flight == 0:
            return
        if m.state == mx.COMPLETE:
            m.current = 1
            m.reset_jumps()
        self._start_at(max(1, m.current))
        self._mc_changed()

    def _start_at(self, seq: int) -> None:
        """Fly the mission from item ``seq``: DO items there run with the first navigation item (a mission may
        begin with DO_CHANGE_SPEED, as MAVSDK's do), see :mod:`~vehicle_sim.autopilot.mission_do`."""
        self.mission.state = mx.ACTIVE
        self._advance(seq, chain_from=seq)

    def _begin_item(self, seq: int) -> None:
        item = self.mission.items[seq]
        self.run = mx.start_item(item, self.t_s, (self.n, self.y, self.z), self.home, self.home_up_m)
        if self.kin.planar:
            self.run.n_m = 0.0  # the planar vehicle flies the item's east/up (validated to lie on its axis)
        if item.command == CMD_NAV_RETURN_TO_LAUNCH:
            self._start_rtl()
        elif self.on_ground and item.command in mx.GOTO_COMMANDS and item.command != CMD_NAV_LAND:
            self.run.phase = "liftoff"  # no take-off item: climb vertically first, as PX4 does

    def _start_rtl(self) -> None:
        """RTL from here: the return altitude under the fence (:func:`fence.rtl_return_alt_m`), to home or the
        nearest rally point."""
        self.rtl_phase = "climb"
        self.rtl_z = self.home_up_m + fn.rtl_return_alt_m(self.params, self.z - self.home_up_m)
        self.rtl_n, self.rtl_y = self._return_point()

    def _return_point(self) -> tuple[float, float]:
        """Home, or the nearest rally point as ``AP_Rally::find_nearest_rally_point`` chooses it: none farther
        than RALLY_LIMIT_KM, home instead when RALLY_INCL_HOME and home is nearer."""
        home = (self.home_n_m, self.home_y_m)
        best: tuple[float, float] | None = None
        best_d = math.inf
        for p in self.rally:
            n, e = horizontal_offset_m(p.lat_deg, p.lon_deg, self.home)
            d = self._horizontal_m(n, e)
            if d < best_d:
                best, best_d = (n, e), d
        if best is None:
            return home
        limit_m = self.params["RALLY_LIMIT_KM"] * 1000.0
        if limit_m > 0 and best_d > limit_m:
            return home
        if self.params["RALLY_INCL_HOME"] and self._horizontal_m(*home) < best_d:
            return home
        return best

    def _complete_item(self) -> None:
        """Report the current item reached and move on (running DO items at once)."""
        m = self.mission
        self.events.append(ItemReached(m.current))
        self.say(f"Reached command #{m.current}")
        self._advance(m.current + 1)

    def _advance(self, seq: int, chain_from: int | None = None) -> None:
        """Start the next navigation item from ``seq`` on (DO_JUMPs followed and counted, other items passed:
        they ran, or were dropped, with the item before); its DO chain starts after it, or at ``chain_from``."""
        m = self.mission
        guard = 0
        while seq <= m.n_flight and guard < 4 * (m.n_flight + 1):
            guard += 1
            item = m.items[seq]
            if item.command == CMD_DO_JUMP:
                left = m.jumps_left.get(seq, 0)
                self.events.append(ItemReached(seq))
                if left != 0:
                    if left > 0:
                        m.jumps_left[seq] = left - 1
                    seq = int(item.param1)
                    continue
            elif item.command in NAV_COMMANDS:
                m.current = seq
                self._start_chain(seq + 1 if chain_from is None else chain_from)
                if not self.armed:
                    m.state = mx.PAUSED
                else:
                    self._begin_item(seq)
                    self._run_chain()
                self._mc_changed()
                return
            seq += 1
        m.current = m.n_flight
        m.state = mx.COMPLETE
        self.run = None
        self._capture_hold()
        self.say("Mission complete")
        self._mc_changed()

    def _mission_goal(self) -> gd.Goal:
        m, run = self.mission, self.run
        if m.state != mx.ACTIVE or run is None:
            return self._hold_goal()
        item = m.items[m.current]
        z = self.z
        cmd = item.command
        self._run_chain()
        if cmd == CMD_NAV_LOITER_TURNS:
            return self._loiter_turns_goal(item, run)
        if cmd == CMD_NAV_DELAY:
            if self.t_s - run.start_t_s >= mx.delay_s(item, self.unix_s()) - 1e-9:
                self._complete_item()
                return self._mission_goal()
            return self._pos(run.start_n_m, run.start_y_m, run.start_z_m)
        if run.phase == "liftoff":
            if z < run.z_m - self.wp_radius_m:
                return self._pos(run.start_n_m, run.start_y_m, run.z_m)
            run.phase = ""
        if cmd in (CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME, CMD_NAV_LOITER_UNLIM, CMD_NAV_SPLINE_WAYPOINT) or cmd in (
            CMD_NAV_LOITER_TO_ALT,
            CMD_NAV_ARC_WAYPOINT,
        ):
            radius = mx.acceptance_radius_m(item, self.wp_radius_m)
            if run.reached_t_s is None and math.hypot(self._horizontal_m(run.n_m, run.y_m), run.z_m - z) <= radius:
                run.reached_t_s = self.t_s
            if (
                cmd != CMD_NAV_LOITER_UNLIM
                and run.reached_t_s is not None
                and self.t_s - run.reached_t_s >= mx.hold_time_s(item) - 1e-9
            ):
                self._complete_item()
                return self._mission_goal()
            return self._pos(run.n_m, run.y_m, run.z_m, run.yaw_rad)
        if cmd == CMD_NAV_TAKEOFF:
            # within WPNAV_RADIUS of the altitude, but having climbed at least half of a take-off lower than it
            # (ArduCopter's take-off ends when the climb reaches its altitude, never on the ground)
            if z >= run.z_m - min(self.wp_radius_m, 0.5 * max(run.z_m - run.start_z_m, 0.0)):
                self._complete_item()
                return self._mission_goal()
            return self._pos(run.start_n_m, run.start_y_m, run.z_m)
        if cmd == CMD_NAV_LAND:
            if run.phase == "approach":
                if self._horizontal_m(run.n_m, run.y_m) <= self.wp_radius_m:
                    run.phase = "descend"
                else:
                    return self._pos(run.n_m, run.y_m, run.start_z_m)
            return self._land_goal(run.n_m, run.y_m)
        if cmd == CMD_NAV_RETURN_TO_LAUNCH:
            return self._rtl_goal()
        if cmd == CMD_NAV_ATTITUDE_TIME:
            if self.t_s - run.start_t_s >= mx.hold_time_s(item) - 1e-9:
                self._complete_item()
                return self._mission_goal()
            h, up, dn = self._speeds()
            climb = float(item.x)
            roll = math.radians(item.param2)
            branch = math.pi if math.cos(roll) < 0 else 0.0
            if climb == 0.0 and abs(math.remainder(roll - branch, 2 * math.pi)) <= HOVERABLE_ROLL_RAD:
                # a roll the vehicle can hover at (upright or inverted): hold the entry point on that branch
                return gd.Goal(
                    gd.POS,
                    n_m=run.start_n_m,
                    y_m=run.start_y_m,
                    z_m=run.start_z_m,
                    branch_rad=branch,
                    prefer_sign=1.0 if roll > 0 else -1.0,
                    v_h_m_s=h,
                    v_up_m_s=up,
                    v_dn_m_s=dn,
                )
            return gd.Goal(
                gd.ATT,
                z_m=run.start_z_m,
                roll_rad=roll,
                hold_alt=climb == 0.0,
                climb_m_s=climb,
                v_h_m_s=h,
                v_up_m_s=max(up, abs(climb)),
                v_dn_m_s=max(dn, abs(climb)),
            )
        return self._hold_goal()

    def _loiter_turns_goal(self, item: MissionItem, run: mx.ItemRun) -> gd.Goal:
        """NAV_LOITER_TURNS: to the centre, then param1 turns of a circle of |param3| m (clockwise; negative
        param3 counter-clockwise) at the horizontal speed, starting where the vehicle is. The planar vehicle cannot
        leave its axis: it holds the centre for the time the turns would take."""
        r = mx.circle_radius_m(item)
        h, _, _ = self._speeds()
        if run.phase == "":
            if math.hypot(self._horizontal_m(run.n_m, run.y_m), run.z_m - self.z) > self.wp_radius_m:
                return self._pos(run.n_m, run.y_m, run.z_m)
            run.phase, run.reached_t_s = "circle", self.t_s
        total = 2 * math.pi * max(0.0, item.param1)
        if self.kin.planar:
            assert run.reached_t_s is not None  # set with the phase just above
            run.circle_rad = (self.t_s - run.reached_t_s) * h / r
        else:
            run.circle_rad += h / r * 0.02
        if run.circle_rad >= total - 1e-9:
            self._complete_item()
            return self._mission_goal()
        if self.kin.planar:
            return self._pos(run.n_m, run.y_m, run.z_m)
        sign = -1.0 if item.param3 < 0 else 1.0
        a = sign * run.circle_rad
        return self._pos(run.n_m + r * math.cos(a), run.y_m + r * math.sin(a), run.z_m)

    def jump_to_landing(self) -> bool:
        """Switch to AUTO at the mission's DO_LAND_START (the one nearest, by its location, as ArduPilot's
        ``jump_to_landing_sequence``); False when the mission has none."""
        m = self.mission
        starts = [it for it in m.items[1:] if it.command == CMD_DO_LAND_START]
        if not starts:
            return False

        def distance(it: MissionItem) -> float:
            if not it.has_position:
                return math.inf
            n, e = horizontal_offset_m(it.lat_deg, it.lon_deg, self.home)
            return self._horizontal_m(n, e)

        start = min(starts, key=distance)
        if self.mode != AUTO:
            self.mode, self.guided_vel, self.taking_off_to = AUTO, None, None
            self.say("Mode AUTO")
        m.state = mx.ACTIVE
        self._advance(start.seq, chain_from=start.seq)
        return True

    # ----- modes ---------------------------------------------------------------------------
    def _hold_goal(self) -> gd.Goal:
        if self.on_ground and self.taking_off_to is None:
            return gd.Goal(gd.IDLE)
        return self._pos(self.hold_n, self.hold_y, self.hold_z)

    def _rtl_goal(self) -> gd.Goal:
        if self.rtl_phase == "climb":
            if self.z >= self.rtl_z - self.wp_radius_m:
                self.rtl_phase = "return"
            else:
                return self._pos(self.hold_n, self.hold_y, self.rtl_z)
        if self.rtl_phase == "return":
            if self._horizontal_m(self.rtl_n, self.rtl_y) <= self.wp_radius_m:
                self.rtl_phase = "land"
            else:
                return self._pos(self.rtl_n, self.rtl_y, self.rtl_z)
        return self._land_goal(self.rtl_n, self.rtl_y)

    def _mode_goal(self) -> gd.Goal:
        if self.mode == GUIDED:
            if self.taking_off_to is not None and self.z >= self.taking_off_to - self.wp_radius_m:
                self.taking_off_to = None
            if self.guided_vel is not None:
                vy, vz, expiry, vn = self.guided_vel
                if self.t_s <= expiry:
                    h, up, dn = self._speeds()
                    return gd.Goal(
                        gd.VEL,
                        vy_m_s=vy,
                        vn_m_s=vn,
                        climb_m_s=vz,
                        v_h_m_s=max(h, math.hypot(vy, vn)),
                        v_up_m_s=max(up, vz),
                        v_dn_m_s=max(dn, -vz),
                    )
                self.guided_vel = None
                self._capture_hold()
            return self._hold_goal()
        if self.mode == LOITER:
            return self._hold_goal()
        if self.mode == RTL:
            if self.on_ground and self.rtl_phase == "climb":
                return gd.Goal(gd.IDLE)
            return self._rtl_goal()
        if self.mode == LAND:
            return self._land_goal(self.land_n, self.land_y)
        return self._mission_goal()

    def _is_landing(self) -> bool:
        if self.mode == LAND or (self.mode == RTL and self.rtl_phase == "land"):
            return True
        if self.mode == RTL and self.on_ground:
            return True
        if self.mode == AUTO and self.mission.state == mx.ACTIVE and self.run is not None:
            cmd = self.mission.items[self.mission.current].command
            return (cmd == CMD_NAV_LAND and self.run.phase == "descend") or (
                cmd == CMD_NAV_RETURN_TO_LAUNCH and self.rtl_phase == "land"
            )
        return False

    # ----- the 50 Hz tick ------------------------------------------------------------------
    def tick(self, t_s: float, x: np.ndarray, on_ground: bool, dt_s: float) -> np.ndarray:
        """Advance the autopilot to ``t_s`` with state ``x``; returns the setpoint for the next block."""
        self.t_s, self.x, self.on_ground = t_s, x, on_ground
        self.n, self.y, self.z = self.kin.position(x)
        if on_ground:
            if self._ground_since is None:
                self._ground_since = t_s
        else:
            self._ground_since = None
            self._armed_landed_since = None
        if isinstance(self.guidance, gd.Guidance):
            self.guidance.flip_rate_rad_s = math.radians(self.params["FLIP_RATE"])
        if self.armed:
            self._safety_checks()
        if not self.armed:
            goal = gd.Goal(gd.IDLE)
        else:
            goal = self._mode_goal()
        self._update_landed_state(goal)
        return self.guidance.update(goal, x, dt_s)

    def _safety_checks(self) -> None:
        landed_for = 0.0 if self._ground_since is None else self.t_s - self._ground_since
        if self._is_landing() and self.on_ground and landed_for >= TOUCHDOWN_S:
            landing_item = self.mode == AUTO and self.mission.state == mx.ACTIVE
            self.say("Land complete")
            self.disarm(reason="landed")
            if landing_item:
                self.mission.state = mx.ACTIVE
                self._complete_item()
                if self.mission.state == mx.ACTIVE:
                    self.mission.state = mx.PAUSED
            return
        idle = (
            self.on_ground
            and self.taking_off_to is None
            and not (self.mode == AUTO and self.mission.state == mx.ACTIVE)
        )
        if idle:
            if self._armed_landed_since is None:
                self._armed_landed_since = self.t_s
            delay = self.params["DISARM_DELAY"]
            if delay > 0 and self.t_s - self._armed_landed_since >= delay:
                self.disarm(reason="auto disarm")
                return
        else:
            self._armed_landed_since = None
        self._update_floor()
        fence = self.fence_violation() if not self.on_ground else ""
        if fence and not self.fence_breached:
            self.fence_breached = True
            where = self._where(self.n, self.y, self.z)
            action = fn.breach_action(self.params, fence, where, (self.home_n_m, self.home_y_m))
            if action == "report":
                self.say(f"Fence breach: {fence}", mavlink.MAV_SEVERITY_CRITICAL)
            elif action == "RTL" and self.mode not in (RTL, LAND):
                self.say(f"Fence breach: {fence}, RTL", mavlink.MAV_SEVERITY_CRITICAL)
                self._enter_mode(RTL)
            elif action == "LAND" and self.mode != LAND:
                self.say(f"Fence breach: {fence}, LAND", mavlink.MAV_SEVERITY_CRITICAL)
                self._enter_mode(LAND)
        elif not fence:
            self.fence_breached = False

    def _update_floor(self) -> None:
        """Arm the minimum-altitude fence once above FENCE_ALT_MIN; disarm it on the ground and while landing
        (ArduCopter lets a landing through its floor)."""
        if self.on_ground or self._is_landing():
            self.floor_armed = False
        elif self.z - self.home_up_m > self.params["FENCE_ALT_MIN"]:
            self.floor_armed = True

    def _update_landed_state(self, goal: gd.Goal) -> None:
        if not self.armed or (self.on_ground and goal.kind == gd.IDLE):
            self.landed_state = mavlink.MAV_LANDED_STATE_ON_GROUND
        elif self._is_landing():
            self.landed_state = mavlink.MAV_LANDED_STATE_LANDING
        elif (
            self.on_ground
            or (self.taking_off_to is not None)
            or (
                self.mode == AUTO
                and self.run is not None
                and self.mission.state == mx.ACTIVE
                and self.mission.items[self.mission.current].command == CMD_NAV_TAKEOFF
            )
        ):
            self.landed_state = mavlink.MAV_LANDED_STATE_TAKEOFF
        else:
            self.landed_state = mavlink.MAV_LANDED_STATE_IN_AIR

    # ----- reporting -----------------------------------------------------------------------
    def base_mode(self) -> int:
        """HEARTBEAT base_mode as ArduCopter builds it."""
        bm = (
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if self.mode in AUTOPILOT_MODES:
            bm |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            bm |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return bm
