"""The mission client's link-level calls, each branch once: upload (verified, unverified, the read-back that
differs, the final ACK lost, a vehicle with and without home in its mission, an ArduPilot INVALID_SEQUENCE
carried on), download (home from the mission or from HOME_POSITION, DO_JUMP targets shifted back), clear
(ACCEPTED, refused, unanswered, answers for another mission type or station), set-current (the command, its
refusal, the MISSION_SET_CURRENT fallback and its timeout), fence and rally (empty, read-back short or
different, items that are not a fence), the vehicle's fence limits from ArduPilot's or PX4's parameters, and
the transfer objects' remaining edges (timers, a MAVLink 1 ACK, a re-request that is progress).

The vehicle is a pymavlink peer on real loopback UDP serving uploads with the SITL's own
:class:`~vehicle_sim.mavlink.mission_server.MissionServer`; ``outgoing`` lets a test make it give back what a
vehicle might (an item stored otherwise, a lost ACK), so what is checked is what the client does with it."""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v10 import ardupilotmega as mavlink1

from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mavlink.link import CommandFailed, HomeUnavailable, Link, LinkTimeout
from groundstation.mission.items import Mission, MissionOptions, subgoals_to_mission
from groundstation.mission.stored import ardupilot_stored
from groundstation.mission.validate import ArenaLimits
from groundstation.wire.dialect import mavlink
from vehicle_sim.mavlink.mission_server import MissionServer
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, Home, deg_to_e7, global_from_offsets
from vehicle_sim.protocol.geofence import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    Circle,
    Fence,
    FenceItemsError,
    Polygon,
    RallyPoint,
    fence_items,
    parse_fence,
    parse_rally,
    rally_items,
)
from vehicle_sim.protocol.mission_item import MissionItem, float32, home_item

M = mavlink
FAST = {"timeout_s": 0.3, "item_timeout_s": 0.1, "retries": 1, "max_attempts": 3}
"""Short timers for the exchanges that are meant to time out (the outcome, not the time, is asserted)."""


class Peer:
    """A vehicle (sysid 1, compid 1) on loopback UDP: heartbeats as ``autopilot``/``mav_type``; uploads and,
    when it keeps home in its mission (``keeps_home``, ArduPilot), downloads are the SITL's MissionServer's;
    without home it serves downloads of what it stored as a spec vehicle (PX4) does, and answers a
    HOME_POSITION request. COMMAND_LONGs in ``commands`` get that result; MISSION_SET_CURRENT is answered with
    MISSION_CURRENT of ``current_reply(seq)`` (None: no answer); HOME_POSITION follows a request for it when
    ``answers_home`` (default: when it keeps no home in its mission); PARAM_REQUEST_READ for a name in ``params``
    gets its PARAM_VALUE. Every message it sends goes through ``outgoing`` (a list back: none, it, or more)."""

    def __init__(
        self,
        *,
        autopilot: int = M.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mav_type: int = M.MAV_TYPE_QUADROTOR,
        commands: dict[int, int] | None = None,
        current_reply: Callable[[int], int | None] = lambda seq: seq,
        params: dict[str, float] | None = None,
        outgoing: Callable[[Any], list[Any]] = lambda msg: [msg],
        may_clear: bool = True,
        stored: tuple[MissionItem, ...] = (),
        answers_home: bool | None = None,
    ) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=1, dialect="ardupilotmega"
        )
        self.autopilot, self.mav_type = autopilot, mav_type
        self.keeps_home = autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.answers_home = not self.keeps_home if answers_home is None else answers_home
        self.commands = commands or {}
        self.current_reply = current_reply
        self.params = params or {}
        self.outgoing = outgoing
        self.items: tuple[MissionItem, ...] = stored
        self.plans: dict[int, tuple[MissionItem, ...]] = {}
        self.received: list[Any] = []
        self.server = MissionServer(
            self._send,
            lambda: DEFAULT_HOME,
            lambda: self.items,
            lambda: 0,
            self._accept,
            lambda: may_clear,
            lambda text: None,
            other_items=lambda mt: self.plans.get(mt, ()),
            accept_other=self._accept_other,
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.conn.port.getsockname()[1]}"

    def _accept(self, items: tuple[MissionItem, ...], plan: int) -> None:
        self.items = items

    def _accept_other(self, mt: int, items: tuple[MissionItem, ...]) -> None:
        if items:
            (parse_fence if mt == MISSION_TYPE_FENCE else parse_rally)(items)  # raises for a set that is not one
        self.plans[mt] = items

    def _send(self, msg: Any, link: object = None) -> None:
        for out in self.outgoing(msg):
            self.conn.mav.send(out)

    def of_type(self, kind: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == kind]

    def _serve_without_home(self, msg: Any) -> bool:
        kind, mt = msg.get_type(), getattr(msg, "mission_type", 0)
        if self.keeps_home or mt != 0 or kind not in ("MISSION_REQUEST_LIST", "MISSION_REQUEST_INT"):
            return False
        if kind == "MISSION_REQUEST_LIST":
            self._send(M.MAVLink_mission_count_message(255, 190, len(self.items), 0))
        elif 0 <= msg.seq < len(self.items):
            self._send(self.items[msg.seq].to_message(255, 190))
        return True

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            if msg.command in self.commands:
                self._send(M.MAVLink_command_ack_message(msg.command, self.commands[msg.command], 0, 0, 255, 190))
            asks_home = msg.command == M.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == M.MAVLINK_MSG_ID_HOME_POSITION
            if asks_home and self.answers_home:
                self._send(
                    M.MAVLink_home_position_message(
                        deg_to_e7(DEFAULT_HOME.lat_deg),
                        deg_to_e7(DEFAULT_HOME.lon_deg),
                        round(DEFAULT_HOME.alt_m * 1000),
                        0,
                        0,
                        0,
                        [1, 0, 0, 0],
                        0,
                        0,
                        0,
                    )
                )
        elif kind == "MISSION_SET_CURRENT":
            seq = self.current_reply(msg.seq)
            if seq is not None:
                self._send(M.MAVLink_mission_current_message(seq))
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id
            if name in self.params:
                self._send(
                    M.MAVLink_param_value_message(name.encode(), self.params[name], M.MAV_PARAM_TYPE_REAL32, 1, 0)
                )
        elif not self._serve_without_home(msg):
            self.server.handle(msg, "gcs")

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.conn.clients and now >= next_hb:
                self.conn.mav.heartbeat_send(self.mav_type, self.autopilot, 0, 0, M.MAV_STATE_STANDBY)
                next_hb = now + 0.1
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            self.server.poll()
            if msg is None or msg.get_srcSystem() != 255 or msg.get_type() == "BAD_DATA":
                continue
            self.received.append(msg)
            self._handle(msg)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


