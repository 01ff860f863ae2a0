"""The flight monitor and the flight report in-process: vehicle messages built with pymavlink, time injected."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.cli.report_text import format_fly_report
from groundstation.flight.fly import GAP_S, FlightFailed, FlightMonitor, FlightResult, estimate_flight_s
from groundstation.flight.log import FlightLog
from groundstation.flight.report import flight_report
from groundstation.learning.subgoals import Subgoal
from groundstation.mission.items import MissionOptions, subgoals_to_mission
from groundstation.wire.telemetry import VehicleState, decode, mode_name

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
AUTO = 3


def from_vehicle(msg, system: int = 1, component: int = 1):  # noqa: ANN001, ANN201
    """The message as a receiver sees it (packed by the vehicle, parsed back)."""
    packed = msg.pack(mavlink.MAVLink(None, srcSystem=system, srcComponent=component))
    return mavlink.MAVLink(None).parse_buffer(packed)[0]


def heartbeat(armed: bool, mode: int = AUTO):  # noqa: ANN201
    return from_vehicle(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, ARMED if armed else 1, mode, 4, 3
        )
    )


def position(t_s: float, y_m: float, z_m: float):  # noqa: ANN201
    return from_vehicle(mavlink.MAVLink_local_position_ned_message(int(t_s * 1000), 0, y_m, -z_m, 0, 0, 0))


def reached(seq: int):  # noqa: ANN201
    return from_vehicle(mavlink.MAVLink_mission_item_reached_message(seq))


@pytest.fixture
def mission():  # noqa: ANN201
    return subgoals_to_mission(
        [Subgoal(0.5, 1.0, 0.0, 1.0), Subgoal(-0.5, 1.5, 0.0, 1.0)], [0, 1], options=MissionOptions()
    )


def test_a_landing_is_done_only_when_the_last_item_is_reached_and_the_vehicle_disarmed(mission) -> None:  # noqa: ANN001
    monitor = FlightMonitor(mission, now=0.0)
    for seq in range(1, len(mission)):
        monitor.handle(reached(seq), 1.0)
    monitor.handle(heartbeat(armed=True), 1.0)
    assert not monitor.check(1.0)
    monitor.handle(heartbeat(armed=False), 1.1)
    assert monitor.check(1.1)


def test_silence_is_a_gap_when_packets_return_and_a_failure_after_the_link_timeout(mission) -> None:  # noqa: ANN001
    monitor = FlightMonitor(mission, now=10.0, link_timeout_s=8.0)
    assert monitor.handle(position(1.0, 0.0, 0.5), 10.1) is None
    gap = monitor.handle(position(1.1, 0.0, 0.6), 10.1 + GAP_S + 0.5)
    assert gap is not None and gap.duration_s == pytest.approx(GAP_S + 0.5) and gap.start_s == pytest.approx(0.1)
    assert gap.t_boot_s == pytest.approx(1.0)
    assert monitor.gaps == [gap]
    assert not monitor.check(20.0)  # 7.9 s of silence: still waiting
    with pytest.raises(FlightFailed, match=r"link lost: nothing from the vehicle for 8\.4 s \(link timeout 8 s\)"):
        monitor.check(20.5)


def test_disarm_in_the_air_fails_after_the_grace_and_errors_fail_at_once(mission) -> None:  # noqa: ANN001
    monitor = FlightMonitor(mission, now=0.0)
    monitor.handle(position(1.0, 0.0, 1.0), 0.1)  # airborne
    monitor.handle(heartbeat(armed=False), 0.2)
    assert not monitor.check(0.3)
    with pytest.raises(FlightFailed, match="vehicle disarmed at item 0/"):
        monitor.handle(heartbeat(armed=False), 3.0)
        monitor.check(3.0)
    other = FlightMonitor(mission, now=0.0)
    other.handle(
        from_vehicle(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_CRITICAL, b"Crash: motors", 0, 0)), 0.1
    )
    with pytest.raises(FlightFailed, match="vehicle: Crash: motors"):
        other.check(0.1)


def mission_current(seq: int, total: int):  # noqa: ANN201
    return from_vehicle(mavlink.MAVLink_mission_current_message(seq, total, mavlink.MISSION_STATE_ACTIVE, 1))


LOITER = 5


def test_a_mode_change_while_flying_the_mission_fails_at_once(mission) -> None:  # noqa: ANN001
    monitor = FlightMonitor(mission, now=0.0)
    monitor.handle(heartbeat(armed=True, mode=4), 0.0)  # GUIDED before the start: not a take-over
    assert not monitor.check(0.1)
    monitor.handle(heartbeat(armed=True), 0.2)  # AUTO
    monitor.handle(reached(1), 0.3)
    assert not monitor.check(0.3)
    monitor.handle(heartbeat(armed=True, mode=LOITER), 0.4)  # a pilot or another GCS
    with pytest.raises(FlightFailed, match=r"left AUTO / MISSION for LOITER at item .*: a pilot or another"):
        monitor.check(0.4)


def test_a_mission_of_another_length_on_the_vehicle_fails_at_once(mission) -> None:  # noqa: ANN001
    monitor = FlightMonitor(mission, now=0.0)
    monitor.handle(mission_current(1, len(mission) - 1), 0.1)  # ours: items after home
    monitor.handle(mission_current(2, 65535), 0.2)  # 65535 / 0: no mission / not sent, no verdict
    monitor.handle(mission_current(2, 0), 0.3)
    assert not monitor.check(0.3)
    monitor.handle(mission_current(1, len(mission) + 2), 0.4)
    with pytest.raises(
        FlightFailed,
        match=rf"mission changed at item 1/{len(mission) - 1}: it has "
        rf"{len(mission) + 2} items after home, ours {len(mission) - 1}",
    ):
        monitor.check(0.4)


def test_a_reboot_in_flight_is_named_as_one(mission) -> None:  # noqa: ANN001
    monitor = FlightMonitor(mission, now=0.0)
    monitor.handle(position(40.0, 0.0, 1.0), 0.1)
    monitor.handle(position(39.5, 0.0, 1.0), 0.2)  # a reordered packet: not a reboot
    monitor.handle(position(36.0, 0.0, 1.0), 0.2)  # nor one delayed 4 s of a sped-up vehicle's time
    assert not monitor.check(0.2)
    monitor.handle(position(2.5, 0.0, 0.0), 0.3)
    with pytest.raises(FlightFailed, match=r"rebooted at item 0/\d+ \(its boot time went from 40\.0 s to 2\.5 s\)"):
        monitor.check(0.3)


def test_the_vehicle_time_budget_counts_vehicle_time_not_wall_time(mission) -> None:  # noqa: ANN001
    budget = estimate_flight_s(mission)
    monitor = FlightMonitor(mission, now=0.0)
    monitor.handle(position(100.0, 0.0, 1.0), 0.0)
    monitor.handle(position(100.0 + budget - 1, 0.0, 1.0), 1000.0 - 1)
    monitor.last_rx = 1000.0
    assert not monitor.check(1000.0)  # wall time far beyond, vehicle time within
    monitor.handle(position(100.0 + budget + 1, 0.0, 1.0), 1000.1)
    with pytest.raises(FlightFailed, match="s of vehicle time"):
        monitor.check(1000.1)


def test_decoder_modes_come_from_pymavlinks_table_and_poses_are_planar() -> None:
    assert mode_name(mavlink.MAV_TYPE_QUADROTOR, 4) == "GUIDED" and mode_name(mavlink.MAV_TYPE_QUADROTOR, 9) == "LAND"
    assert mode_name(mavlink.MAV_TYPE_QUADROTOR, 99) == "mode 99"
    state = VehicleState()
    state.update(heartbeat(armed=True, mode=5))
    state.update(position(2.0, 0.25, 1.5))
    assert (state.armed, state.mode, state.position, state.t_boot_s) == (True, "LOITER", (0.25, 1.5), 2.0)
    gcs_heartbeat = from_vehicle(
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3), 255, 190
    )
    assert decode(gcs_heartbeat) is None  # a ground station's heartbeat says nothing about the vehicle
    q = [math.cos(0.3), math.sin(0.3), 0.0, 0.0]  # 0.6 rad roll about north
    mocap = decode(from_vehicle(mavlink.MAVLink_att_pos_mocap_message(5_000_000, q, 0.0, 0.5, -2.0)))
    assert (mocap.t_s, mocap.y_m, mocap.z_m) == (5.0, 0.5, 2.0) and mocap.theta_rad == pytest.approx(0.6)


def test_report_of_a_flight_that_did_not_complete(mission) -> None:  # noqa: ANN001
    result = FlightResult(
        mission=mission,
        home=mission.home,
        limits=None,
        upload=None,
        completed=False,
        failure="link lost: nothing from the vehicle for 30.2 s",
        events=["link back after 2.0 s"],
        log=FlightLog(),
    )
    report = flight_report(result, timing_s={"learn": 0.0, "connect": 0.1, "total": 1.0}, files={"tlog": "f.tlog"})
    out = report.as_json()
    assert out["completed"] is False and out["failure"].startswith("link lost") and out["all_reached"] is False
    assert out["events"] == ["link back after 2.0 s"] and len(out["waypoints"]) == len(mission) - 1
    text = format_fly_report(out)
    assert text.startswith("flight NOT completed")
    assert "why: link lost" in text and "event: link back after 2.0 s" in text
    assert text.count(" NO ") == len(mission) - 1


def with_trailing(mission, *commands: int):  # noqa: ANN001, ANN201
    """The mission with DO items appended after its last navigation item (a servo, a jump...)."""
    from groundstation.mission.items import Mission
    from vehicle_sim.protocol.mission_item import MissionItem

    last = mission.items[-1]
    extra = [
        MissionItem(len(mission) + i, last.frame, command, 0, 1, 1.0, 1.0, 0.0, 0.0, 0, 0, 0.0)
        for i, command in enumerate(commands)
    ]
    return Mission.from_items([*mission.items, *extra])


def test_a_do_item_after_the_landing_does_not_end_the_flight_when_it_runs(mission) -> None:  # noqa: ANN001
    ended = with_trailing(mission, mavlink.MAV_CMD_DO_SET_SERVO)
    monitor = FlightMonitor(ended, now=0.0)
    land_seq = len(mission) - 1
    assert monitor.end == mavlink.MAV_CMD_NAV_LAND and monitor.last_nav_seq == land_seq
    for seq in range(1, land_seq):
        monitor.handle(reached(seq), 1.0)
    monitor.handle(reached(land_seq + 1), 1.1)  # the servo runs as the landing starts, and is reported reached
    monitor.handle(heartbeat(armed=True), 1.2)
    assert not monitor.check(1.2)
    monitor.handle(heartbeat(armed=False), 1.3)  # disarmed on touchdown, but the landing's reached not yet in
    assert not monitor.check(1.3)
    monitor.handle(reached(land_seq), 1.4)
    assert monitor.check(1.4)


def test_a_jump_after_the_last_waypoint_ends_only_on_mission_complete(mission) -> None:  # noqa: ANN001
    hold = [item for item in mission.items if item.command != mavlink.MAV_CMD_NAV_LAND]
    from groundstation.mission.items import Mission

    looping = with_trailing(Mission.from_items(hold), mavlink.MAV_CMD_DO_JUMP)
    monitor = FlightMonitor(looping, now=0.0)
    monitor.handle(heartbeat(armed=True), 0.1)
    for seq in range(1, len(looping)):
        monitor.handle(reached(seq), 1.0)
    assert not monitor.check(1.0)  # round again
    complete = mavlink.MAVLink_mission_current_message(
        len(looping) - 1, len(looping) - 1, mavlink.MISSION_STATE_COMPLETE, 1
    )
    monitor.handle(from_vehicle(complete), 2.0)
    assert monitor.check(2.0)


def test_a_vehicle_left_disarmed_in_auto_by_an_earlier_mission_may_be_put_in_guided_to_start(mission) -> None:  # noqa: ANN001
    monitor = FlightMonitor(mission, now=0.0)
    monitor.handle(heartbeat(armed=False), 0.0)  # the last mission ended in AUTO, disarmed on the ground
    monitor.handle(heartbeat(armed=False, mode=4), 0.1)  # gcs fly: GUIDED ...
    monitor.handle(heartbeat(armed=True, mode=4), 0.2)  # ... armed ...
    assert not monitor.check(0.2)
    monitor.handle(heartbeat(armed=True), 0.3)  # ... AUTO: ours from here
    monitor.handle(heartbeat(armed=True, mode=4), 0.4)
    with pytest.raises(FlightFailed, match=r"left AUTO / MISSION for GUIDED"):
        monitor.check(0.4)


def test_mission_complete_waits_briefly_for_the_last_items_reached_so_the_report_has_it(mission) -> None:  # noqa: ANN001
    hold = [item for item in mission.items if item.command != mavlink.MAV_CMD_NAV_LAND]
    from groundstation.mission.items import Mission

    hovering = Mission.from_items(hold)
    last = len(hovering) - 1
    complete = from_vehicle(mavlink.MAVLink_mission_current_message(last, last, mavlink.MISSION_STATE_COMPLETE, 1))
    monitor = FlightMonitor(hovering, now=0.0)
    for seq in range(1, last):
        monitor.handle(reached(seq), 1.0)
    monitor.handle(complete, 2.0)  # COMPLETE overtakes the last MISSION_ITEM_REACHED
    assert not monitor.check(2.0) and not monitor.check(2.5)
    monitor.handle(reached(last), 2.6)
    assert monitor.check(2.6) and last in monitor.state.reached
    # a vehicle that never sends it: done a moment later all the same
    silent = FlightMonitor(hovering, now=0.0)
    silent.handle(complete, 1.0)
    assert not silent.check(1.5)
    assert silent.check(2.1)
