"""Mission transfers in-process: the ground station's transfer objects against the SITL's mission server (the
real protocol peer, no subprocess), packets as bytes through a lossy in-memory channel, time from a fake clock.

The channel drops, duplicates and delays (reorders) packets with a seeded generator; nothing here depends on
the wall clock, so the retry arithmetic can be checked exactly.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mission.items import Mission, MissionOptions, mission_differences, subgoals_to_mission
from vehicle_sim.mavlink.mission_server import GIVE_UP_S, MissionServer
from vehicle_sim.protocol.mission_item import MissionItem

GCS = (255, 190)
VEHICLE = (1, 1)


class FakeClock:
    """Monotonic seconds that move only when told to."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@dataclass
class LossyChannel:
    """Packets (bytes) in flight both ways; each is dropped, duplicated or held back by the seeded generator."""

    clock: FakeClock
    rng: np.random.Generator
    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    latency_s: float = 0.002
    max_delay_s: float = 0.05
    drop_if: Callable[[str, bytes], bool] | None = None
    sent: dict[str, list[bytes]] = field(default_factory=lambda: {"up": [], "down": []})
    _heap: list[tuple[float, int, str, bytes]] = field(default_factory=list)
    _n: int = 0

    def put(self, direction: str, packet: bytes) -> None:
        self.sent[direction].append(packet)
        if (self.drop_if is not None and self.drop_if(direction, packet)) or self.rng.random() < self.loss:
            return
        copies = 2 if self.rng.random() < self.duplicate else 1
        for _ in range(copies):
            delay = self.latency_s
            if self.rng.random() < self.reorder:
                delay += float(self.rng.uniform(0.0, self.max_delay_s))
            self._n += 1
            heapq.heappush(self._heap, (self.clock() + delay, self._n, direction, packet))

    def next_due(self) -> float:
        return self._heap[0][0] if self._heap else float("inf")

    def pop_due(self) -> list[tuple[str, bytes]]:
        out = []
        while self._heap and self._heap[0][0] <= self.clock():
            _, _, direction, packet = heapq.heappop(self._heap)
            out.append((direction, packet))
        return out


class Vehicle:
    """The SITL's MissionServer with a mission store, packing and parsing real MAVLink 2 bytes."""

    def __init__(self, channel: LossyChannel, clock: FakeClock, home_item: MissionItem) -> None:
        self.channel = channel
        self.stored: tuple[MissionItem, ...] = (home_item,)
        self.said: list[str] = []
        self.packer = mavlink.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        home = Mission((home_item,)).home
        # positional: send, home, current items, current plan id, accept, may clear, say, clock
        self.server = MissionServer(
            lambda msg, link: self.channel.put("down", msg.pack(self.packer)),
            lambda: home,
            lambda: self.stored,
            lambda: 0,
            self._accept,
            lambda: True,
            self.said.append,
            clock,
        )

    def _accept(self, items: tuple[MissionItem, ...], plan_id: int) -> None:
        self.stored = items

    def heartbeat(self) -> None:
        msg = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mavlink.MAV_STATE_STANDBY, 3
        )
        self.channel.put("down", msg.pack(self.packer))

    def receive(self, packet: bytes) -> None:
        for msg in self.parser.parse_buffer(packet) or []:
            self.server.handle(msg, "gcs")


def run(
    transfer: mc.Transfer, vehicle: Vehicle, channel: LossyChannel, clock: FakeClock, limit_s: float = 300.0
) -> None:
    """Drive transfer and vehicle by events on the fake clock until the transfer is finished."""
    packer = mavlink.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
    parser = mavlink.MAVLink(None)

    def send(msgs: list) -> None:
        for msg in msgs:
            channel.put("up", msg.pack(packer))

    send(transfer.start(clock()))
    heard = False
    next_heartbeat = clock.t
    while not transfer.finished:
        clock.t = max(clock.t, min(transfer.deadline_s, channel.next_due(), clock.t + 0.05))
        assert clock.t < limit_s, "transfer never finished"
        if clock.t >= next_heartbeat:  # a live vehicle streams telemetry (stood in for by a 10 Hz HEARTBEAT)
            vehicle.heartbeat()
            next_heartbeat += 0.1
        for direction, packet in channel.pop_due():
            if direction == "up":
                vehicle.receive(packet)
                continue
            for msg in parser.parse_buffer(packet) or []:
                heard = True
                if msg.get_type() in transfer.MESSAGE_TYPES:
                    send(transfer.on_message(msg, clock()))
        vehicle.server.poll()
        if not transfer.finished and clock() >= transfer.deadline_s:
            send(transfer.on_timeout(clock(), heard))
            heard = False


