"""COMMAND_LONG / COMMAND_INT and guided targets on the in-process vehicle: every command answered, hostile
parameters refused, nothing half-applied."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import HOME_LAT, lon_of_y
from vehicle_sim.mavlink.commands import CommandArgs

M = mavlink
OK, DENIED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED
GUIDED, LOITER = 4, 5
HOSTILE = (math.nan, math.inf, -math.inf, 3.0e38, -3.0e38, 2.0**31, -1.0, 0.5, 1e-45)
COMMANDS = (
    M.MAV_CMD_DO_SET_MODE,
    M.MAV_CMD_COMPONENT_ARM_DISARM,
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_SET_MISSION_CURRENT,
    M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_REPOSITION,
    M.MAV_CMD_GET_HOME_POSITION,
    M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_GET_MESSAGE_INTERVAL,
    M.MAV_CMD_DO_SET_HOME,
    0,
    65535,
)


def test_whole_number_parameters_are_read_strictly():
    a = CommandArgs(1, (2.0, math.nan, 2.5, math.inf, -1.0, 7.0, 0.0), None)
    assert a.whole(1, 0, 10) == 2
    assert a.whole(2, 0, 10) is None and a.whole(2, 0, 10, unset=-1) == -1  # NaN: "unset" where allowed
    assert a.whole(3, 0, 10) is None  # fractional
    assert a.whole(4, 0, 10) is None and a.whole(4, 0, 10, unset=0) is None  # inf is not "unset"
    assert a.whole(5, 0, 10) is None and a.whole(5, -1, 10) == -1  # range
    assert a.whole(6, 0, 6) is None  # 7 > 6


def test_every_command_with_any_hostile_parameter_gets_one_ack_and_changes_nothing(vehicle):
    v = vehicle()
    gcs = v.station()
    for cmd in COMMANDS:
        for value in HOSTILE:
            for index in range(8):  # each parameter alone, then all seven at once
                p = [value] * 7 if index == 7 else [value if i == index else 0.0 for i in range(7)]
                ack = gcs.command(cmd, *p)
                assert ack is not None, (cmd, value, index)
                assert sum(1 for m in gcs.inbox if m.get_type() == "COMMAND_ACK") == 1
                gcs.inbox.clear()
    assert v.v.ap.mode == LOITER and not v.v.ap.armed
    assert v.v.endpoint.stats.bad == 0


def test_needed_parameters_that_are_not_numbers_are_refused(vehicle):
    gcs = vehicle().station()
    for bad in (math.nan, math.inf, -math.inf):
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, bad, GUIDED).result == DENIED
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, bad).result == DENIED
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, bad).result == DENIED
        assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, bad).result == DENIED
        assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, bad).result == DENIED
        assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, bad).result == DENIED
        assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, bad).result == DENIED
    for bad in (math.inf, -math.inf, 2.5, 70000.0):
        assert gcs.command(M.MAV_CMD_MISSION_START, bad).result == DENIED
    # NaN where MAVLink means "unset": the default is used (MISSION_START from the current item).
    assert gcs.command(M.MAV_CMD_MISSION_START, math.nan).result == FAILED  # no mission: FAILED, not a crash


def _take_off(v, gcs, z_m=2.0):
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == OK
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == OK
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, z_m).result == OK
    assert v.fly_until(lambda: v.v.here()[1] > z_m - 0.05, 20.0)


def test_guided_targets_are_taken_whole_or_not_at_all(vehicle):
    v = vehicle(params={"DISARM_DELAY": 2})
    gcs = v.station()
    _take_off(v, gcs)
    ap = v.v.ap
    lat = int(HOME_LAT * 1e7)
    refused = [
        M.MAVLink_set_position_target_global_int_message(
            0, 1, 1, 6, 0b110111111000, 0, 0, 0.0, math.nan, 0, 0, 0, 0, 0, 0, 0
        ),  # Null Island
        M.MAVLink_set_position_target_global_int_message(
            0, 1, 1, 6, 0b110111111000, lat, int(lon_of_y(20.0) * 1e7), 2.0, 0, 0, 0, 0, 0, 0, 0, 0
        ),  # outside the circle
        M.MAVLink_set_position_target_global_int_message(
            0, 1, 1, 6, 0b110111111000, lat, int(lon_of_y(1.0) * 1e7), -1.0, 0, 0, 0, 0, 0, 0, 0, 0
        ),  # below home
        M.MAVLink_set_position_target_global_int_message(
            0, 1, 1, 1, 0b110111111000, lat, int(lon_of_y(1.0) * 1e7), 2.0, 0, 0, 0, 0, 0, 0, 0, 0
        ),  # local frame in a global msg
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0b110111111000, 3.0, 1.0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0
        ),  # 3 m north
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0b110111111000, 0.0, math.inf, -2.0, 0, 0, 0, 0, 0, 0, 0, 0
        ),
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0b110111000111, 0, 0, 0, 1.0, 0.0, 0, 0, 0, 0, 0, 0
        ),  # north velocity
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0b110111000111, 0, 0, 0, 0.0, math.nan, 0, 0, 0, 0, 0, 0
        ),
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0b110000111111, 0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0
        ),  # acceleration only
    ]
    for msg in refused:
        before = (ap.hold_y, ap.hold_z, ap.guided_vel)
        text = gcs.ask(msg, "STATUSTEXT", lambda t: "refused" in t.text)
        assert text is not None, msg
        assert (ap.hold_y, ap.hold_z, ap.guided_vel) == before, msg
    item = M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 2, 1, 0, 0, 0, 0, lat, int(lon_of_y(20.0) * 1e7), 2.0, 0)
    assert gcs.ask(item, "MISSION_ACK").type == M.MAV_MISSION_ERROR
    # Taken: a point on the plane inside the fence; a velocity target (clamped to 5 m/s per axis).
    ok = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 0b110111111000, 0.0, 1.0, -1.5, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert gcs.ask(ok, "STATUSTEXT", lambda t: "refused" in t.text) is None
    assert (ap.hold_y, ap.hold_z) == (1.0, 1.5)
    fast = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 0b110111000111, 0, 0, 0, 0.0, 40.0, -1.0, 0, 0, 0, 0, 0
    )
    gcs.ask(fast, "STATUSTEXT", lambda t: "refused" in t.text)
    assert ap.guided_vel is not None and ap.guided_vel[:2] == (5.0, 1.0)
    assert ap.armed and ap.mode == GUIDED


def test_reposition_results_follow_arducopter(vehicle):
    v = vehicle()
    gcs = v.station()
    lat = int(HOME_LAT * 1e7)

    def reposition(flags, lat_e7, lon_e7, alt):
        msg = M.MAVLink_command_int_message(
            1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0, 0, lat_e7, lon_e7, alt
        )
        return gcs.ask(msg, "COMMAND_ACK").result

    assert reposition(0, lat, int(lon_of_y(1.0) * 1e7), 2.0) == DENIED  # not GUIDED, no change-mode flag
    assert reposition(1, lat, int(lon_of_y(1.0) * 1e7), 2.0) == FAILED  # may switch, but not flying
    _take_off(v, gcs)
    assert reposition(0, 0, 0, 2.0) == DENIED  # lat = lon = 0: ArduCopter's sanitize
    assert reposition(0, lat, int(lon_of_y(1.0) * 1e7), 0.0) == DENIED  # relative altitude 0: sanitize too
    assert reposition(0, lat + 1000, int(lon_of_y(1.0) * 1e7), 2.0) == DENIED  # 11 m north: off the plane
    assert reposition(0, lat, int(lon_of_y(30.0) * 1e7), 2.0) == FAILED  # outside the fence
    assert reposition(0, lat, int(lon_of_y(1.0) * 1e7), 2.5) == OK
    assert abs(v.v.ap.hold_y - 1.0) < 0.01 and v.v.ap.hold_z == 2.5
