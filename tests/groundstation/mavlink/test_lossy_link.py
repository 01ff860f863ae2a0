"""Mission transfers through a lossy UDP relay (drops, duplicates, reordering) to the real SITL, and a transfer
cut mid-way that must leave the vehicle's previous mission intact."""

from __future__ import annotations

import time

import pytest

from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mavlink.link import Link
from groundstation.mission.items import Mission, MissionOptions, mission_differences, subgoals_to_mission

MSG_MISSION_ACK = 47
MSG_MISSION_ITEM_INT = 73


def msgid(packet: bytes) -> int | None:
    """Message id of a MAVLink 2 packet (header bytes 7..9, little-endian)."""
    return packet[7] | packet[8] << 8 | packet[9] << 16 if len(packet) >= 10 and packet[0] == 0xFD else None


def mission_of(n_goals: int, offset_m: float = 0.0) -> Mission:
    goals = [
        Subgoal(-2.0 + 0.15 * i + offset_m, 1.0 + 0.05 * (i % 7), 0.8 if i % 9 == 4 else 0.0, 0.03)
        for i in range(n_goals)
    ]
    return subgoals_to_mission(goals, list(range(n_goals)), options=MissionOptions(cruise_speed_m_s=0.5))


def download_when_idle(url: str, deadline_s: float = 30.0) -> Mission:
    """Download through a fresh clean link, retrying while the vehicle is still busy with a dead transfer."""
    deadline = time.monotonic() + deadline_s
    with Link.connect(url, timeout_s=20) as link:
        while True:
            try:
                return mc.download(link).mission
            except mc.MissionTransferError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)


def test_upload_and_download_complete_over_a_lossy_link(sitl, lossy_relay) -> None:  # noqa: ANN001
    mission = mission_of(26)
    assert 30 <= len(mission) <= 34
    relay = lossy_relay(sitl.ports[0], loss=0.2, duplicate=0.05, reorder=0.05, seed=1)
    with Link.connect(relay.url, timeout_s=20) as link:
        # upload, then verification = a full download over the same lossy link compared item by item
        result = mc.upload(link, mission)
        assert result.verified and result.items == len(mission)
        assert result.resends > 0
    assert mission_differences(mission, download_when_idle(sitl.url_for(1))) == []
    stats = relay.stats
    assert min(stats.dropped["up"], stats.dropped["down"]) > 0
    assert stats.duplicated["up"] + stats.duplicated["down"] > 0
    assert stats.delayed["up"] + stats.delayed["down"] > 0


def test_cut_mid_upload_fails_cleanly_and_keeps_the_previous_mission(sitl, lossy_relay) -> None:  # noqa: ANN001
    previous = mission_of(20)
    replacement = mission_of(28, offset_m=0.5)
    items_seen = 0

    def cut_after_ten_items(direction: str, packet: bytes) -> bool:
        nonlocal items_seen
        if direction == "up" and msgid(packet) == MSG_MISSION_ITEM_INT:
            items_seen += 1
            if items_seen > 10:
                relay.cut()
                return True
        return False

    with Link.connect(sitl.url_for(1), timeout_s=20) as clean:
        assert mc.upload(clean, previous).verified
    relay = lossy_relay(sitl.ports[0], loss=0.0, duplicate=0.0, reorder=0.0, drop_if=cut_after_ten_items)
    with Link.connect(relay.url, timeout_s=20) as link:
        with pytest.raises(mc.MissionTransferError) as info:
            mc.upload(link, replacement)
    assert "vehicle stopped requesting items after seq 10" in str(info.value)
    assert "\n" not in str(info.value)
    assert items_seen > 10
    on_vehicle = download_when_idle(sitl.url_for(1))
    assert mission_differences(previous, on_vehicle) == []


def test_lost_final_ack_is_settled_by_the_read_back(sitl, lossy_relay) -> None:  # noqa: ANN001
    mission = mission_of(12)

    def drop_vehicle_acks(direction: str, packet: bytes) -> bool:
        return direction == "down" and msgid(packet) == MSG_MISSION_ACK

    relay = lossy_relay(sitl.ports[0], loss=0.0, duplicate=0.0, reorder=0.0, drop_if=drop_vehicle_acks)
    with Link.connect(relay.url, timeout_s=20) as link:
        with pytest.raises(mc.FinalAckLost):
            mc.upload(link, mission, verify=False, max_attempts=3)
        result = mc.upload(link, mission, max_attempts=3)
    assert result.verified
    assert mission_differences(mission, download_when_idle(sitl.url_for(1))) == []