@pytest.fixture
def vehicle() -> Iterator[Callable[..., tuple[Peer, Link]]]:
    """Factory: vehicle(**peer options) -> (the peer, a connected Link); both closed afterwards."""
    made: list[tuple[Peer, Link]] = []

    def make(**kwargs: Any) -> tuple[Peer, Link]:
        peer = Peer(**kwargs)
        try:
            link = Link.connect(peer.url, timeout_s=10)
        except BaseException:
            peer.close()
            raise
        made.append((peer, link))
        return peer, link

    yield make
    for peer, link in made:
        link.close()
        peer.close()


def mission(hold_s: float = 1.0, takeoff_alt_m: float | None = None) -> Mission:
    goals = [Subgoal(-1.0, 1.0, 0.0, 0.3), Subgoal(1.0, 1.5, 0.0, 0.3), Subgoal(0.5, 2.0, 0.0, 0.3)]
    return subgoals_to_mission(goals, [0, 1, 2], options=MissionOptions(hold_s=hold_s, takeoff_alt_m=takeoff_alt_m))


def on_wire(items: Any) -> tuple[MissionItem, ...]:
    """Items as they are after a trip over MAVLink (float32 params)."""
    names = ("param1", "param2", "param3", "param4", "z")
    return tuple(dataclasses.replace(it, **{n: float32(getattr(it, n)) for n in names}) for it in items)


def with_jump(m: Mission) -> Mission:
    """``m`` with a DO_JUMP to its seq 2 (the first waypoint) before the landing."""
    jump = MissionItem(0, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, 0, 1, 2.0, 1.0, 0.0, 0.0, 0, 0, 0.0)
    return Mission.from_items([*m.items[:-1], jump, m.items[-1]])


def mission_items_out(msg: Any, change: Callable[[MissionItem], MissionItem]) -> list[Any]:
    """A MISSION_ITEM_INT of the mission as ``change`` makes it; anything else as it is."""
    if msg.get_type() != "MISSION_ITEM_INT" or msg.seq == 0:
        return [msg]
    return [change(MissionItem.from_message(msg)).to_message(msg.target_system, msg.target_component)]


def ll(north_m: float, east_m: float) -> tuple[float, float]:
    lat, lon = global_from_offsets(north_m, east_m, DEFAULT_HOME)
    return deg_to_e7(float(lat)) / 1e7, deg_to_e7(float(lon)) / 1e7


FENCE = Fence((Polygon((ll(-1, -2), ll(-1, 8), ll(1, 8), ll(1, -2)), True),), (Circle(*ll(0, 0), 9.0, True),))
RALLY = (RallyPoint(*ll(0.0, -1.5), 2.0), RallyPoint(*ll(0.0, 1.5), 3.0))


# ---------------------------------------------------------------------------------------------- upload


def test_an_ardupilot_upload_sends_home_too_and_is_verified(vehicle):
    peer, link = vehicle()
    m = mission()
    result = mc.upload(link, m)
    assert peer.items == on_wire(m.items)  # seq 0 (home) included, as ArduPilot keeps it
    assert (result.items, result.verified, result.resends, result.vehicle_changes) == (len(m), True, 0, ())
    assert result.upload_s > 0 and result.verify_s > 0
    assert len(peer.of_type("MISSION_REQUEST_LIST")) == 1


def test_an_unverified_upload_reads_nothing_back(vehicle):
    peer, link = vehicle()
    m = mission()
    result = mc.upload(link, m, verify=False)
    assert (result.items, result.verified, result.verify_s, result.vehicle_changes) == (len(m), False, 0.0, ())
    assert peer.items == on_wire(m.items) and peer.of_type("MISSION_REQUEST_LIST") == []


def test_a_mission_without_home_is_refused_before_anything_is_sent(vehicle):
    peer, link = vehicle()
    with pytest.raises(mc.MissionTransferError, match="^refusing to upload a mission without a home item$"):
        mc.upload(link, Mission(()))
    assert peer.of_type("MISSION_COUNT") == []


def test_what_ardupilot_keeps_rounded_is_accepted_and_reported(vehicle):
    peer, link = vehicle(outgoing=lambda msg: mission_items_out(msg, ardupilot_stored))
    result = mc.upload(link, mission(hold_s=0.5, takeoff_alt_m=1.234))
    assert result.verified
    assert result.vehicle_changes == (
        "seq 1 (MAV_CMD_NAV_TAKEOFF): z 1.234 -> 1.23",  # whole centimetres
        "seq 2 (MAV_CMD_NAV_WAYPOINT): param1 0.5 -> 0, param2 0.15 -> 0",
        "seq 3 (MAV_CMD_NAV_WAYPOINT): param1 0.5 -> 0, param2 0.15 -> 0",
        "seq 4 (MAV_CMD_NAV_WAYPOINT): param1 0.5 -> 0, param2 0.15 -> 0",
        "seq 5 (MAV_CMD_NAV_LAND): param4 0 -> 1",  # ArduPilot's direction flag: +1 for anything >= 0
    )


def test_a_non_ardupilot_vehicle_is_compared_without_the_ardupilot_storage_model(vehicle):
    peer, link = vehicle(autopilot=M.MAV_AUTOPILOT_PX4, outgoing=lambda msg: mission_items_out(msg, ardupilot_stored))
    with pytest.raises(mc.MissionVerifyError, match="param1 0.5 != 0.0"):
        mc.upload(link, mission(hold_s=0.5))


