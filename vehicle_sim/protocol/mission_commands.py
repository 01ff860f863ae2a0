"""The mission command set the bundled vehicle flies: ArduCopter's (``ArduCopter/mode_auto.cpp``,
``libraries/AP_Mission``), as far as a vehicle without a payload can fly it. Shared by the vehicle (upload checks,
execution) and the ground station (pre-upload checks), so the two cannot disagree.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.protocol.mission_item import (
    CMD_DO_CHANGE_SPEED,
    CMD_DO_JUMP,
    CMD_NAV_ATTITUDE_TIME,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
)

C = mavlink
CMD_NAV_LOITER_TURNS = C.MAV_CMD_NAV_LOITER_TURNS  # 18
CMD_NAV_LOITER_TO_ALT = C.MAV_CMD_NAV_LOITER_TO_ALT  # 31 (Copter: to the location, then to the altitude)
CMD_NAV_ARC_WAYPOINT = C.MAV_CMD_NAV_ARC_WAYPOINT  # 36 (flown here as a straight leg)
CMD_NAV_ROI = C.MAV_CMD_NAV_ROI  # 80 (deprecated: flown as DO_SET_ROI, as ArduPilot converts it)
CMD_NAV_SPLINE_WAYPOINT = C.MAV_CMD_NAV_SPLINE_WAYPOINT  # 82
CMD_NAV_DELAY = C.MAV_CMD_NAV_DELAY  # 93
CMD_CONDITION_DELAY = C.MAV_CMD_CONDITION_DELAY  # 112
CMD_CONDITION_DISTANCE = C.MAV_CMD_CONDITION_DISTANCE  # 114
CMD_CONDITION_YAW = C.MAV_CMD_CONDITION_YAW  # 115
CMD_DO_SET_HOME = C.MAV_CMD_DO_SET_HOME  # 179
CMD_DO_LAND_START = C.MAV_CMD_DO_LAND_START  # 189
CMD_DO_SET_ROI_LOCATION = C.MAV_CMD_DO_SET_ROI_LOCATION  # 195
CMD_DO_SET_ROI_NONE = C.MAV_CMD_DO_SET_ROI_NONE  # 197
CMD_DO_SET_ROI = C.MAV_CMD_DO_SET_ROI  # 201
CMD_DO_FENCE_ENABLE = C.MAV_CMD_DO_FENCE_ENABLE  # 207

NAV_COMMANDS = frozenset(
    {
        CMD_NAV_WAYPOINT,
        CMD_NAV_LOITER_UNLIM,
        CMD_NAV_LOITER_TURNS,
        CMD_NAV_LOITER_TIME,
        CMD_NAV_RETURN_TO_LAUNCH,
        CMD_NAV_LAND,
        CMD_NAV_TAKEOFF,
        CMD_NAV_SPLINE_WAYPOINT,
        CMD_NAV_DELAY,
        CMD_NAV_ATTITUDE_TIME,
        CMD_NAV_LOITER_TO_ALT,
        CMD_NAV_ARC_WAYPOINT,
    }
)
"""Navigation commands: flown one at a time; the DO and CONDITION items after one run while it flies
(``AP_Mission``)."""
CONDITION_COMMANDS = frozenset({CMD_CONDITION_DELAY, CMD_CONDITION_DISTANCE, CMD_CONDITION_YAW})
"""Conditions: the DO items after one wait for it; the next navigation item drops what is still waiting."""
ROI_COMMANDS = frozenset({CMD_NAV_ROI, CMD_DO_SET_ROI, CMD_DO_SET_ROI_LOCATION})
EVENT_COMMANDS = frozenset(
    {
        C.MAV_CMD_DO_SET_RELAY,
        C.MAV_CMD_DO_REPEAT_RELAY,
        C.MAV_CMD_DO_SET_SERVO,
        C.MAV_CMD_DO_REPEAT_SERVO,
        C.MAV_CMD_DO_DIGICAM_CONFIGURE,
        C.MAV_CMD_DO_DIGICAM_CONTROL,
        C.MAV_CMD_DO_MOUNT_CONTROL,
        C.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
        C.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
        C.MAV_CMD_DO_GRIPPER,
        C.MAV_CMD_DO_AUX_FUNCTION,
        C.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        C.MAV_CMD_SET_CAMERA_MODE,
        C.MAV_CMD_SET_CAMERA_ZOOM,
        C.MAV_CMD_SET_CAMERA_FOCUS,
        C.MAV_CMD_IMAGE_START_CAPTURE,
        C.MAV_CMD_IMAGE_STOP_CAPTURE,
        C.MAV_CMD_VIDEO_START_CAPTURE,
        C.MAV_CMD_VIDEO_STOP_CAPTURE,
    }
)
"""Payload commands (servo, relay, camera, mount, gripper): accepted, and run as an event (a STATUSTEXT
``Mission #N: <command> p1 p2``); there is no payload to move."""
DO_COMMANDS = (
    frozenset(
        {
            CMD_DO_JUMP,
            CMD_DO_CHANGE_SPEED,
            CMD_DO_SET_HOME,
            CMD_DO_LAND_START,
            CMD_DO_SET_ROI_NONE,
            CMD_DO_FENCE_ENABLE,
        }
    )
    | ROI_COMMANDS
    | EVENT_COMMANDS
)
FENCED_COMMANDS = frozenset(
    {
        CMD_NAV_WAYPOINT,
        CMD_NAV_LOITER_TO_ALT,
        CMD_NAV_ARC_WAYPOINT,
        CMD_NAV_LOITER_UNLIM,
        CMD_NAV_LOITER_TURNS,
        CMD_NAV_LOITER_TIME,
        CMD_NAV_LAND,
        CMD_NAV_TAKEOFF,
        CMD_NAV_SPLINE_WAYPOINT,
    }
)
"""Commands whose location the vehicle flies to: the ones a fence check applies to (an ROI is a place to look
at, DO_LAND_START's location a marker, DO_SET_HOME's a point on the ground)."""
LOCATION_COMMANDS = FENCED_COMMANDS | {CMD_DO_SET_HOME, CMD_DO_LAND_START} | ROI_COMMANDS
"""Commands whose x/y/z are a position (lat = lon = 0: here / none)."""
SUPPORTED_COMMANDS = NAV_COMMANDS | CONDITION_COMMANDS | DO_COMMANDS
"""ArduCopter's mission command set, as far as a vehicle without a payload can fly it (docs/vehicle_sim.md)."""
