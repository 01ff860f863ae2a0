"""MAVLink mission protocol client: upload (verified by download), download, clear and set-current.

Timeouts and retries follow the spec (1.5 s, 250 ms per item, 5 retries). `retries` counts consecutive
timeouts during which the vehicle was silent; while other packets from the vehicle keep arriving (a lossy
but live link) a message is retried up to `max_attempts` times. Either way every call ends with a result or
a one-line exception, never a hang. On failure the client cancels the transfer (MISSION_ACK
OPERATION_CANCELLED) so the vehicle goes idle and keeps its previous mission.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from groundstation.mavlink.link import (
    DEFAULT_RETRIES,
    DEFAULT_TIMEOUT_S,
    CommandFailed,
    Link,
    LinkError,
    LinkTimeout,
    enum_name,
    mavlink,
)
from groundstation.mission.items import Mission, mission_differences
from vehicle_sim.model.geodesy import Home
from vehicle_sim.model.mission_item import (
    MISSION_TYPE_MISSION,
    MissionItem,
    command_name,
    home_item,
)

ITEM_TIMEOUT_S = 0.25
"""Spec timeout for one plan item."""
MAX_ATTEMPTS = 20
"""Upper bound on sends of one message while the vehicle is alive but the exchange keeps failing."""



class MissionTransferError(LinkError):
    """A mission upload/download/clear did not complete (timeout or protocol error)."""


class MissionRejectedByVehicle(MissionTransferError):
    """The vehicle answered with a MISSION_ACK error (e.g. MAV_MISSION_UNSUPPORTED)."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


class MissionVerifyError(MissionTransferError):
    """The mission read back from the vehicle differs from the one uploaded."""


class FinalAckLost(MissionTransferError):
    """Every item was sent but the vehicle's final MISSION_ACK never arrived (only a read-back can tell)."""

    def __init__(self, message: str, elapsed_s: float, resends: int) -> None:
        super().__init__(message)
        self.elapsed_s = elapsed_s
        self.resends = resends


@dataclass(frozen=True)
class UploadResult:
    """Outcome of an upload: items sent, protocol exchange time (COUNT sent -> final ACK), verification."""

    items: int
    upload_s: float
    verified: bool
    resends: int
    """Messages sent again after a timeout (COUNT or items)."""
    verify_s: float = 0.0
    """Time of the verifying download."""


@dataclass(frozen=True)
class DownloadResult:
    """A mission read from the vehicle and how long the exchange took."""

    mission: Mission
    download_s: float


class _Patience:
    """Retry budget: `retries` silent timeouts in a row, or `max_attempts` sends of one message in total."""

    def __init__(self, link: Link, retries: int, max_attempts: int) -> None:
        self.link = link
        self.retries = retries
        self.max_attempts = max(max_attempts, retries + 1)
        self.reset()

    def reset(self) -> None:
        self.silent = 0
        self.attempts = 1
        self._mark = self.link.rx_from_vehicle

    def timed_out(self) -> bool:
        """Record a timeout; True if we may send again."""
        alive = self.link.rx_from_vehicle != self._mark
        self._mark = self.link.rx_from_vehicle
        self.silent = 0 if alive else self.silent + 1
        self.attempts += 1
        return self.silent <= self.retries and self.attempts <= self.max_attempts


def _vehicle_stores_home(link: Link, home_in_mission: bool | None) -> bool:
    if home_in_mission is not None:
        return home_in_mission
    return link.vehicle is not None and link.vehicle.is_ardupilot


def _wire_items(mission: Mission, home_in_mission: bool) -> list[MissionItem]:
    """Items as sent: all of them for ArduPilot (seq 0 = home); without home, renumbered, for others."""
    if home_in_mission:
        return list(mission.items)
    items = [item.renumbered(i) for i, item in enumerate(mission.items[1:])]
    if items:
        items[0] = MissionItem(0, items[0].frame, items[0].command, 1, items[0].autocontinue, *items[0].params,
                               items[0].x, items[0].y, items[0].z, items[0].mission_type)
    return items