def test_a_read_back_that_differs_is_a_verify_error_naming_the_first_three(vehicle):
    peer, link = vehicle(outgoing=lambda msg: mission_items_out(msg, lambda it: dataclasses.replace(it, x=it.x + 1)))
    m = mission()
    with pytest.raises(mc.MissionVerifyError) as info:
        mc.upload(link, m)
    x = m.items[1].x
    assert str(info.value) == (
        "uploaded mission differs on read-back: "
        f"seq 1 (MAV_CMD_NAV_TAKEOFF): x {x} != {x + 1}; seq 2 (MAV_CMD_NAV_WAYPOINT): x {x} != {x + 1}; "
        f"seq 3 (MAV_CMD_NAV_WAYPOINT): x {x} != {x + 1}; and 2 more"
    )


def test_exactly_three_differences_have_no_tail(vehicle):
    peer, link = vehicle(
        outgoing=lambda msg: mission_items_out(
            msg, lambda it: dataclasses.replace(it, z=it.z + 1) if it.command == M.MAV_CMD_NAV_WAYPOINT else it
        )
    )
    with pytest.raises(mc.MissionVerifyError) as info:
        mc.upload(link, mission())
    assert str(info.value).count("seq ") == 3 and "more" not in str(info.value)


def test_four_differences_name_three_and_one_more(vehicle):
    peer, link = vehicle(
        outgoing=lambda msg: mission_items_out(
            msg, lambda it: dataclasses.replace(it, z=it.z + 1) if it.command != M.MAV_CMD_NAV_LAND else it
        )
    )
    with pytest.raises(mc.MissionVerifyError) as info:
        mc.upload(link, mission())
    assert str(info.value).count("seq ") == 3 and str(info.value).endswith("; and 1 more")