def mission_of(n_goals: int, offset_m: float = 0.0) -> Mission:
    goals = [
        Subgoal(-2.0 + 0.15 * i + offset_m, 1.0 + 0.05 * (i % 7), 0.8 if i % 9 == 4 else 0.0, 0.03)
        for i in range(n_goals)
    ]
    return subgoals_to_mission(goals, list(range(n_goals)), options=MissionOptions(cruise_speed_m_s=0.5))


def setup(seed: int = 0, **loss: object) -> tuple[FakeClock, LossyChannel, Vehicle, Mission]:
    clock = FakeClock()
    channel = LossyChannel(clock, np.random.default_rng(seed), **loss)  # type: ignore[arg-type]
    mission = mission_of(20)
    return clock, channel, Vehicle(channel, clock, mission.items[0]), mission


def msgid(packet: bytes) -> int:
    return packet[7] | packet[8] << 8 | packet[9] << 16


def same_items(a: tuple[MissionItem, ...] | list[MissionItem], b: tuple[MissionItem, ...] | list[MissionItem]) -> bool:
    """Equal as MAVLink carries them (float32 params), home included."""
    return len(a) == len(b) and mission_differences(Mission(tuple(a)), Mission(tuple(b)), from_seq=0) == []


@pytest.mark.parametrize("seed", range(6))
def test_upload_then_download_through_a_lossy_channel(seed: int) -> None:
    clock, channel, vehicle, mission = setup(seed, loss=0.2, duplicate=0.1, reorder=0.2)
    up = mc.UploadTransfer(mission.items, VEHICLE, GCS, tolerate_invalid_sequence=True)
    run(up, vehicle, channel, clock)
    assert up.state is mc.TransferState.DONE and up.error is None
    assert same_items(vehicle.stored, mission.items)
    down = mc.DownloadTransfer(VEHICLE, GCS)
    run(down, vehicle, channel, clock)
    assert down.state is mc.TransferState.DONE
    assert same_items(down.items, mission.items)
    # the channel really was lossy both ways, and the client had to resend
    dropped_somewhere = len(channel.sent["up"]) > len(mission) + 1 or up.resends > 0
    assert dropped_somewhere


def test_silent_vehicle_fails_after_exactly_the_retry_budget() -> None:
    clock, channel, vehicle, mission = setup(loss=1.0)  # nothing gets through, not even heartbeats
    up = mc.UploadTransfer(mission.items, VEHICLE, GCS)
    run(up, vehicle, channel, clock)
    config = mc.TransferConfig()
    assert up.state is mc.TransferState.FAILED
    assert clock() == pytest.approx(config.timeout_s * (config.retries + 1))
    counts = [p for p in channel.sent["up"] if msgid(p) == mavlink.MAVLINK_MSG_ID_MISSION_COUNT]
    assert len(counts) == config.retries + 1
    assert str(up.error) == f"mission upload: no MISSION_REQUEST for {len(mission)} items after 6 MISSION_COUNTs"
    assert vehicle.stored == (mission.items[0],)


def test_lost_final_ack_is_reported_and_the_vehicle_has_the_mission() -> None:
    clock, channel, vehicle, mission = setup(
        drop_if=lambda d, p: d == "down" and msgid(p) == mavlink.MAVLINK_MSG_ID_MISSION_ACK
    )
    up = mc.UploadTransfer(mission.items, VEHICLE, GCS, config=mc.TransferConfig(max_attempts=3))
    run(up, vehicle, channel, clock)
    assert isinstance(up.error, mc.FinalAckLost)
    assert up.sent == set(range(len(mission)))
    assert same_items(vehicle.stored, mission.items)  # a read-back would verify it
    cancels = [p for p in channel.sent["up"] if msgid(p) == mavlink.MAVLINK_MSG_ID_MISSION_ACK]
    assert cancels == []  # every item went out: the transfer must not be cancelled


def test_cut_mid_upload_cancels_and_keeps_the_previous_mission() -> None:
    items_seen = 0

    def cut_after_ten(direction: str, packet: bytes) -> bool:
        nonlocal items_seen
        if direction == "up" and msgid(packet) == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT:
            items_seen += 1
        return items_seen > 10

    clock, channel, vehicle, mission = setup(drop_if=cut_after_ten)
    before = vehicle.stored
    replacement = mission_of(28, offset_m=0.5)
    up = mc.UploadTransfer(replacement.items, VEHICLE, GCS)
    run(up, vehicle, channel, clock)
    assert up.state is mc.TransferState.FAILED
    assert str(up.error) == f"mission upload: vehicle stopped requesting items after seq 10 of {len(replacement)}"
    last = channel.sent["up"][-1]
    assert msgid(last) == mavlink.MAVLINK_MSG_ID_MISSION_ACK  # the cancel (lost too, like everything now)
    clock.t += GIVE_UP_S + 1
    vehicle.server.poll()
    assert vehicle.stored == before and vehicle.server.upload is None


