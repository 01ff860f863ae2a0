"""Mission upload/download/clear/set-current against the real SITL, and against a scripted spec peer that
exercises what the SITL does not do (legacy MISSION_REQUEST, repeated and older requests, a non-ArduPilot
autopilot that keeps home out of the mission)."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import pytest
from pymavlink import mavutil

from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mavlink.link import Link, mavlink
from groundstation.mission.items import Mission, MissionOptions, mission_differences, subgoals_to_mission
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.mission_item import CMD_NAV_ATTITUDE_TIME, MissionItem, float32


def flip_mission(n_extra: int = 0) -> Mission:
    goals = [
        Subgoal(-1.0, 1.0, 0.0, 0.3),
        Subgoal(1.0, 1.0, 0.0, 0.3),
        Subgoal(1.0, 2.0, math.pi, 0.2),
        Subgoal(-1.0, 2.0, -0.6, 0.2),
    ]
    goals += [Subgoal(-2 + 0.04 * i, 1.0 + 0.01 * i, 0.0, 0.01) for i in range(n_extra)]
    return subgoals_to_mission(goals, list(range(len(goals))), options=MissionOptions(cruise_speed_m_s=0.8))


def test_upload_is_verified_and_downloads_exactly(sitl) -> None:  # noqa: ANN001
    mission = flip_mission()
    assert any(i.command == CMD_NAV_ATTITUDE_TIME for i in mission.items)
    with Link.connect(sitl.url, timeout_s=20) as link:
        result = mc.upload(link, mission)
        assert (result.items, result.verified) == (len(mission), True)
        assert result.upload_s > 0
        got = mc.download(link).mission
        home = link.request_home()
    assert mission_differences(mission, got) == []
    for sent, back in zip(
        mission.items[1:], got.items[1:], strict=True
    ):  # the vehicle stores what we sent, bit for bit
        assert (back.x, back.y, back.frame, back.command) == (sent.x, sent.y, sent.frame, sent.command)
        assert (back.param1, back.param2, back.z) == (float32(sent.param1), float32(sent.param2), float32(sent.z))
    assert (got.items[0].lat_deg, got.items[0].lon_deg) == (home.lat_deg, home.lon_deg)  # seq 0: vehicle's home


def test_hundred_item_upload(sitl) -> None:  # noqa: ANN001
    mission = flip_mission(n_extra=90)
    assert len(mission) == 100
    with Link.connect(sitl.url, timeout_s=20) as link:
        result = mc.upload(link, mission)
    assert (result.items, result.verified) == (100, True)


def test_clear_leaves_only_home_and_a_new_upload_follows(sitl) -> None:  # noqa: ANN001
    with Link.connect(sitl.url, timeout_s=20) as link:
        mc.upload(link, flip_mission())
        mc.clear(link)
        assert len(mc.download(link).mission) == 1
        assert mc.upload(link, flip_mission()).verified


def test_refused_mission_keeps_the_previous_one(sitl) -> None:  # noqa: ANN001
    good = flip_mission()
    bad_items = list(good.items)
    bad_items[4] = MissionItem(4, 2, 3000, 0, 1, 3, 0, 0, 0, 0, 0, 0.0)  # DO_VTOL_TRANSITION: not a copter's
    with Link.connect(sitl.url, timeout_s=20) as link:
        mc.upload(link, good)
        with pytest.raises(mc.MissionRejectedByVehicle) as info:
            mc.upload(link, Mission(tuple(bad_items)))
        assert info.value.result == mavlink.MAV_MISSION_UNSUPPORTED
        assert "MAV_MISSION_UNSUPPORTED" in str(info.value) and "\n" not in str(info.value)
        assert mission_differences(good, mc.download(link).mission) == []


def test_set_current_is_reported_by_mission_current(sitl) -> None:  # noqa: ANN001
    with Link.connect(sitl.url, timeout_s=20) as link:
        mc.upload(link, flip_mission())
        with link.subscribe({"MISSION_CURRENT"}, predicate=lambda m: m.seq == 3) as sub:
            mc.set_current(link, 3)
            assert sub.get(20) is not None


# ------------------------------------------------------------------------------------------ scripted peer


class ScriptedVehicle:
    """A minimal spec-following MAVLink vehicle (autopilot GENERIC, sysid 7) serving one scripted upload.

    On MISSION_COUNT it asks for items with the *legacy* MISSION_REQUEST in the order `script` (repeats and
    older seqs included, as a vehicle re-requesting lost items does), then ACKs. It answers downloads with
    legacy MISSION_ITEM (float lat/lon), and HOME_POSITION requests.
    """

    def __init__(self, script: list[int], home: Home) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=7, source_component=1, dialect="ardupilotmega"
        )
        self.port = self.conn.port.getsockname()[1]
        self.script = script
        self.home = home
        self.received: dict[int, Any] = {}
        self.served_in_order: list[int] = []
        self.stored: list[Any] = []
        self.error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _recv(self, types: list[str], timeout_s: float = 3.0) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self._stop.is_set():
            msg = self.conn.recv_match(type=types, blocking=True, timeout=0.05)
            if msg is not None and msg.get_srcSystem() == 255:
                return msg
            self._heartbeat()
        return None

    def _heartbeat(self) -> None:
        if self.conn.clients:
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 3)

    def _run(self) -> None:
        mav = self.conn.mav
        while not self._stop.is_set():
            msg = self._recv(["MISSION_COUNT", "MISSION_REQUEST_LIST", "COMMAND_LONG"], 0.2)
            if msg is None:
                continue
            if msg.get_type() == "COMMAND_LONG":
                mav.command_ack_send(msg.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)
                if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == 242:
                    mav.home_position_send(
                        int(round(self.home.lat_deg * 1e7)),
                        int(round(self.home.lon_deg * 1e7)),
                        int(round(self.home.alt_m * 1000)),
                        0,
                        0,
                        0,
                        [1, 0, 0, 0],
                        0,
                        0,
                        0,
                    )
            elif msg.get_type() == "MISSION_COUNT":
                for seq in self.script:
                    mav.mission_request_send(255, 190, seq, 0)
                    item = self._recv(["MISSION_ITEM_INT"])
                    if item is None or item.seq != seq:
                        self.error = f"asked for {seq}, got {item}"
                        return
                    self.received[seq] = item
                    self.served_in_order.append(item.seq)
                self.stored = [self.received[s] for s in range(msg.count)]
                mav.mission_ack_send(255, 190, mavlink.MAV_MISSION_ACCEPTED, 0)
            else:
                mav.mission_count_send(255, 190, len(self.stored), 0)
                while True:
                    req = self._recv(["MISSION_REQUEST_INT", "MISSION_ACK"])
                    if req is None or req.get_type() == "MISSION_ACK":
                        break
                    it = self.stored[req.seq]
                    lat, lon = it.x / 1e7, it.y / 1e7
                    mav.mission_item_send(
                        255,
                        190,
                        it.seq,
                        it.frame,
                        it.command,
                        it.current,
                        it.autocontinue,
                        it.param1,
                        it.param2,
                        it.param3,
                        it.param4,
                        lat,
                        lon,
                        it.z,
                        0,
                    )

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


def test_serves_legacy_requests_for_any_seq_and_strips_home_for_non_ardupilot() -> None:
    mission = flip_mission()
    n = len(mission) - 1  # a GENERIC autopilot does not keep home in the mission
    script = [0, 0, 1, 2, 1, 3] + list(range(4, n))  # 0 twice, then an older seq re-requested
    peer = ScriptedVehicle(script, mission.home)
    try:
        with Link.connect(f"udpout:127.0.0.1:{peer.port}", timeout_s=10) as link:
            assert link.vehicle is not None and not link.vehicle.is_ardupilot
            result = mc.upload(link, mission, verify=False)
            assert peer.error is None
            assert peer.served_in_order == script
            assert result.items == n and result.resends == 2
            sent = [(i.seq, i.command, i.x, i.y, i.current) for i in peer.stored]
            assert sent == [(k, it.command, it.x, it.y, int(k == 0)) for k, it in enumerate(mission.items[1:])]
            got = mc.download(link).mission  # legacy MISSION_ITEM floats; home from HOME_POSITION
        assert (got.items[0].x, got.items[0].y) == (mission.items[0].x, mission.items[0].y)
        diffs = mission_differences(mission, got)
        # float32 lat/lon of legacy MISSION_ITEM cost up to ~1 m: only x/y may differ
        assert all(": x " in d or ": y " in d for d in diffs)
    finally:
        peer.close()


def test_a_do_jump_targets_the_same_item_on_a_vehicle_without_a_home_item() -> None:
    """PX4 keeps no home at seq 0: items go out renumbered from 0, and a DO_JUMP's target with them."""
    base = subgoals_to_mission([Subgoal(1.0, 1.0, 0.0, 1.0), Subgoal(-1.0, 1.5, 0.0, 1.0)], [0, 1])
    items = list(base.items)
    target = items[3]  # home, takeoff, waypoint, *waypoint*, land
    assert target.command == mavlink.MAV_CMD_NAV_WAYPOINT
    jump = MissionItem(
        0, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_JUMP, 0, 1, float(target.seq), 2.0, 0.0, 0.0, 0, 0, 0.0
    )
    mission = Mission.from_items(items[:-1] + [jump] + items[-1:])
    wire = mc._wire_items(mission, home_in_mission=False)
    wire_jump = next(i for i in wire if i.command == mavlink.MAV_CMD_DO_JUMP)
    assert wire[int(wire_jump.param1)] == target.renumbered(int(wire_jump.param1))
    assert mc._wire_items(mission, home_in_mission=True)[int(jump.param1)] == target