def drop_final_ack(times: int) -> Callable[[Any], list[Any]]:
    """The vehicle's ACCEPTED to an upload lost ``times`` times."""
    left = [times]

    def outgoing(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_ACK" and msg.type == M.MAV_MISSION_ACCEPTED and left[0] > 0:
            left[0] -= 1
            return []
        return [msg]

    return outgoing


def test_a_lost_final_ack_is_settled_by_the_read_back(vehicle):
    peer, link = vehicle(outgoing=drop_final_ack(99))
    m = mission()
    result = mc.upload(link, m, **FAST)
    assert result.verified and peer.items == on_wire(m.items)
    assert result.resends == FAST["max_attempts"] - 1  # the last item sent again, answered by no ACK either


def test_a_lost_final_ack_and_a_read_back_that_differs_says_so(vehicle):
    def outgoing(msg: Any) -> list[Any]:
        out = drop_final_ack(99)(msg) if msg.get_type() == "MISSION_ACK" else [msg]
        return [o for m in out for o in mission_items_out(m, lambda it: dataclasses.replace(it, y=it.y + 1))]

    peer, link = vehicle(outgoing=outgoing)
    with pytest.raises(mc.MissionVerifyError, match=r"^uploaded mission differs on read-back \(final MISSION_ACK"):
        mc.upload(link, mission(), **FAST)


def test_a_lost_final_ack_without_verification_is_final_ack_lost(vehicle):
    peer, link = vehicle(outgoing=drop_final_ack(99))
    with pytest.raises(mc.FinalAckLost) as info:
        mc.upload(link, mission(), verify=False, **FAST)
    assert info.value.resends == FAST["max_attempts"] - 1 and info.value.elapsed_s > 0


def test_a_vehicle_without_home_in_its_mission_gets_it_renumbered_and_the_jump_shifted(vehicle):
    peer, link = vehicle(autopilot=M.MAV_AUTOPILOT_PX4)
    m = with_jump(mission())
    result = mc.upload(link, m)
    assert result.items == len(m) - 1 and result.verified
    assert [i.seq for i in peer.items] == list(range(len(m) - 1))
    assert [i.current for i in peer.items] == [1] + [0] * (len(m) - 2)
    assert [(i.command, i.x, i.y) for i in peer.items] == [(i.command, i.x, i.y) for i in m.items[1:]]
    others = [i.params for i in peer.items if i.command != M.MAV_CMD_DO_JUMP]
    assert others == [i.params for i in on_wire(m.items[1:]) if i.command != M.MAV_CMD_DO_JUMP]  # only jumps move
    jump = next(i for i in peer.items if i.command == M.MAV_CMD_DO_JUMP)
    assert jump.param1 == 1.0  # mission seq 2 is the vehicle's seq 1
    got = mc.download(link).mission  # home from HOME_POSITION, the jump shifted back
    assert got.items[0] == home_item(DEFAULT_HOME)
    assert next(i for i in got.items if i.command == M.MAV_CMD_DO_JUMP).param1 == 2.0
    assert [(i.command, i.x, i.y) for i in got.items[1:]] == [(i.command, i.x, i.y) for i in m.items[1:]]


def test_home_in_mission_overrides_what_the_autopilot_suggests(vehicle):
    peer, link = vehicle(autopilot=M.MAV_AUTOPILOT_PX4)
    m = mission()
    assert mc.upload(link, m, verify=False, home_in_mission=True).items == len(m)
    assert peer.items == on_wire(m.items)
    ardu, ardu_link = vehicle()
    assert mc.upload(ardu_link, m, verify=False, home_in_mission=False).items == len(m) - 1
    assert [i.command for i in ardu.items] == [i.command for i in m.items[1:]]
    assert mc.download(ardu_link, home_in_mission=True).mission.items[0].x == deg_to_e7(DEFAULT_HOME.lat_deg)


def test_a_home_only_mission_to_a_vehicle_without_home_is_an_empty_upload(vehicle):
    peer, link = vehicle(autopilot=M.MAV_AUTOPILOT_PX4, stored=tuple(mission().items[1:]))
    result = mc.upload(link, Mission((home_item(DEFAULT_HOME),)))
    assert (result.items, result.verified) == (0, True) and peer.items == ()
    (count,) = peer.of_type("MISSION_COUNT")
    assert (count.count, count.mission_type) == (0, 0)


def test_a_home_only_mission_to_ardupilot_is_one_item(vehicle):
    peer, link = vehicle()
    result = mc.upload(link, Mission((home_item(DEFAULT_HOME),)))
    assert (result.items, result.verified) == (1, True)
    (count,) = peer.of_type("MISSION_COUNT")
    assert (count.count, count.mission_type) == (1, 0)


def invalid_sequence_once() -> Callable[[Any], list[Any]]:
    """Before its request for item 2, the vehicle NACKs INVALID_SEQUENCE once (ArduPilot on a noisy link)."""
    done = [False]

    def outgoing(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_REQUEST_INT" and msg.seq == 2 and not done[0]:
            done[0] = True
            return [M.MAVLink_mission_ack_message(255, 190, M.MAV_MISSION_INVALID_SEQUENCE, 0), msg]
        return [msg]

    return outgoing


def test_ardupilot_invalid_sequence_is_carried_on_other_vehicles_fail(vehicle):
    peer, link = vehicle(outgoing=invalid_sequence_once())
    assert mc.upload(link, mission()).verified
    other, other_link = vehicle(autopilot=M.MAV_AUTOPILOT_PX4, outgoing=invalid_sequence_once())
    with pytest.raises(mc.MissionRejectedByVehicle) as info:
        mc.upload(other_link, mission())
    assert info.value.result == M.MAV_MISSION_INVALID_SEQUENCE
    assert (
        str(info.value) == "vehicle rejected the mission at item 1 (MAV_CMD_NAV_WAYPOINT): MAV_MISSION_INVALID_SEQUENCE"
    )


def test_a_vehicle_asking_with_the_legacy_mission_request_is_served(vehicle):
    def legacy(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_REQUEST_INT":
            return [M.MAVLink_mission_request_message(msg.target_system, msg.target_component, msg.seq, 0)]
        return [msg]

    peer, link = vehicle(outgoing=legacy)
    m = mission()
    assert mc.upload(link, m, verify=False).items == len(m) and peer.items == on_wire(m.items)


def test_upload_items_reports_time_and_resends(vehicle):
    peer, link = vehicle()
    upload_s, resends = mc.upload_items(link, list(mission().items))
    assert upload_s > 0 and resends == 0


def test_storage_model_follows_the_autopilot_and_the_airframe(vehicle):
    _, quad = vehicle()
    _, plane = vehicle(mav_type=M.MAV_TYPE_FIXED_WING)
    _, px4 = vehicle(autopilot=M.MAV_AUTOPILOT_PX4, mav_type=M.MAV_TYPE_FIXED_WING)
    assert mc.storage_model(quad) == {"ardupilot": True, "fixed_wing": False}
    assert mc.storage_model(plane) == {"ardupilot": True, "fixed_wing": True}
    assert mc.storage_model(px4) == {"ardupilot": False, "fixed_wing": False}


def test_run_transfer_refuses_a_transfer_made_for_other_ids(vehicle):
    peer, link = vehicle()
    transfer = mc.DownloadTransfer((1, 1), (254, 190))
    with pytest.raises(ValueError, match=r"^transfer made for \(254, 190\), link is \(255, 190\)$"):
        mc.run_transfer(link, transfer)


# ---------------------------------------------------------------------------------------------- download


def test_an_ardupilot_download_is_its_items_with_its_home(vehicle):
    m = mission()
    peer, link = vehicle(stored=m.items)
    got = mc.download(link)
    assert got.mission.items == on_wire(m.items) and got.download_s > 0
    assert not any(c.command == M.MAV_CMD_REQUEST_MESSAGE for c in peer.of_type("COMMAND_LONG"))


def test_a_download_from_a_vehicle_without_home_uses_the_home_given(vehicle):
    m = mission()
    peer, link = vehicle(autopilot=M.MAV_AUTOPILOT_PX4, stored=tuple(mc._wire_items(m, False)))
    elsewhere = Home(10.0, 20.0, 30.0)
    got = mc.download(link, home=elsewhere).mission
    assert got.items[0] == home_item(elsewhere) and len(got) == len(m)
    assert peer.of_type("COMMAND_LONG") == []  # the home given: none asked for


def test_a_download_answered_with_legacy_float_items_is_read(vehicle):
    def legacy(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_ITEM_INT":
            return [MissionItem.from_message(msg).to_float_message(msg.target_system, msg.target_component)]
        return [msg]

    m = mission()
    peer, link = vehicle(stored=m.items, outgoing=legacy)
    got = mc.download(link).mission
    assert [i.command for i in got.items] == [i.command for i in m.items]
    assert all(
        abs(a.x - b.x) < 100 and abs(a.y - b.y) < 100 for a, b in zip(got.items, m.items, strict=True)
    )  # float32 degrees


def test_a_vehicle_refusing_every_download_is_a_rejection_not_a_timeout(vehicle):
    def busy(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_COUNT":
            return [M.MAVLink_mission_ack_message(255, 190, M.MAV_MISSION_DENIED, msg.mission_type)]
        return [msg]

    peer, link = vehicle(outgoing=busy)
    with pytest.raises(mc.MissionRejectedByVehicle) as info:
        mc.download(link, **FAST)
    assert str(info.value) == "mission download refused by the vehicle: MAV_MISSION_DENIED"
    assert len(peer.of_type("MISSION_REQUEST_LIST")) == FAST["retries"] + 1


def test_download_items_of_another_mission_type(vehicle):
    peer, link = vehicle()
    peer.plans[MISSION_TYPE_RALLY] = rally_items(RALLY)
    items, seconds = mc.download_items(link, mission_type=MISSION_TYPE_RALLY)
    assert tuple(items) == on_wire(rally_items(RALLY)) and seconds > 0


# ---------------------------------------------------------------------------------------------- clear


def test_clear_waits_for_the_accept(vehicle):
    peer, link = vehicle(stored=mission().items)
    mc.clear(link)
    assert peer.items == () and len(peer.of_type("MISSION_CLEAR_ALL")) == 1


def test_a_refused_clear_names_the_result(vehicle):
    peer, link = vehicle(stored=mission().items, may_clear=False)
    with pytest.raises(mc.MissionRejectedByVehicle) as info:
        mc.clear(link)
    assert str(info.value) == "mission clear refused by the vehicle: MAV_MISSION_DENIED"
    assert info.value.result == M.MAV_MISSION_DENIED and peer.items == mission().items


@pytest.mark.parametrize(
    "answer",
    [
        lambda msg: [],  # no answer at all
        lambda msg: [M.MAVLink_mission_ack_message(255, 190, msg.type, MISSION_TYPE_FENCE)],  # another type's
        lambda msg: [M.MAVLink_mission_ack_message(254, 190, msg.type, msg.mission_type)],  # another station's
        lambda msg: [M.MAVLink_mission_ack_message(255, 191, msg.type, msg.mission_type)],
    ],
)
def test_a_clear_with_no_ack_for_us_fails_after_exactly_the_retry_budget(vehicle, answer):
    peer, link = vehicle(outgoing=lambda msg: answer(msg) if msg.get_type() == "MISSION_ACK" else [msg])
    with pytest.raises(mc.MissionTransferError) as info:
        mc.clear(link, timeout_s=0.2, retries=2)
    assert str(info.value) == "mission clear: no MISSION_ACK after 3 MISSION_CLEAR_ALLs"
    assert len(peer.of_type("MISSION_CLEAR_ALL")) == 3  # heartbeats kept coming: still retries + 1, no more


def test_clear_of_a_fence_sends_its_type(vehicle):
    peer, link = vehicle()
    peer.plans[MISSION_TYPE_FENCE] = fence_items(FENCE)
    mc.clear(link, mission_type=MISSION_TYPE_FENCE)
    assert peer.plans[MISSION_TYPE_FENCE] == () and peer.of_type("MISSION_CLEAR_ALL")[0].mission_type == 1


# ---------------------------------------------------------------------------------------------- set current


def test_set_current_by_command(vehicle):
    peer, link = vehicle(commands={M.MAV_CMD_DO_SET_MISSION_CURRENT: M.MAV_RESULT_ACCEPTED})
    mc.set_current(link, 3)
    (cmd,) = [c for c in peer.of_type("COMMAND_LONG") if c.command == M.MAV_CMD_DO_SET_MISSION_CURRENT]
    assert cmd.param1 == 3.0 and peer.of_type("MISSION_SET_CURRENT") == []


def test_a_refused_set_current_is_raised_not_retried_another_way(vehicle):
    peer, link = vehicle(commands={M.MAV_CMD_DO_SET_MISSION_CURRENT: M.MAV_RESULT_DENIED})
    with pytest.raises(CommandFailed) as info:
        mc.set_current(link, 3)
    assert info.value.result == M.MAV_RESULT_DENIED and peer.of_type("MISSION_SET_CURRENT") == []


def test_set_current_falls_back_to_mission_set_current_when_unsupported(vehicle):
    peer, link = vehicle(commands={M.MAV_CMD_DO_SET_MISSION_CURRENT: M.MAV_RESULT_UNSUPPORTED})
    mc.set_current(link, 4, timeout_s=0.3, retries=1)
    (msg,) = peer.of_type("MISSION_SET_CURRENT")
    assert (msg.seq, msg.target_system, msg.target_component) == (4, 1, 1)


def test_the_fallback_waits_for_the_seq_asked_for(vehicle):
    peer, link = vehicle(
        commands={M.MAV_CMD_DO_SET_MISSION_CURRENT: M.MAV_RESULT_UNSUPPORTED}, current_reply=lambda seq: seq - 1
    )
    with pytest.raises(LinkTimeout, match="^MISSION_SET_CURRENT 4: no MISSION_CURRENT with seq 4$"):
        mc.set_current(link, 4, timeout_s=0.2, retries=1)
    assert len(peer.of_type("MISSION_SET_CURRENT")) == 2


# ---------------------------------------------------------------------------------------------- fence and rally


def test_fence_and_rally_upload_verified_and_downloaded(vehicle):
    peer, link = vehicle()
    up = mc.upload_fence(link, FENCE)
    assert (up.items, up.verified, up.resends) == (len(fence_items(FENCE)), True, 0) and up.verify_s > 0
    assert peer.plans[MISSION_TYPE_FENCE] == on_wire(fence_items(FENCE))
    assert mc.download_fence(link) == FENCE
    up = mc.upload_rally(link, RALLY)
    assert (up.items, up.verified) == (2, True) and peer.plans[MISSION_TYPE_RALLY] == on_wire(rally_items(RALLY))
    assert mc.download_rally(link) == RALLY
    assert mc.download_rally(link, home_alt_m=5.0) == parse_rally(rally_items(RALLY), 5.0)


def test_plan_items_are_renumbered_and_typed_before_they_go(vehicle):
    peer, link = vehicle()
    loose = [dataclasses.replace(it, seq=9, mission_type=0) for it in rally_items(RALLY)]
    mc.upload_plan_items(link, loose, MISSION_TYPE_RALLY, verify=False)
    assert peer.plans[MISSION_TYPE_RALLY] == on_wire(rally_items(RALLY))
    assert mc.upload_plan_items(link, loose, MISSION_TYPE_RALLY).verified  # read back unless told not to


def test_an_amsl_rally_point_is_above_home_by_the_home_altitude_given(vehicle):
    peer, link = vehicle()
    lat, lon = ll(0.0, 2.0)
    amsl = MissionItem(
        0,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_CMD_NAV_RALLY_POINT,
        0,
        1,
        0,
        0,
        0,
        0,
        deg_to_e7(lat),
        deg_to_e7(lon),
        12.0,
        MISSION_TYPE_RALLY,
    )
    peer.plans[MISSION_TYPE_RALLY] = (amsl,)
    assert mc.download_rally(link) == (RallyPoint(lat, lon, 12.0),)  # no home altitude: 0
    assert mc.download_rally(link, home_alt_m=10.0) == (RallyPoint(lat, lon, 2.0),)


def test_no_fence_clears_the_vehicles(vehicle):
    peer, link = vehicle()
    peer.plans[MISSION_TYPE_FENCE] = fence_items(FENCE)
    result = mc.upload_fence(link, Fence((), ()))
    assert (result.items, result.upload_s, result.resends, result.verified) == (0, 0.0, 0, True)
    assert peer.plans[MISSION_TYPE_FENCE] == () and peer.of_type("MISSION_COUNT") == []
    assert peer.of_type("MISSION_CLEAR_ALL")[0].mission_type == MISSION_TYPE_FENCE
    assert mc.upload_rally(link, (), verify=False) == mc.UploadResult(0, 0.0, False, 0)


def test_an_unverified_fence_upload_reads_nothing_back(vehicle):
    peer, link = vehicle()
    result = mc.upload_fence(link, FENCE, verify=False)
    assert (result.verified, result.verify_s) == (False, 0.0) and peer.of_type("MISSION_REQUEST_LIST") == []


def test_a_fence_read_back_short_names_both_counts(vehicle):
    def short(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_COUNT" and msg.mission_type == MISSION_TYPE_FENCE:
            return [M.MAVLink_mission_count_message(255, 190, msg.count - 1, msg.mission_type)]
        return [msg]

    peer, link = vehicle(outgoing=short)
    with pytest.raises(mc.MissionVerifyError, match="^uploaded fence differs on read-back: 5 items sent, 4 stored$"):
        mc.upload_fence(link, FENCE)


@pytest.mark.parametrize(
    "change",
    [
        lambda it: dataclasses.replace(it, x=it.x + 1),
        lambda it: dataclasses.replace(it, y=it.y - 1),
        lambda it: dataclasses.replace(it, z=it.z + 0.5),
        lambda it: dataclasses.replace(it, param1=it.param1 + 1),
        lambda it: dataclasses.replace(it, param4=1.0),
    ],
)
def test_a_rally_point_read_back_otherwise_names_it(vehicle, change):
    def outgoing(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_ITEM_INT" and msg.mission_type == MISSION_TYPE_RALLY and msg.seq == 1:
            return [change(MissionItem.from_message(msg)).to_message(255, 190)]
        return [msg]

    peer, link = vehicle(outgoing=outgoing)
    with pytest.raises(mc.MissionVerifyError) as info:
        mc.upload_rally(link, RALLY)
    assert str(info.value) == "uploaded rally differs on read-back at item 1 (MAV_CMD_NAV_RALLY_POINT)"


def test_a_fence_read_back_as_float32_matches(vehicle):
    peer, link = vehicle()
    odd = Fence((), (Circle(*ll(0, 0), 9.1, True),))  # 9.1 is not a float32
    assert mc.upload_fence(link, odd).verified


def test_stored_items_that_are_not_a_fence_or_rally_points_are_one_line(vehicle):
    peer, link = vehicle()
    broken = fence_items(FENCE)[:3]  # a polygon cut short
    with pytest.raises(FenceItemsError):
        parse_fence(broken)
    peer.plans[MISSION_TYPE_FENCE] = broken
    with pytest.raises(mc.MissionTransferError, match="^the vehicle's fence items are not a fence: "):
        mc.download_fence(link)
    peer.plans[MISSION_TYPE_RALLY] = tuple(dataclasses.replace(it, mission_type=MISSION_TYPE_RALLY) for it in broken)
    with pytest.raises(mc.MissionTransferError, match="^the vehicle's rally items are not rally points: "):
        mc.download_rally(link)


# ---------------------------------------------------------------------------------------------- limits


def test_the_vehicles_ardupilot_fence_parameters_are_its_limits(vehicle):
    params = {"FENCE_ENABLE": 1.0, "FENCE_TYPE": 3.0, "FENCE_RADIUS": 40.0, "FENCE_ALT_MAX": 6.0}
    peer, link = vehicle(params=params)
    fallback = ArenaLimits()
    got = mc.read_vehicle_limits(link, fallback, timeout_s=0.05)
    assert got == ArenaLimits.from_params(params, fallback)
    assert (got.fence_radius_m, got.alt_max_m) == (40.0, 6.0)
    asked = [m.param_id for m in peer.of_type("PARAM_REQUEST_READ")]
    assert set(asked) == {"FENCE_ENABLE", "FENCE_TYPE", "FENCE_RADIUS", "FENCE_ALT_MAX", "FENCE_ALT_MIN"}
    assert asked.count("FENCE_ALT_MIN") == 3  # unknown to it: asked 3 times, then left to the fallback


@pytest.mark.parametrize(
    "params", [{"FENCE_TYPE": 1.0, "FENCE_ALT_MAX": 6.0, "FENCE_RADIUS": 40.0}, {"FENCE_ENABLE": 0.0}]
)
def test_each_ardupilot_fence_parameter_is_read(vehicle, params):
    peer, link = vehicle(params=params)
    fallback = ArenaLimits(fence_radius_m=11.0, alt_max_m=3.0)
    got = mc.read_vehicle_limits(link, fallback, timeout_s=0.03)
    assert got == ArenaLimits.from_params(params, fallback) and got != fallback


def test_a_px4_vehicle_is_asked_for_its_gf_parameters(vehicle):
    params = {"GF_ACTION": 1.0, "GF_MAX_HOR_DIST": 30.0, "GF_MAX_VER_DIST": 8.0, "FENCE_RADIUS": 99.0}
    peer, link = vehicle(autopilot=M.MAV_AUTOPILOT_PX4, params=params)
    got = mc.read_vehicle_limits(link, ArenaLimits(), timeout_s=0.1)
    assert (got.fence_radius_m, got.alt_max_m, got.radius_param) == (30.0, 8.0, "GF_MAX_HOR_DIST")
    assert {m.param_id for m in peer.of_type("PARAM_REQUEST_READ")} == {
        "GF_ACTION",
        "GF_MAX_HOR_DIST",
        "GF_MAX_VER_DIST",
    }


def test_a_vehicle_that_reports_no_fence_gets_the_fallback(vehicle):
    peer, link = vehicle()
    fallback = ArenaLimits(fence_radius_m=11.0, alt_max_m=3.0)
    assert mc.read_vehicle_limits(link, fallback, timeout_s=0.02) == fallback


# ---------------------------------------------------------------------------------------------- home


def test_home_from_home_position_else_from_item_0_of_an_ardupilot_mission(vehicle):
    quiet = {"timeout_s": 0.1, "retries": 0, "stream_wait_s": 0.1}
    _, generic = vehicle(autopilot=M.MAV_AUTOPILOT_GENERIC)
    home = mc.vehicle_home(generic, **quiet)
    assert (home.lat_deg, home.lon_deg, home.alt_m) == (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
    peer, link = vehicle(commands={M.MAV_CMD_REQUEST_MESSAGE: M.MAV_RESULT_UNSUPPORTED})
    # no HOME_POSITION from this ArduPilot: item 0 of its mission, the live home as its MissionServer serves it
    got = mc.vehicle_home(link, **quiet)
    assert (got.lat_deg, got.lon_deg) == (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg)
    assert got.alt_m == float32(DEFAULT_HOME.alt_m)
    assert len(peer.of_type("MISSION_REQUEST_LIST")) == 1


@pytest.mark.parametrize(
    "item0, why",
    [
        (dataclasses.replace(home_item(DEFAULT_HOME), x=0, y=0), "no position"),
        (dataclasses.replace(home_item(DEFAULT_HOME), x=950_000_000), "latitude out of range"),
        (dataclasses.replace(home_item(DEFAULT_HOME), command=M.MAV_CMD_DO_CHANGE_SPEED), "no location"),
    ],
)
def test_an_item_0_that_is_no_home_is_named(vehicle, item0, why):
    def outgoing(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 0:
            return [item0.to_message(255, 190)]
        return [msg]

    peer, link = vehicle(commands={M.MAV_CMD_REQUEST_MESSAGE: M.MAV_RESULT_UNSUPPORTED}, outgoing=outgoing)
    with pytest.raises(HomeUnavailable, match="; and item 0 of its mission is not a home position$"):
        mc.vehicle_home(link, timeout_s=0.1, retries=0, stream_wait_s=0.1)


def test_no_home_from_a_non_ardupilot_vehicle_says_why_not_its_mission(vehicle):
    peer, link = vehicle(
        autopilot=M.MAV_AUTOPILOT_GENERIC, answers_home=False, commands={M.MAV_CMD_REQUEST_MESSAGE: M.MAV_RESULT_DENIED}
    )
    with pytest.raises(HomeUnavailable, match=r"; and the vehicle keeps no home in its mission \(not ArduPilot\)$"):
        mc.vehicle_home(link, timeout_s=0.1, retries=0, stream_wait_s=0.1)
    assert peer.of_type("MISSION_REQUEST_LIST") == []


# ---------------------------------------------------------------------------------------------- transfer edges

GCS, VEH = (255, 190), (1, 1)
CFG = mc.TransferConfig(timeout_s=1.5, item_timeout_s=0.25, retries=5, max_attempts=20)


def test_the_config_defaults_are_the_specs():
    assert mc.TransferConfig() == mc.TransferConfig(1.5, 0.25, 5, 20)
    assert (mc.ITEM_TIMEOUT_S, mc.MAX_ATTEMPTS) == (0.25, 20)
    t = mc.DownloadTransfer(VEH, GCS)
    assert (t.state, t.deadline_s, t.started_s, t.finished_s, t.error) == (
        mc.TransferState.STARTING,
        math.inf,
        0.0,
        0.0,
        None,
    )


def test_a_mavlink1_ack_without_mission_type_is_of_the_mission():
    ack = mavlink1.MAVLink_mission_ack_message(255, 190, M.MAV_MISSION_NO_SPACE)
    assert not hasattr(ack, "mission_type")
    t = mc.UploadTransfer(mc._wire_items(mission(), True), VEH, GCS, config=CFG)
    t.start(0.0)
    t.on_message(ack, 0.1)
    assert t.state is mc.TransferState.FAILED and t.error.result == M.MAV_MISSION_NO_SPACE
    fence = mc.UploadTransfer(list(fence_items(FENCE)), VEH, GCS, mission_type=MISSION_TYPE_FENCE, config=CFG)
    fence.start(0.0)
    assert fence.on_message(ack, 0.1) == [] and fence.state is mc.TransferState.STARTING


def test_upload_timers_count_and_item_deadlines():
    t = mc.UploadTransfer(mc._wire_items(mission(), True), VEH, GCS, config=CFG)
    t.start(10.0)
    assert t.deadline_s == 11.5 and t.count == len(mission())
    (count,) = t.on_timeout(11.5, vehicle_alive=False)
    assert count.get_type() == "MISSION_COUNT" and t.deadline_s == 13.0 and t.resends == 1
    t.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), 13.1)
    assert t.deadline_s == pytest.approx(13.35)
    (again,) = t.on_timeout(13.35, vehicle_alive=True)
    assert (again.get_type(), again.seq) == ("MISSION_ITEM_INT", 0) and t.deadline_s == pytest.approx(13.6)


def test_re_requesting_an_earlier_item_is_progress_repeating_the_last_is_not():
    t = mc.UploadTransfer(mc._wire_items(mission(), True), VEH, GCS, config=CFG)
    t.start(0.0)
    limit = CFG.timeout_s * (CFG.retries + 1) * 2  # 18 s
    t.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), 1.0)
    t.on_message(M.MAVLink_mission_request_int_message(*GCS, 1, 0), 2.0)
    t.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), 2.0 + limit - 1)  # older: progress
    assert t.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), 2.0 + limit + 0.5) != []
    assert not t.finished and t.resends == 2
    assert t.on_timeout(2.0 + 2 * limit, vehicle_alive=True)[0].type == M.MAV_MISSION_OPERATION_CANCELLED
    assert str(t.error) == "mission upload made no progress for 18 s (item 0 of 6)"


def test_exactly_at_the_progress_deadline_is_not_late():
    t = mc.UploadTransfer(mc._wire_items(mission(), True), VEH, GCS, config=CFG)
    t.start(0.0)
    limit = CFG.timeout_s * (CFG.retries + 1) * 2
    assert t.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), limit) != [] and not t.finished
    t = mc.UploadTransfer(mc._wire_items(mission(), True), VEH, GCS, config=CFG)
    t.start(0.0)
    assert t.on_timeout(limit, vehicle_alive=True)[0].get_type() == "MISSION_COUNT" and not t.finished


