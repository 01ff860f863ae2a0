"""Every negative and alternative branch of the ground station's mission transfers, one test each, on the
transfer objects themselves (no I/O; time given): NACKs, wrong ids and mission types, stale answers, cancels and
timeouts at each step, with the exact retry budget (MAVSDK's mission-transfer tests are the model)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.mavlink import mission_client as mc
from groundstation.mission.items import Mission
from vehicle_sim.protocol.geodesy import DEFAULT_HOME
from vehicle_sim.protocol.mission_item import MissionItem, home_item

M = mavlink
GCS, VEH = (255, 190), (1, 1)
CFG = mc.TransferConfig(timeout_s=1.5, item_timeout_s=0.25, retries=5, max_attempts=20)


def items(n: int = 3) -> list[MissionItem]:
    out = [home_item(DEFAULT_HOME)]
    for k in range(1, n):
        out.append(MissionItem(k, 6, 16, 0, 1, 0, 0, 0, math.nan, 423601000 + k, -710942000, 2.0))
    return out


def req(seq: int, mt: int = 0, target=GCS) -> object:
    return M.MAVLink_mission_request_int_message(*target, seq, mt)


def ack(kind: int, mt: int = 0, target=GCS) -> object:
    return M.MAVLink_mission_ack_message(*target, kind, mt)


def upload(n: int = 3, **kw) -> mc.UploadTransfer:
    t = mc.UploadTransfer(items(n), VEH, GCS, config=CFG, **kw)
    assert [m.get_type() for m in t.start(0.0)] == ["MISSION_COUNT"]
    return t


def types(msgs) -> list[str]:
    return [m.get_type() for m in msgs]


# ---------------------------------------------------------------------------------------------- upload


def test_upload_sends_each_requested_item_and_finishes_on_the_final_accept():
    t = upload()
    for seq in range(3):
        (out,) = t.on_message(req(seq), 0.1 * seq)
        assert (out.get_type(), out.seq) == ("MISSION_ITEM_INT", seq)
    assert t.on_message(ack(M.MAV_MISSION_ACCEPTED), 0.5) == [] and t.state is mc.TransferState.DONE
    assert t.upload_s == 0.5 and t.resends == 0


def test_upload_ignores_requests_out_of_range_or_stale_and_messages_not_for_us():
    t = upload()
    assert t.on_message(req(3), 0.1) == [] and t.on_message(req(-1 & 0xFFFF), 0.1) == []
    assert t.on_message(req(1), 0.1) == []  # seq > 0 before any request for 0: of an earlier transfer
    assert t.on_message(req(0, target=(42, 190)), 0.1) == []  # for another ground station
    assert t.on_message(req(0, target=(255, 42)), 0.1) == []
    assert t.on_message(req(0, mt=M.MAV_MISSION_TYPE_FENCE), 0.1) == []  # another mission type
    assert t.state is mc.TransferState.STARTING
    assert len(t.on_message(req(0, target=(0, 0)), 0.1)) == 1  # broadcast is ours


def test_a_repeated_request_is_a_resend_counted_once():
    t = upload()
    t.on_message(req(0), 0.1)
    t.on_message(req(0), 0.2)
    assert t.resends == 1
    t.on_message(req(1), 0.3)
    assert t.resends == 1


def test_a_nack_fails_the_upload_naming_the_item_and_sends_no_cancel():
    t = upload()
    t.on_message(req(0), 0.1)
    t.on_message(req(1), 0.2)
    assert t.on_message(ack(M.MAV_MISSION_UNSUPPORTED), 0.3) == []
    assert t.state is mc.TransferState.FAILED
    assert isinstance(t.error, mc.MissionRejectedByVehicle) and t.error.result == M.MAV_MISSION_UNSUPPORTED
    assert str(t.error) == "vehicle rejected the mission at item 1 (MAV_CMD_NAV_WAYPOINT): MAV_MISSION_UNSUPPORTED"


def test_a_nack_to_the_count_names_no_item():
    t = upload()
    t.on_message(ack(M.MAV_MISSION_NO_SPACE), 0.1)
    assert str(t.error) == "vehicle rejected the mission: MAV_MISSION_NO_SPACE"


@pytest.mark.parametrize("tolerate", [True, False])
def test_invalid_sequence_is_tolerated_only_for_ardupilot(tolerate: bool):
    t = upload(tolerate_invalid_sequence=tolerate)
    t.on_message(req(0), 0.1)
    t.on_message(ack(M.MAV_MISSION_INVALID_SEQUENCE), 0.2)
    assert (t.state is mc.TransferState.TRANSFERRING) == tolerate


def test_invalid_sequence_before_any_request_is_a_failure_even_for_ardupilot():
    t = upload(tolerate_invalid_sequence=True)
    t.on_message(ack(M.MAV_MISSION_INVALID_SEQUENCE), 0.1)
    assert t.state is mc.TransferState.FAILED


def test_an_accept_before_every_item_was_sent_is_stale():
    t = upload()
    t.on_message(req(0), 0.1)
    assert t.on_message(ack(M.MAV_MISSION_ACCEPTED), 0.2) == [] and t.state is mc.TransferState.TRANSFERRING


def test_no_answer_to_the_count_fails_after_exactly_the_retry_budget_and_cancels():
    t = upload()
    sent = 1
    now = 0.0
    while not t.finished:
        now = t.deadline_s
        out = t.on_timeout(now, vehicle_alive=False)
        sent += types(out).count("MISSION_COUNT")
    assert sent == CFG.retries + 1 == 6
    assert str(t.error) == "mission upload: no MISSION_REQUEST for 3 items after 6 MISSION_COUNTs"
    assert types(out) == ["MISSION_ACK"] and out[0].type == M.MAV_MISSION_OPERATION_CANCELLED
    assert now == pytest.approx(6 * 1.5)  # 1.5 s per COUNT


def test_the_vehicle_stopping_mid_upload_resends_the_last_item_then_cancels():
    t = upload()
    t.on_message(req(0), 0.0)
    t.on_message(req(1), 0.1)
    resent = []
    while not t.finished:
        out = t.on_timeout(t.deadline_s, vehicle_alive=False)
        resent += [m.seq for m in out if m.get_type() == "MISSION_ITEM_INT"]
    assert resent == [1] * CFG.retries
    assert str(t.error) == "mission upload: vehicle stopped requesting items after seq 1 of 3"
    assert t.resends == CFG.retries


def test_a_live_vehicle_gets_max_attempts_not_retries():
    t = upload()
    t.on_message(req(0), 0.0)
    n = 0
    while not t.finished:
        n += len(t.on_timeout(t.deadline_s, vehicle_alive=True))
    assert n == CFG.max_attempts - 1 + 1  # 19 resends, then the cancel


def test_every_item_sent_but_no_final_ack_is_final_ack_lost_without_a_cancel():
    t = upload()
    for seq in range(3):
        t.on_message(req(seq), 0.1 * seq)
    out = []
    while not t.finished:
        out = t.on_timeout(t.deadline_s, vehicle_alive=False)
    assert out == [] and isinstance(t.error, mc.FinalAckLost)
    assert t.error.resends == CFG.retries and t.error.elapsed_s == pytest.approx(0.2 + 6 * 0.25)


def test_an_upload_without_progress_fails_whatever_the_requests():
    t = upload()
    t.on_message(req(0), 0.0)
    deadline = CFG.timeout_s * (CFG.retries + 1) * 2
    assert t.on_message(req(0), deadline - 0.01) != []  # a repeat: not progress, but not late yet
    out = t.on_message(req(0), deadline + 0.01)
    assert types(out) == ["MISSION_ACK"] and "made no progress for 18 s (item 0 of 3)" in str(t.error)


def test_messages_after_the_end_change_nothing():
    t = upload()
    t.on_message(ack(M.MAV_MISSION_DENIED), 0.1)
    assert t.on_message(req(0), 0.2) == [] and t.on_timeout(5.0, False) == []


# ---------------------------------------------------------------------------------------------- download


def download() -> mc.DownloadTransfer:
    t = mc.DownloadTransfer(VEH, GCS, config=CFG)
    (first,) = t.start(0.0)
    assert first.get_type() == "MISSION_REQUEST_LIST"
    return t


def count(n: int, mt: int = 0, target=GCS):
    return M.MAVLink_mission_count_message(*target, n, mt)


def item(seq: int, mt: int = 0, target=GCS):
    return (
        items(4)[seq].to_message(*target)
        if mt == 0
        else MissionItem(seq, 0, 5001, 0, 1, 3, 0, 0, 0, 1, 1, 0, mt).to_message(*target)
    )


def test_download_requests_each_item_in_order_and_acks_the_last():
    t = download()
    (out,) = t.on_message(count(3), 0.1)
    assert (out.get_type(), out.seq) == ("MISSION_REQUEST_INT", 0)
    assert t.on_message(item(0), 0.2)[0].seq == 1
    assert t.on_message(item(1), 0.3)[0].seq == 2
    (final,) = t.on_message(item(2), 0.4)
    assert (final.get_type(), final.type) == ("MISSION_ACK", M.MAV_MISSION_ACCEPTED)
    assert t.state is mc.TransferState.DONE and [i.seq for i in t.items] == [0, 1, 2] and t.download_s == 0.4


def test_an_empty_mission_downloads_at_once():
    t = download()
    (final,) = t.on_message(count(0), 0.1)
    assert final.get_type() == "MISSION_ACK" and t.state is mc.TransferState.DONE and t.items == []


def test_download_ignores_duplicates_reordering_items_before_the_count_and_other_stations():
    t = download()
    assert t.on_message(item(0), 0.1) == []  # before the COUNT
    t.on_message(count(3), 0.2)
    assert t.on_message(count(5), 0.3) == []  # a second COUNT
    assert t.on_message(item(1), 0.4) == []  # out of order
    assert t.on_message(item(0, target=(42, 190)), 0.5) == []  # for another ground station
    assert t.on_message(item(0, mt=M.MAV_MISSION_TYPE_FENCE), 0.5) == []  # another mission type
    assert t.on_message(item(0), 0.6)[0].seq == 1
    assert t.on_message(item(0), 0.7) == []  # a duplicate
    assert t.count == 3


def test_an_accept_during_a_download_is_ignored():
    t = download()
    t.on_message(count(2), 0.1)
    assert t.on_message(ack(M.MAV_MISSION_ACCEPTED), 0.2) == [] and not t.finished


def test_a_download_nack_is_asked_again_then_fails_with_a_cancel():
    t = download()
    t.on_message(count(2), 0.1)
    asked = 0
    out = []
    while not t.finished:
        out = t.on_message(ack(M.MAV_MISSION_INVALID_SEQUENCE), 0.2)
        asked += types(out).count("MISSION_REQUEST_INT")
    assert asked == CFG.retries
    assert isinstance(t.error, mc.MissionRejectedByVehicle) and t.error.result == M.MAV_MISSION_INVALID_SEQUENCE
    assert types(out) == ["MISSION_ACK"] and out[0].type == M.MAV_MISSION_OPERATION_CANCELLED


def test_no_count_fails_after_the_retry_budget():
    t = download()
    lists = 1
    while not t.finished:
        lists += types(t.on_timeout(t.deadline_s, False)).count("MISSION_REQUEST_LIST")
    assert lists == 6
    assert str(t.error) == "mission download: no MISSION_COUNT in reply to MISSION_REQUEST_LIST after 6 requests"


def test_a_download_stalled_mid_way_names_the_item():
    t = download()
    t.on_message(count(3), 0.1)
    t.on_message(item(0), 0.2)
    while not t.finished:
        t.on_timeout(t.deadline_s, False)
    assert str(t.error) == "mission download: no mission item 1 of 3 after 6 requests"


# ---------------------------------------------------------------------------------------------- renumbering


def test_px4_wire_items_drop_home_and_shift_jump_targets_and_downloads_shift_back():
    jump = MissionItem(3, 2, 177, 0, 1, 2.0, 1.0, 0, 0, 0, 0, 0.0)
    mission = Mission.from_items([*items(3), jump])
    wire = mc._wire_items(mission, home_in_mission=False)
    assert [w.seq for w in wire] == [0, 1, 2] and wire[0].current == 1
    assert wire[2].command == 177 and wire[2].param1 == 1.0  # seq 2 is wire seq 1
    assert mc._jump_shifted(wire[2], +1).param1 == 2.0
    assert mc._jump_shifted(MissionItem(0, 2, 177, 0, 1, math.nan, 1, 0, 0, 0, 0, 0.0), -1).param1 != 0
    assert mc._wire_items(mission, home_in_mission=True) == list(mission.items)


def test_patience_counts_silent_timeouts_and_attempts():
    p = mc.Patience(retries=2, max_attempts=4)
    assert p.timed_out(False) and p.timed_out(False) and not p.timed_out(False)  # 3rd silent timeout: over
    p.reset()
    assert p.timed_out(True) and p.timed_out(True) and p.timed_out(True) and not p.timed_out(True)
    assert mc.Patience(retries=5, max_attempts=2).max_attempts == 6  # never fewer attempts than retries + 1