def test_vehicle_rejection_names_the_item() -> None:
    clock, channel, vehicle, mission = setup()
    bad = list(mission.items)
    bad[3] = MissionItem(3, bad[3].frame, 31999, 0, 1, 0, 0, 0, 0, bad[3].x, bad[3].y, bad[3].z)
    up = mc.UploadTransfer(bad, VEHICLE, GCS)
    run(up, vehicle, channel, clock)
    assert isinstance(up.error, mc.MissionRejectedByVehicle)
    assert up.error.result == mavlink.MAV_MISSION_UNSUPPORTED
    assert "at item 3 (MAV_CMD_31999)" in str(up.error)
    assert vehicle.stored == (mission.items[0],)


def test_stale_ack_and_requests_of_an_earlier_transfer_are_ignored() -> None:
    clock = FakeClock()
    mission = mission_of(3)
    up = mc.UploadTransfer(mission.items, VEHICLE, GCS)
    out = up.start(0.0)
    assert [m.get_type() for m in out] == ["MISSION_COUNT"] and up.state is mc.TransferState.STARTING

    def from_vehicle(msg):  # noqa: ANN001, ANN202
        packed = msg.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
        return mavlink.MAVLink(None).parse_buffer(packed)[0]

    stale_ack = from_vehicle(mavlink.MAVLink_mission_ack_message(*GCS, mavlink.MAV_MISSION_ACCEPTED, 0))
    stale_request = from_vehicle(mavlink.MAVLink_mission_request_int_message(*GCS, 2, 0))
    other_gcs = from_vehicle(mavlink.MAVLink_mission_request_int_message(254, 190, 0, 0))
    assert up.on_message(stale_ack, clock()) == [] and up.on_message(stale_request, clock()) == []
    assert up.on_message(other_gcs, clock()) == []
    assert up.state is mc.TransferState.STARTING
    first = up.on_message(from_vehicle(mavlink.MAVLink_mission_request_int_message(*GCS, 0, 0)), clock())
    assert [m.seq for m in first] == [0] and up.state is mc.TransferState.TRANSFERRING


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

U8, U16 = st.integers(0, 255), st.integers(0, 65535)
HOSTILE = st.one_of(
    st.builds(mavlink.MAVLink_mission_request_int_message, U8, U8, U16, U8),
    st.builds(mavlink.MAVLink_mission_request_message, U8, U8, U16, U8),
    st.builds(mavlink.MAVLink_mission_ack_message, U8, U8, U8, U8),
    st.builds(mavlink.MAVLink_mission_count_message, U8, U8, U16, U8),
    st.builds(
        lambda ts, tc, seq, frame, cmd, p, x, y, z, mt: mavlink.MAVLink_mission_item_int_message(
            ts, tc, seq, frame, cmd, 0, 1, *p, x, y, z, mt
        ),
        U8,
        U8,
        U16,
        U8,
        U16,
        st.tuples(*[st.floats(width=32)] * 4),
        st.integers(-(2**31), 2**31 - 1),
        st.integers(-(2**31), 2**31 - 1),
        st.floats(width=32),
        U8,
    ),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages=st.lists(st.tuples(HOSTILE, st.booleans()), max_size=40))
def test_transfers_take_any_message_sequence_without_raising(messages: list) -> None:
    """Whatever a vehicle (or an attacker with its ids) sends, the transfers only ever return messages to send."""
    mission = mission_of(3)
    transfers = [
        mc.UploadTransfer(mission.items, VEHICLE, GCS, tolerate_invalid_sequence=True),
        mc.DownloadTransfer(VEHICLE, GCS),
    ]
    for transfer in transfers:
        transfer.start(0.0)
        for k, (msg, timeout) in enumerate(messages):
            parsed = mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))
            if timeout:
                out = transfer.on_timeout(float(k), vehicle_alive=True)
            else:
                out = transfer.on_message(parsed[0], float(k)) if msg.get_type() in transfer.MESSAGE_TYPES else []
            assert all(hasattr(m, "pack") for m in out)
        assert transfer.state in mc.TransferState
        if transfer.state is mc.TransferState.FAILED:
            assert isinstance(transfer.error, mc.MissionTransferError) and "\n" not in str(transfer.error)