def test_final_ack_lost_ends_at_the_last_timeout():
    t = mc.UploadTransfer(mc._wire_items(mission(), True)[:2], VEH, GCS, config=CFG)
    t.start(10.0)
    t.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), 10.5)
    t.on_message(M.MAVLink_mission_request_int_message(*GCS, 1, 0), 11.0)
    while not t.finished:
        now = t.deadline_s
        t.on_timeout(now, vehicle_alive=False)
    assert t.finished_s == now and t.upload_s == pytest.approx(now - 10.0) == t.error.elapsed_s
    assert str(t.error) == "mission upload: no MISSION_ACK after the last of 2 items"


def test_download_timers_list_then_items():
    t = mc.DownloadTransfer(VEH, GCS, config=CFG)
    (first,) = t.start(5.0)
    assert t.deadline_s == 6.5 and (first.target_system, first.target_component) == VEH
    t.on_message(M.MAVLink_mission_count_message(*GCS, 2, 0), 5.5)
    assert t.deadline_s == pytest.approx(5.75) and t.state is mc.TransferState.TRANSFERRING
    (again,) = t.on_timeout(5.75, vehicle_alive=True)
    assert (again.get_type(), again.seq) == ("MISSION_REQUEST_INT", 0)
    assert t.on_timeout(99.0, vehicle_alive=False) != [] and t.patience.silent == 1