def _cancel(link: Link, mission_type: int) -> None:
    try:
        link.send(link.mav.mission_ack_encode(link.target_system, link.target_component,
                                              mavlink.MAV_MISSION_OPERATION_CANCELLED, mission_type))
    except (LinkError, OSError):
        pass


def _mission_type_of(msg: Any) -> int:
    return getattr(msg, "mission_type", MISSION_TYPE_MISSION)


def upload_items(link: Link, items: list[MissionItem], *, mission_type: int = MISSION_TYPE_MISSION,
                 timeout_s: float = DEFAULT_TIMEOUT_S, item_timeout_s: float = ITEM_TIMEOUT_S,
                 retries: int = DEFAULT_RETRIES, max_attempts: int = MAX_ATTEMPTS) -> tuple[float, int]:
    """Run the upload state machine for exactly these wire items; returns (exchange seconds, resends)."""
    count = len(items)
    patience = _Patience(link, retries, max_attempts)
    resends = 0
    sent: set[int] = set()
    last_sent: int | None = None
    engaged = False  # the vehicle has asked for item 0: COUNT got through
    progress_deadline_s = timeout_s * (retries + 1) * 2
    types = {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}
    with link.subscribe(types) as sub:
        start = time.perf_counter()
        link.send(link.mav.mission_count_encode(link.target_system, link.target_component, count, mission_type))
        deadline = time.monotonic() + timeout_s
        last_progress = time.monotonic()
        while True:
            now = time.monotonic()
            if now - last_progress > progress_deadline_s:
                _cancel(link, mission_type)
                raise MissionTransferError(f"mission upload made no progress for {progress_deadline_s:g} s "
                                           f"(item {last_sent} of {count})")
            msg = sub.get(deadline - now)
            if msg is None:
                if not patience.timed_out():
                    if engaged and len(sent) == count:  # the vehicle has every item: do not cancel
                        raise FinalAckLost(f"mission upload: no MISSION_ACK after the last of {count} items",
                                           time.perf_counter() - start, resends)
                    _cancel(link, mission_type)
                    if not engaged:
                        raise MissionTransferError(f"mission upload: no MISSION_REQUEST for {count} items after "
                                                   f"{patience.attempts - 1} MISSION_COUNTs")
                    raise MissionTransferError(f"mission upload: vehicle stopped requesting items after seq "
                                               f"{last_sent} of {count}")
                resends += 1
                if not engaged or last_sent is None:
                    link.send(link.mav.mission_count_encode(link.target_system, link.target_component, count,
                                                            mission_type))
                    deadline = time.monotonic() + timeout_s
                else:
                    link.send(items[last_sent].to_message(link.target_system, link.target_component))
                    deadline = time.monotonic() + item_timeout_s
                continue
            if not link.is_for_us(msg) or _mission_type_of(msg) != mission_type:
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                    if len(sent) == count:
                        return time.perf_counter() - start, resends
                    continue  # a stale ACCEPTED (e.g. a duplicate from an earlier transfer)
                if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE and engaged and link.vehicle is not None \
                        and link.vehicle.is_ardupilot:
                    continue  # ArduPilot NACKs out-of-order items on noisy links but carries on (QGC does too)
                where = f" at item {last_sent} ({command_name(items[last_sent].command)})" \
                    if last_sent is not None else ""
                raise MissionRejectedByVehicle(f"vehicle rejected the mission{where}: "
                                               f"{enum_name('MAV_MISSION_RESULT', msg.type)}", msg.type)
            seq = msg.seq
            if not 0 <= seq < count:
                continue
            if seq == 0:
                engaged = True
            if not engaged:
                continue  # a stale request from an earlier transfer
            if seq not in sent or seq != last_sent:
                last_progress = time.monotonic()
            link.send(items[seq].to_message(link.target_system, link.target_component))
            if seq in sent:
                resends += 1
            sent.add(seq)
            last_sent = seq
            patience.reset()
            deadline = time.monotonic() + item_timeout_s


