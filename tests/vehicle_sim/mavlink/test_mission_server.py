"""The mission protocol state machine in process, with a fake wall clock and a lossy queue in between:
staging buffer, re-requests on timeout, duplicates, out-of-order, cancel, download, clear, partner binding."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.harness import FakeClock
from vehicle_sim.mavlink.mission_server import GIVE_UP_S, RETRY_S, MissionServer
from vehicle_sim.protocol.geodesy import DEFAULT_HOME, deg_to_e7, east_to_lon_deg

M = mavlink
ACC = M.MAV_MISSION_ACCEPTED
LAT = deg_to_e7(DEFAULT_HOME.lat_deg)
A, B = ("link", "a"), ("link", "b")
"""Two ground-station addresses."""


def from_gcs(msg, sysid: int = 255, compid: int = 190):
    """``msg`` as the vehicle receives it: packed by a ground station and parsed back (so it has a header)."""
    return M.MAVLink(None).decode(bytearray(msg.pack(M.MAVLink(None, srcSystem=sysid, srcComponent=compid))))


def wire_item(seq: int, y_m: float | None = None, cmd: int = 16, z: float = 1.0, p2: float = 0.0, frame: int = 6):
    lon = 0 if y_m is None else deg_to_e7(east_to_lon_deg(y_m, DEFAULT_HOME))
    return M.MAVLink_mission_item_int_message(
        1, 1, seq, frame, cmd, 0, 1, 0.0, p2, 0.0, 0.0, LAT if y_m is not None else 0, lon, z, 0
    )


def mission(n_waypoints: int) -> list:
    return [wire_item(0, 0.0, z=10.0, frame=0), wire_item(1, cmd=22)] + [
        wire_item(2 + k, 0.1 * k) for k in range(n_waypoints)
    ]


class Vehicle:
    """The server plus the stored mission it swaps in, and what it sent (message, link)."""

    def __init__(self, may_clear: bool = True) -> None:
        self.clock = FakeClock()
        self.items: tuple = ()
        self.plan = 0
        self.sent: list = []
        self.said: list[str] = []
        self.server = MissionServer(
            send=lambda msg, link: self.sent.append((msg, link)),
            home=lambda: DEFAULT_HOME,
            current_items=lambda: self.items,
            current_plan_id=lambda: self.plan,
            accept=self._accept,
            may_clear=lambda: may_clear,
            say=self.said.append,
            now=self.clock,
        )

    def _accept(self, items, plan) -> None:
        self.items, self.plan = items, plan

    def rx(self, msg, link=A, sysid: int = 255, compid: int = 190) -> list:
        """Deliver one message; what the vehicle answered."""
        self.sent.clear()
        assert self.server.handle(from_gcs(msg, sysid, compid), link)
        return list(self.sent)

    def wait(self, seconds: float) -> list:
        self.sent.clear()
        self.clock.advance(seconds)
        self.server.poll()
        return list(self.sent)


def only(out, msg_type: str):
    assert len(out) == 1 and out[0][0].get_type() == msg_type, out
    return out[0][0]


def upload(v: Vehicle, items, link=A) -> int:
    out = v.rx(M.MAVLink_mission_count_message(1, 1, len(items), 0), link)
    while True:
        msg = only(out, out[0][0].get_type())
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        out = v.rx(items[msg.seq], link)


def test_upload_swaps_in_only_on_the_final_item_and_requests_go_to_the_partner():
    v = Vehicle()
    items = mission(3)
    out = v.rx(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    req = only(out, "MISSION_REQUEST_INT")
    assert (req.seq, req.target_system, req.target_component, out[0][1]) == (0, 255, 190, A)
    for it in items[:-1]:
        assert only(v.rx(it), "MISSION_REQUEST_INT").seq == it.seq + 1
        assert v.items == ()  # staging: nothing stored yet
    ack = only(v.rx(items[-1]), "MISSION_ACK")
    assert ack.type == ACC and len(v.items) == len(items) and v.plan != 0
    assert [i.seq for i in v.items] == list(range(len(items)))


def test_re_request_on_timeout_and_give_up_leaves_the_old_mission():
    v = Vehicle()
    old = mission(1)
    assert upload(v, old) == ACC
    stored = v.items
    v.rx(M.MAVLink_mission_count_message(1, 1, 5, 0))
    v.rx(mission(3)[0])
    assert v.wait(RETRY_S * 0.5) == []  # not yet
    again = only(v.wait(RETRY_S * 0.6), "MISSION_REQUEST_INT")
    assert again.seq == 1
    for _ in range(int(GIVE_UP_S / RETRY_S) - 3):
        only(v.wait(RETRY_S), "MISSION_REQUEST_INT")
    ack = only(v.wait(GIVE_UP_S), "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED and v.server.upload is None
    assert v.items == stored and v.said[-1] == "Mission upload timed out"


def test_duplicates_out_of_order_and_a_lost_final_ack():
    v = Vehicle()
    items = mission(2)
    v.rx(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    assert only(v.rx(M.MAVLink_mission_count_message(1, 1, len(items), 0)), "MISSION_REQUEST_INT").seq == 0
    only(v.rx(items[0]), "MISSION_REQUEST_INT")
    assert v.rx(items[3]) == []  # out of sequence: dropped, the timer re-requests
    assert v.rx(items[0]) == []  # a duplicate of the previous item: dropped too
    for it in items[1:-1]:
        only(v.rx(it), "MISSION_REQUEST_INT")
    assert only(v.rx(items[-1]), "MISSION_ACK").type == ACC
    stored = v.items
    assert only(v.rx(items[-1]), "MISSION_ACK").type == ACC  # our ACK was lost: ACCEPTED again
    assert v.rx(items[1]) == []  # a late duplicate of an earlier item: ignored
    assert v.items is stored  # replaced once


def test_the_partner_is_address_and_ids_and_strangers_are_denied():
    v = Vehicle()
    items = mission(2)
    v.rx(M.MAVLink_mission_count_message(1, 1, len(items), 0), A)
    only(v.rx(items[0], A), "MISSION_REQUEST_INT")
    for link, sysid in ((B, 255), (A, 254)):  # same ids on another address; another GCS on the same address
        assert only(v.rx(items[1], link, sysid), "MISSION_ACK").type == M.MAV_MISSION_DENIED
        assert (
            only(v.rx(M.MAVLink_mission_count_message(1, 1, 2, 0), link, sysid), "MISSION_ACK").type
            == M.MAV_MISSION_DENIED
        )
        assert (
            only(v.rx(M.MAVLink_mission_request_list_message(1, 1, 0), link, sysid), "MISSION_ACK").type
            == M.MAV_MISSION_DENIED
        )
    # A cancel from a stranger does nothing; the partner's upload completes.
    v.rx(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0), B)
    assert v.server.upload is not None
    for it in items[1:-1]:
        only(v.rx(it, A), "MISSION_REQUEST_INT")
    assert only(v.rx(items[-1], A), "MISSION_ACK").type == ACC
    assert only(v.rx(items[-1], B), "MISSION_ACK").type == M.MAV_MISSION_ERROR  # not B's upload to re-ACK


def test_cancel_and_a_bad_item_leave_the_old_mission():
    v = Vehicle()
    assert upload(v, mission(1)) == ACC
    stored = v.items
    items = mission(3)
    v.rx(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    v.rx(items[0])
    v.rx(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0))
    assert v.server.upload is None and v.items == stored
    bad = list(items)
    bad[2] = wire_item(2, 1.0, z=math.nan)
    assert upload(v, bad) == M.MAV_MISSION_INVALID_PARAM7
    bad[2] = wire_item(2, cmd=177, p2=math.inf, frame=2)  # DO_JUMP, repeat count not a number
    bad[2].param1 = 1
    assert upload(v, bad) == M.MAV_MISSION_INVALID_PARAM2
    assert v.items == stored


def test_download_answers_each_request_in_its_own_form_and_clear():
    v = Vehicle()
    items = mission(2)
    assert upload(v, items) == ACC
    count = only(v.rx(M.MAVLink_mission_request_list_message(1, 1, 0)), "MISSION_COUNT")
    assert count.count == len(items)
    modern = only(v.rx(M.MAVLink_mission_request_int_message(1, 1, 2, 0)), "MISSION_ITEM_INT")
    assert (modern.x, modern.y, modern.z) == (items[2].x, items[2].y, items[2].z)
    legacy = only(v.rx(M.MAVLink_mission_request_message(1, 1, 2, 0)), "MISSION_ITEM")
    assert legacy.x == pytest.approx(items[2].x * 1e-7, abs=1e-5) and legacy.y == pytest.approx(
        items[2].y * 1e-7, abs=1e-5
    )
    home = only(v.rx(M.MAVLink_mission_request_message(1, 1, 0, 0)), "MISSION_ITEM")
    assert home.current == 1 and home.x == pytest.approx(DEFAULT_HOME.lat_deg, abs=1e-5)
    assert (
        only(v.rx(M.MAVLink_mission_request_int_message(1, 1, 99, 0)), "MISSION_ACK").type
        == M.MAV_MISSION_INVALID_SEQUENCE
    )
    assert only(v.rx(M.MAVLink_mission_clear_all_message(1, 1, 0)), "MISSION_ACK").type == ACC
    assert v.items == ()
    assert only(v.rx(M.MAVLink_mission_request_list_message(1, 1, 0)), "MISSION_COUNT").count == 1  # home only


def test_clear_refused_while_flying_and_limits():
    v = Vehicle(may_clear=False)
    assert upload(v, mission(1)) == ACC
    stored = v.items
    assert only(v.rx(M.MAVLink_mission_clear_all_message(1, 1, 0)), "MISSION_ACK").type == M.MAV_MISSION_DENIED
    assert only(v.rx(M.MAVLink_mission_count_message(1, 1, 0, 0)), "MISSION_ACK").type == M.MAV_MISSION_DENIED
    assert v.items == stored
    assert only(v.rx(M.MAVLink_mission_count_message(1, 1, 5000, 0)), "MISSION_ACK").type == M.MAV_MISSION_NO_SPACE
    assert (
        only(v.rx(M.MAVLink_mission_count_message(1, 1, 21, M.MAV_MISSION_TYPE_RALLY)), "MISSION_ACK").type
        == M.MAV_MISSION_NO_SPACE  # 20 rally points at most
    )
    assert (
        only(v.rx(M.MAVLink_mission_count_message(1, 1, 201, M.MAV_MISSION_TYPE_FENCE)), "MISSION_ACK").type
        == M.MAV_MISSION_NO_SPACE  # 200 fence items at most
    )
    assert (
        only(v.rx(M.MAVLink_mission_count_message(1, 1, 7, 9)), "MISSION_ACK").type == M.MAV_MISSION_UNSUPPORTED
    )  # no such mission type
    assert (
        only(v.rx(M.MAVLink_mission_request_list_message(1, 1, M.MAV_MISSION_TYPE_FENCE)), "MISSION_COUNT").count == 0
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_upload_through_a_lossy_queue_arrives_exactly(seed):
    """30 % of the packets lost each way; the ground station resends its last packet after 1.5 s of silence
    (the spec's default timeout), the vehicle re-requests after RETRY_S: the upload completes, exact."""
    rng = np.random.default_rng(seed)
    v = Vehicle()
    items = mission(40)
    last_sent = M.MAVLink_mission_count_message(1, 1, len(items), 0)
    to_vehicle = [last_sent]
    silent_s, dt, final = 0.0, 0.05, None
    for _ in range(20000):
        replies = []
        for msg in to_vehicle:
            if rng.random() >= 0.3:
                replies += v.rx(msg)
        to_vehicle = []
        replies += v.wait(dt)
        heard = [msg for msg, _ in replies if rng.random() >= 0.3]
        for msg in heard:
            if msg.get_type() == "MISSION_ACK":
                final = msg
            else:
                last_sent = items[msg.seq]
                to_vehicle.append(last_sent)
        if final is not None:
            break
        silent_s = 0.0 if heard else silent_s + dt
        if silent_s >= 1.5:
            to_vehicle.append(last_sent)
            silent_s = 0.0
    assert final is not None and final.type == ACC
    assert [(i.seq, i.x, i.y, i.z) for i in v.items] == [(i.seq, i.x, i.y, i.z) for i in items]