def test_a_download_item_past_the_count_is_ignored_and_a_finished_download_ignores_timeouts():
    t = mc.DownloadTransfer(VEH, GCS, config=CFG)
    t.start(0.0)
    t.on_message(M.MAVLink_mission_count_message(*GCS, 1, 0), 0.1)
    (ack,) = t.on_message(home_item(DEFAULT_HOME).to_message(*GCS), 0.2)
    assert (ack.get_type(), ack.type, ack.mission_type) == ("MISSION_ACK", M.MAV_MISSION_ACCEPTED, 0)
    assert t.on_timeout(5.0, False) == [] and t.download_s == pytest.approx(0.2)


def test_download_and_upload_times_are_from_their_start():
    t = mc.DownloadTransfer(VEH, GCS, config=CFG)
    t.start(5.0)
    t.on_message(M.MAVLink_mission_count_message(*GCS, 1, 0), 5.2)
    t.on_message(home_item(DEFAULT_HOME).to_message(*GCS), 5.5)
    assert t.download_s == pytest.approx(0.5)
    u = mc.UploadTransfer([home_item(DEFAULT_HOME)], VEH, GCS, config=CFG)
    u.start(7.0)
    u.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), 7.1)
    u.on_message(M.MAVLink_mission_ack_message(*GCS, M.MAV_MISSION_ACCEPTED, 0), 7.25)
    assert u.upload_s == pytest.approx(0.25)