def download_items(link: Link, *, mission_type: int = MISSION_TYPE_MISSION, timeout_s: float = DEFAULT_TIMEOUT_S,
                   item_timeout_s: float = ITEM_TIMEOUT_S, retries: int = DEFAULT_RETRIES,
                   max_attempts: int = MAX_ATTEMPTS) -> tuple[list[MissionItem], float]:
    """Read the vehicle's items (REQUEST_LIST, COUNT, REQUEST_INT each, final ACK); returns (items, seconds)."""
    patience = _Patience(link, retries, max_attempts)
    types = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"}
    with link.subscribe(types) as sub:
        start = time.perf_counter()

        def request_list() -> None:
            link.send(link.mav.mission_request_list_encode(link.target_system, link.target_component,
                                                           mission_type))

        count_msg = _exchange(link, sub, request_list, lambda m: m.get_type() == "MISSION_COUNT", timeout_s,
                              patience, mission_type, "MISSION_COUNT in reply to MISSION_REQUEST_LIST")
        count = count_msg.count
        received: dict[int, MissionItem] = {}
        for seq in range(count):
            if seq in received:
                continue

            def request_item(seq: int = seq) -> None:
                link.send(link.mav.mission_request_int_encode(link.target_system, link.target_component, seq,
                                                              mission_type))

            def store(msg: Any, received: dict[int, MissionItem] = received, count: int = count,
                      seq: int = seq) -> bool:
                if msg.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM") and 0 <= msg.seq < count:
                    received.setdefault(msg.seq, MissionItem.from_message(msg))
                return seq in received

            patience.reset()
            _exchange(link, sub, request_item, store, item_timeout_s, patience, mission_type,
                      f"mission item {seq} of {count}")
        link.send(link.mav.mission_ack_encode(link.target_system, link.target_component,
                                              mavlink.MAV_MISSION_ACCEPTED, mission_type))
        elapsed = time.perf_counter() - start
    return [received[seq] for seq in range(count)], elapsed


def _exchange(link: Link, sub: Any, send: Callable[[], None], done: Callable[[Any], bool], timeout_s: float,
              patience: _Patience, mission_type: int, what: str) -> Any:
    """Send, then wait for a message satisfying done(); resend on timeout within the retry budget."""
    send()
    deadline = time.monotonic() + timeout_s
    while True:
        msg = sub.get(deadline - time.monotonic())
        if msg is None:
            if not patience.timed_out():
                _cancel(link, mission_type)
                raise MissionTransferError(f"mission download: no {what} after {patience.attempts - 1} requests")
            send()
            deadline = time.monotonic() + timeout_s
            continue
        if not link.is_for_us(msg) or _mission_type_of(msg) != mission_type:
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                continue
            # A MISSION_ACK carries no seq: it may answer a stale packet of an earlier transfer (a late
            # duplicate item after an upload completed). Ask again; a vehicle that keeps refusing ends it.
            if not patience.timed_out():
                raise MissionRejectedByVehicle(f"mission download refused by the vehicle: "
                                               f"{enum_name('MAV_MISSION_RESULT', msg.type)}", msg.type)
            send()
            deadline = time.monotonic() + timeout_s
            continue
        if done(msg):
            return msg


def download(link: Link, *, home: Home | None = None, home_in_mission: bool | None = None,
             mission_type: int = MISSION_TYPE_MISSION, timeout_s: float = DEFAULT_TIMEOUT_S,
             item_timeout_s: float = ITEM_TIMEOUT_S, retries: int = DEFAULT_RETRIES,
             max_attempts: int = MAX_ATTEMPTS) -> DownloadResult:
    """The vehicle's mission with home at seq 0 (its own item 0 on ArduPilot; else a home item from `home`
    or the vehicle's HOME_POSITION)."""
    items, elapsed = download_items(link, mission_type=mission_type, timeout_s=timeout_s,
                                    item_timeout_s=item_timeout_s, retries=retries, max_attempts=max_attempts)
    if not _vehicle_stores_home(link, home_in_mission):
        home = home or link.request_home()
        items = [home_item(home)] + items
    return DownloadResult(Mission.from_items(items), elapsed)


def upload(link: Link, mission: Mission, *, verify: bool = True, home_in_mission: bool | None = None,
           timeout_s: float = DEFAULT_TIMEOUT_S, item_timeout_s: float = ITEM_TIMEOUT_S,
           retries: int = DEFAULT_RETRIES, max_attempts: int = MAX_ATTEMPTS) -> UploadResult:
    """Upload a mission (home at seq 0) and, if verify, read it back and compare from seq 1 at float32."""
    if len(mission) < 1:
        raise MissionTransferError("refusing to upload a mission without a home item")
    stores_home = _vehicle_stores_home(link, home_in_mission)
    items = _wire_items(mission, stores_home)
    mission_type = items[0].mission_type if items else MISSION_TYPE_MISSION
    ack_lost = False
    try:
        upload_s, resends = upload_items(link, items, mission_type=mission_type, timeout_s=timeout_s,
                                         item_timeout_s=item_timeout_s, retries=retries, max_attempts=max_attempts)
    except FinalAckLost as exc:
        if not verify:
            raise
        ack_lost, upload_s, resends = True, exc.elapsed_s, exc.resends  # every item went out; read back decides
    if not verify:
        return UploadResult(len(items), upload_s, False, resends)
    got = download(link, home=mission.home, home_in_mission=stores_home, mission_type=mission_type,
                   timeout_s=timeout_s, item_timeout_s=item_timeout_s, retries=retries, max_attempts=max_attempts)
    diffs = mission_differences(mission, got.mission, from_seq=1)
    if diffs:
        lost = " (final MISSION_ACK was lost)" if ack_lost else ""
        raise MissionVerifyError(f"uploaded mission differs on read-back{lost}: " + "; ".join(diffs[:3])
                                 + (f"; and {len(diffs) - 3} more" if len(diffs) > 3 else ""))
    return UploadResult(len(items), upload_s, True, resends, got.download_s)


def clear(link: Link, *, mission_type: int = MISSION_TYPE_MISSION, timeout_s: float = DEFAULT_TIMEOUT_S,
          retries: int = DEFAULT_RETRIES) -> None:
    """MISSION_CLEAR_ALL and wait for its MISSION_ACK (so a following MISSION_COUNT is not refused as busy)."""
    patience = _Patience(link, retries, retries + 1)
    with link.subscribe({"MISSION_ACK"}) as sub:
        def send() -> None:
            link.send(link.mav.mission_clear_all_encode(link.target_system, link.target_component, mission_type))

        send()
        deadline = time.monotonic() + timeout_s
        while True:
            msg = sub.get(deadline - time.monotonic())
            if msg is None:
                if not patience.timed_out():
                    raise MissionTransferError(f"mission clear: no MISSION_ACK after {patience.attempts - 1} "
                                               "MISSION_CLEAR_ALLs")
                send()
                deadline = time.monotonic() + timeout_s
                continue
            if not link.is_for_us(msg) or _mission_type_of(msg) != mission_type:
                continue
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                return
            raise MissionRejectedByVehicle(f"mission clear refused by the vehicle: "
                                           f"{enum_name('MAV_MISSION_RESULT', msg.type)}", msg.type)


def set_current(link: Link, seq: int, *, timeout_s: float = DEFAULT_TIMEOUT_S,
                retries: int = DEFAULT_RETRIES) -> None:
    """Make `seq` the current mission item (MAV_CMD_DO_SET_MISSION_CURRENT; MISSION_SET_CURRENT fallback)."""
    try:
        link.command_long(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (seq,), timeout_s=timeout_s, retries=retries)
        return
    except CommandFailed as exc:
        if exc.result != mavlink.MAV_RESULT_UNSUPPORTED:
            raise
    patience = _Patience(link, retries, retries + 1)
    with link.subscribe({"MISSION_CURRENT"}, predicate=lambda m: m.seq == seq) as sub:
        while True:
            link.send(link.mav.mission_set_current_encode(link.target_system, link.target_component, seq))
            if sub.get(timeout_s) is not None:
                return
            if not patience.timed_out():
                raise LinkTimeout(f"MISSION_SET_CURRENT {seq}: no MISSION_CURRENT with seq {seq}")