def test_a_download_nack_then_the_count_carries_on():
    t = mc.DownloadTransfer(VEH, GCS, config=CFG)
    t.start(0.0)
    (again,) = t.on_message(M.MAVLink_mission_ack_message(*GCS, M.MAV_MISSION_DENIED, 0), 0.1)
    assert again.get_type() == "MISSION_REQUEST_LIST" and t.deadline_s == pytest.approx(1.6)
    (req,) = t.on_message(M.MAVLink_mission_count_message(*GCS, 1, 0), 0.2)
    assert req.seq == 0 and t.patience.attempts == 1  # progress resets the budget


def test_a_nack_with_no_budget_left_fails_at_once():
    t = mc.DownloadTransfer(VEH, GCS, config=mc.TransferConfig(retries=0, max_attempts=1))
    t.start(0.0)
    (cancel,) = t.on_message(M.MAVLink_mission_ack_message(*GCS, M.MAV_MISSION_DENIED, 0), 0.1)
    assert cancel.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert str(t.error) == "mission download refused by the vehicle: MAV_MISSION_DENIED"


def test_an_upload_cancel_is_addressed_to_the_vehicle_with_the_mission_type():
    t = mc.UploadTransfer(list(rally_items(RALLY)), VEH, GCS, mission_type=MISSION_TYPE_RALLY, config=CFG)
    t.start(0.0)
    out: list[Any] = []
    while not t.finished:
        out = t.on_timeout(t.deadline_s, False)
    (cancel,) = out
    assert (cancel.target_system, cancel.target_component, cancel.mission_type) == (1, 1, MISSION_TYPE_RALLY)
    (count,) = mc.UploadTransfer(list(rally_items(RALLY)), VEH, GCS, mission_type=2, config=CFG).start(0.0)
    assert (count.count, count.mission_type, count.target_system) == (2, 2, 1)


@pytest.mark.parametrize(
    "value, field",
    [
        (mc.TransferConfig(), "retries"),  # shared as the transfers' default argument: must not be changeable
        (mc.UploadResult(1, 0.5, True, 0), "verified"),
        (mc.DownloadResult(Mission((home_item(DEFAULT_HOME),)), 0.5), "download_s"),
    ],
)
def test_the_config_and_results_are_immutable_values(value: object, field: str):
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(value, field, 0)
    assert hash(value) == hash(dataclasses.replace(value))


def test_an_upload_does_not_tolerate_invalid_sequence_unless_told():
    t = mc.UploadTransfer(mc._wire_items(mission(), True), VEH, GCS, config=CFG)
    t.start(0.0)
    t.on_message(M.MAVLink_mission_request_int_message(*GCS, 0, 0), 0.1)
    t.on_message(M.MAVLink_mission_ack_message(*GCS, M.MAV_MISSION_INVALID_SEQUENCE, 0), 0.2)
    assert t.state is mc.TransferState.FAILED and t.error.result == M.MAV_MISSION_INVALID_SEQUENCE
