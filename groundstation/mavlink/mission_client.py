"""MAVLink mission protocol client: upload (verified by download), download, clear and set-current.

Upload and download are transfer objects with an explicit state (:class:`UploadTransfer`,
:class:`DownloadTransfer`, :class:`TransferState`) that do no I/O of their own: :func:`run_transfer` drives them
on a :class:`Link`, and tests drive them through a lossy in-memory channel with a fake clock.

Timeouts and retries follow the spec (1.5 s, 250 ms per item, 5 retries). `retries` counts consecutive
timeouts during which the vehicle was silent; while other packets from the vehicle keep arriving (a lossy
but live link) a message is retried up to `max_attempts` times. Either way every call ends with a result or
a one-line exception, never a hang. On failure the client cancels the transfer (MISSION_ACK
OPERATION_CANCELLED) so the vehicle goes idle and keeps its previous mission.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from groundstation.mavlink.link import (
    DEFAULT_RETRIES,
    DEFAULT_TIMEOUT_S,
    CommandFailed,
    HomeUnavailable,
    Link,
    LinkError,
    LinkTimeout,
)
from groundstation.mission.items import Mission, mission_differences, stored_changes
from groundstation.mission.stored import is_fixed_wing
from groundstation.mission.validate import PX4_FENCE_PARAMS, ArenaLimits
from groundstation.wire.dialect import enum_name, mavlink
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.geofence import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_RALLY,
    Fence,
    FenceItemsError,
    RallyPoint,
    fence_items,
    parse_fence,
    parse_rally,
    rally_items,
)
from vehicle_sim.protocol.mission_item import (
    CMD_DO_JUMP,
    MISSION_TYPE_MISSION,
    MissionItem,
    command_name,
    home_item,
    same_float32,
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
    vehicle_changes: tuple[str, ...] = ()
    """Params and altitudes the vehicle keeps other than sent, which the check accepted as the way it stores
    them (ArduPilot: whole seconds, centimetres, params it does not keep read back as 0)."""


@dataclass(frozen=True)
class DownloadResult:
    """A mission read from the vehicle and how long the exchange took."""

    mission: Mission
    download_s: float


def _vehicle_stores_home(link: Link, home_in_mission: bool | None) -> bool:
    if home_in_mission is not None:
        return home_in_mission
    return link.vehicle is not None and link.vehicle.is_ardupilot


def _wire_items(mission: Mission, home_in_mission: bool) -> list[MissionItem]:
    """Items as sent: all of them for ArduPilot (seq 0 = home); without home, renumbered (and DO_JUMP targets
    with them), for others."""
    if home_in_mission:
        return list(mission.items)
    items = [_jump_shifted(item.renumbered(i), -1) for i, item in enumerate(mission.items[1:])]
    if items:
        items[0] = dataclasses.replace(items[0], current=1)
    return items


def _jump_shifted(item: MissionItem, by: int) -> MissionItem:
    """A DO_JUMP's target seq moved by ``by`` (the mission renumbered for a vehicle without a home item)."""
    if item.command != CMD_DO_JUMP or not math.isfinite(item.param1):
        return item
    return dataclasses.replace(item, param1=item.param1 + by)


def _mission_type_of(msg: Any) -> int:
    return getattr(msg, "mission_type", MISSION_TYPE_MISSION)


class Patience:
    """Retry budget: ``retries`` silent timeouts in a row, or ``max_attempts`` sends of one message in total."""

    def __init__(self, retries: int, max_attempts: int) -> None:
        self.retries = retries
        self.max_attempts = max(max_attempts, retries + 1)
        self.reset()

    def reset(self) -> None:
        """A new message to send (progress was made)."""
        self.silent = 0
        self.attempts = 1

    def timed_out(self, vehicle_alive: bool) -> bool:
        """Record a timeout (``vehicle_alive``: other packets from the vehicle arrived meanwhile); True if we may
        send again."""
        self.silent = 0 if vehicle_alive else self.silent + 1
        self.attempts += 1
        return self.silent <= self.retries and self.attempts <= self.max_attempts


class TransferState(enum.Enum):
    """Where a mission transfer stands."""

    STARTING = "waiting for the vehicle's first answer"
    """Upload: MISSION_COUNT sent, no request for item 0 yet. Download: MISSION_REQUEST_LIST sent, no COUNT yet."""
    TRANSFERRING = "transferring items"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class TransferConfig:
    """Timeouts and retry budget of a transfer (the spec's defaults)."""

    timeout_s: float = DEFAULT_TIMEOUT_S
    item_timeout_s: float = ITEM_TIMEOUT_S
    retries: int = DEFAULT_RETRIES
    max_attempts: int = MAX_ATTEMPTS


class Transfer:
    """Common part of the mission transfer state machines. They do no I/O: :meth:`start`, :meth:`on_message`
    and :meth:`on_timeout` take the time now and return the messages to send, so one driver runs them on a
    :class:`Link` (:func:`run_transfer`) and tests run them through any channel with any clock."""

    MESSAGE_TYPES: frozenset[str] = frozenset()

    def __init__(
        self, target: tuple[int, int], ours: tuple[int, int], mission_type: int, config: TransferConfig
    ) -> None:
        self.target = target
        self.ours = ours
        self.mission_type = mission_type
        self.config = config
        self.state = TransferState.STARTING
        self.patience = Patience(config.retries, config.max_attempts)
        self.deadline_s = math.inf
        self.started_s = 0.0
        self.finished_s = 0.0
        self.error: MissionTransferError | None = None

    if TYPE_CHECKING:  # what each transfer defines (UploadTransfer, DownloadTransfer)

        def start(self, now: float) -> list[Any]: ...
        def on_message(self, msg: Any, now: float) -> list[Any]: ...
        def on_timeout(self, now: float, vehicle_alive: bool) -> list[Any]: ...

    @property
    def finished(self) -> bool:
        """DONE or FAILED."""
        return self.state in (TransferState.DONE, TransferState.FAILED)

    def _relevant(self, msg: Any) -> bool:
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        return (
            target_system in (0, self.ours[0])
            and target_component in (0, self.ours[1])
            and _mission_type_of(msg) == self.mission_type
        )

    def _finish(self, now: float) -> list[Any]:
        self.state = TransferState.DONE
        self.finished_s = now
        return []

    def _fail(self, error: MissionTransferError, now: float, cancel: bool = True) -> list[Any]:
        self.state = TransferState.FAILED
        self.error = error
        self.finished_s = now
        if not cancel:
            return []
        return [
            mavlink.MAVLink_mission_ack_message(
                *self.target, mavlink.MAV_MISSION_OPERATION_CANCELLED, self.mission_type
            )
        ]


class UploadTransfer(Transfer):
    """Upload of exactly these wire items: MISSION_COUNT, then each item the vehicle requests, until its final
    MISSION_ACK. Requests may repeat, come out of order or be lost; a lost COUNT or item is sent again after a
    timeout; every item sent with no final ACK is :class:`FinalAckLost` (only a read-back can tell)."""

    MESSAGE_TYPES = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"})

    def __init__(
        self,
        items: Sequence[MissionItem],
        target: tuple[int, int],
        ours: tuple[int, int],
        *,
        mission_type: int = MISSION_TYPE_MISSION,
        config: TransferConfig = TransferConfig(),
        tolerate_invalid_sequence: bool = False,
    ) -> None:
        super().__init__(target, ours, mission_type, config)
        self.items = list(items)
        self.tolerate_invalid_sequence = tolerate_invalid_sequence
        """ArduPilot NACKs out-of-order items on noisy links but carries on (QGC carries on too)."""
        self.sent: set[int] = set()
        self.last_sent: int | None = None
        self.resends = 0
        self._last_progress_s = 0.0
        self._progress_deadline_s = config.timeout_s * (config.retries + 1) * 2

    @property
    def count(self) -> int:
        """Items in the upload."""
        return len(self.items)

    @property
    def upload_s(self) -> float:
        """COUNT sent -> final ACK (or -> giving up)."""
        return self.finished_s - self.started_s

    def _count_message(self) -> Any:
        return mavlink.MAVLink_mission_count_message(*self.target, self.count, self.mission_type)

    def start(self, now: float) -> list[Any]:
        """Begin: the MISSION_COUNT to send."""
        self.started_s = self._last_progress_s = now
        self.deadline_s = now + self.config.timeout_s
        return [self._count_message()]

    def on_message(self, msg: Any, now: float) -> list[Any]:
        """A MISSION_REQUEST(_INT) or MISSION_ACK from the vehicle."""
        if self.finished or not self._relevant(msg):
            return []
        if now - self._last_progress_s > self._progress_deadline_s:
            return self._no_progress(now)
        if msg.get_type() == "MISSION_ACK":
            return self._on_ack(msg, now)
        seq = msg.seq
        if not 0 <= seq < self.count or (seq != 0 and self.state is TransferState.STARTING):
            return []  # out of range, or a stale request of an earlier transfer
        self.state = TransferState.TRANSFERRING
        if seq not in self.sent or seq != self.last_sent:
            self._last_progress_s = now
        if seq in self.sent:
            self.resends += 1
        self.sent.add(seq)
        self.last_sent = seq
        self.patience.reset()
        self.deadline_s = now + self.config.item_timeout_s
        return [self.items[seq].to_message(*self.target)]

    def _on_ack(self, msg: Any, now: float) -> list[Any]:
        if msg.type == mavlink.MAV_MISSION_ACCEPTED:
            return self._finish(now) if len(self.sent) == self.count else []  # else a stale ACCEPTED
        if (
            msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
            and self.state is TransferState.TRANSFERRING
            and self.tolerate_invalid_sequence
        ):
            return []
        where = ""
        if self.last_sent is not None:
            where = f" at item {self.last_sent} ({command_name(self.items[self.last_sent].command)})"
        return self._fail(
            MissionRejectedByVehicle(
                f"vehicle rejected the mission{where}: {enum_name('MAV_MISSION_RESULT', msg.type)}", msg.type
            ),
            now,
            cancel=False,
        )

    def _no_progress(self, now: float) -> list[Any]:
        return self._fail(
            MissionTransferError(
                f"mission upload made no progress for {self._progress_deadline_s:g} s "
                f"(item {self.last_sent} of {self.count})"
            ),
            now,
        )

    def on_timeout(self, now: float, vehicle_alive: bool) -> list[Any]:
        """The deadline passed with no answer: send again, or give up when the retry budget is spent."""
        if self.finished:
            return []
        if now - self._last_progress_s > self._progress_deadline_s:
            return self._no_progress(now)
        if not self.patience.timed_out(vehicle_alive):
            if self.state is TransferState.TRANSFERRING and len(self.sent) == self.count:
                self.finished_s = now  # the vehicle has every item: do not cancel
                return self._fail(
                    FinalAckLost(
                        f"mission upload: no MISSION_ACK after the last of {self.count} items",
                        now - self.started_s,
                        self.resends,
                    ),
                    now,
                    cancel=False,
                )
            if self.state is TransferState.STARTING:
                return self._fail(
                    MissionTransferError(
                        f"mission upload: no MISSION_REQUEST for {self.count} items "
                        f"after {self.patience.attempts - 1} MISSION_COUNTs"
                    ),
                    now,
                )
            return self._fail(
                MissionTransferError(
                    f"mission upload: vehicle stopped requesting items after seq {self.last_sent} of {self.count}"
                ),
                now,
            )
        self.resends += 1
        if self.state is TransferState.STARTING or self.last_sent is None:
            self.deadline_s = now + self.config.timeout_s
            return [self._count_message()]
        self.deadline_s = now + self.config.item_timeout_s
        return [self.items[self.last_sent].to_message(*self.target)]


class DownloadTransfer(Transfer):
    """Download: MISSION_REQUEST_LIST, the COUNT, one MISSION_REQUEST_INT per item in order (each re-sent on
    timeout), and the final MISSION_ACK ACCEPTED."""

    MESSAGE_TYPES = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"})

    def __init__(
        self,
        target: tuple[int, int],
        ours: tuple[int, int],
        *,
        mission_type: int = MISSION_TYPE_MISSION,
        config: TransferConfig = TransferConfig(),
    ) -> None:
        super().__init__(target, ours, mission_type, config)
        self.count: int | None = None
        self.received: dict[int, MissionItem] = {}

    @property
    def items(self) -> list[MissionItem]:
        """The items received, in seq order (complete once DONE)."""
        return [self.received[seq] for seq in sorted(self.received)]

    @property
    def download_s(self) -> float:
        """REQUEST_LIST sent -> last item received."""
        return self.finished_s - self.started_s

    def _request(self, now: float) -> list[Any]:
        if self.count is None:
            self.deadline_s = now + self.config.timeout_s
            return [mavlink.MAVLink_mission_request_list_message(*self.target, self.mission_type)]
        self.deadline_s = now + self.config.item_timeout_s
        return [mavlink.MAVLink_mission_request_int_message(*self.target, len(self.received), self.mission_type)]

    def _what(self) -> str:
        if self.count is None:
            return "MISSION_COUNT in reply to MISSION_REQUEST_LIST"
        return f"mission item {len(self.received)} of {self.count}"

    def start(self, now: float) -> list[Any]:
        """Begin: the MISSION_REQUEST_LIST to send."""
        self.started_s = now
        return self._request(now)

    def on_message(self, msg: Any, now: float) -> list[Any]:
        """A MISSION_COUNT, MISSION_ITEM(_INT) or MISSION_ACK from the vehicle."""
        if self.finished or not self._relevant(msg):
            return []
        kind = msg.get_type()
        if kind == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                return []
            # A MISSION_ACK carries no seq: it may answer a stale packet of an earlier transfer (a late
            # duplicate item after an upload completed). Ask again; a vehicle that keeps refusing ends it.
            if not self.patience.timed_out(vehicle_alive=False):
                return self._fail(
                    MissionRejectedByVehicle(
                        f"mission download refused by the vehicle: {enum_name('MAV_MISSION_RESULT', msg.type)}",
                        msg.type,
                    ),
                    now,
                )
            return self._request(now)
        if kind == "MISSION_COUNT":
            if self.count is not None:
                return []
            self.count = max(0, int(msg.count))
            self.state = TransferState.TRANSFERRING
        elif self.count is not None and msg.seq == len(self.received) and msg.seq < self.count:
            self.received[msg.seq] = MissionItem.from_message(msg)
        else:
            return []  # a duplicate, an item out of order, or an item before the COUNT
        self.patience.reset()
        if len(self.received) == self.count:
            self._finish(now)
            return [mavlink.MAVLink_mission_ack_message(*self.target, mavlink.MAV_MISSION_ACCEPTED, self.mission_type)]
        return self._request(now)

    def on_timeout(self, now: float, vehicle_alive: bool) -> list[Any]:
        """The deadline passed with no answer: ask again, or give up when the retry budget is spent."""
        if self.finished:
            return []
        if not self.patience.timed_out(vehicle_alive):
            return self._fail(
                MissionTransferError(
                    f"mission download: no {self._what()} after {self.patience.attempts - 1} requests"
                ),
                now,
            )
        return self._request(now)


def run_transfer(link: Link, transfer: Transfer, clock: Callable[[], float] = time.monotonic) -> Transfer:
    """Drive a transfer on a link until it is done; raises its error if it failed."""
    ours = (link.source_system, link.source_component)
    if transfer.ours != ours:
        raise ValueError(f"transfer made for {transfer.ours}, link is {ours}")
    with link.subscribe(transfer.MESSAGE_TYPES) as sub:
        mark = link.rx_from_vehicle
        for msg in transfer.start(clock()):
            link.send(msg)
        while not transfer.finished:
            msg = sub.get(transfer.deadline_s - clock())
            if msg is None:
                alive, mark = link.rx_from_vehicle != mark, link.rx_from_vehicle
                out = transfer.on_timeout(clock(), alive)
            else:
                out = transfer.on_message(msg, clock())
            for reply in out:
                try:
                    link.send(reply)
                except (LinkError, OSError):
                    if not transfer.finished:
                        raise
    if transfer.error is not None:
        raise transfer.error
    return transfer


def _endpoints(link: Link) -> tuple[tuple[int, int], tuple[int, int]]:
    return (link.target_system, link.target_component), (link.source_system, link.source_component)


def upload_items(
    link: Link,
    items: list[MissionItem],
    *,
    mission_type: int = MISSION_TYPE_MISSION,
    config: TransferConfig = TransferConfig(),
) -> tuple[float, int]:
    """Upload exactly these wire items; returns (exchange seconds, resends)."""
    target, ours = _endpoints(link)
    ardupilot = link.vehicle is not None and link.vehicle.is_ardupilot
    transfer = UploadTransfer(
        items, target, ours, mission_type=mission_type, config=config, tolerate_invalid_sequence=ardupilot
    )
    run_transfer(link, transfer)
    return transfer.upload_s, transfer.resends


def download_items(
    link: Link, *, mission_type: int = MISSION_TYPE_MISSION, config: TransferConfig = TransferConfig()
) -> tuple[list[MissionItem], float]:
    """Read the vehicle's items; returns (items, seconds)."""
    target, ours = _endpoints(link)
    transfer = DownloadTransfer(target, ours, mission_type=mission_type, config=config)
    run_transfer(link, transfer)
    return transfer.items, transfer.download_s


def download(
    link: Link,
    *,
    home: Home | None = None,
    home_in_mission: bool | None = None,
    mission_type: int = MISSION_TYPE_MISSION,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = ITEM_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    max_attempts: int = MAX_ATTEMPTS,
) -> DownloadResult:
    """The vehicle's mission with home at seq 0 (its own item 0 on ArduPilot; else a home item from `home`
    or the vehicle's HOME_POSITION)."""
    config = TransferConfig(timeout_s, item_timeout_s, retries, max_attempts)
    items, elapsed = download_items(link, mission_type=mission_type, config=config)
    if not _vehicle_stores_home(link, home_in_mission):
        home = home or link.request_home()
        items = [home_item(home)] + [_jump_shifted(item, +1) for item in items]
    return DownloadResult(Mission.from_items(items), elapsed)


def vehicle_home(link: Link, **request: float) -> Home:
    """The vehicle's home: HOME_POSITION however the vehicle gives it (:meth:`Link.request_home`, which takes
    ``request``'s timeouts), else, on ArduPilot (which keeps home as mission item 0), item 0 of its mission.
    HomeUnavailable naming every way tried when none answers."""
    try:
        return link.request_home(**request)  # type: ignore[arg-type]  # retries: an int passed through **request
    except HomeUnavailable as exc:
        reason = str(exc)
    if link.vehicle is None or not link.vehicle.is_ardupilot:
        raise HomeUnavailable(f"{reason}; and the vehicle keeps no home in its mission (not ArduPilot)")
    try:
        items, _ = download_items(link)
    except LinkError as exc:
        raise HomeUnavailable(f"{reason}; and its mission could not be read for item 0: {exc}") from None
    if items and items[0].has_location and items[0].has_position:
        try:
            return Home(items[0].lat_deg, items[0].lon_deg, items[0].z)
        except ValueError:
            pass
    raise HomeUnavailable(f"{reason}; and item 0 of its mission is not a home position")


def upload(
    link: Link,
    mission: Mission,
    *,
    verify: bool = True,
    home_in_mission: bool | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = ITEM_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
    max_attempts: int = MAX_ATTEMPTS,
) -> UploadResult:
    """Upload a mission (home at seq 0) and, if verify, read it back and compare from seq 1 at float32."""
    if len(mission) < 1:
        raise MissionTransferError("refusing to upload a mission without a home item")
    config = TransferConfig(timeout_s, item_timeout_s, retries, max_attempts)
    stores_home = _vehicle_stores_home(link, home_in_mission)
    items = _wire_items(mission, stores_home)
    mission_type = items[0].mission_type if items else MISSION_TYPE_MISSION
    ack_lost = False
    try:
        upload_s, resends = upload_items(link, items, mission_type=mission_type, config=config)
    except FinalAckLost as exc:
        if not verify:
            raise
        ack_lost, upload_s, resends = True, exc.elapsed_s, exc.resends  # every item went out; read back decides
    if not verify:
        return UploadResult(len(items), upload_s, False, resends)
    got = download(
        link,
        home=mission.home,
        home_in_mission=stores_home,
        mission_type=mission_type,
        timeout_s=timeout_s,
        item_timeout_s=item_timeout_s,
        retries=retries,
        max_attempts=max_attempts,
    )
    diffs = mission_differences(mission, got.mission, from_seq=1, **storage_model(link))
    if diffs:
        lost = " (final MISSION_ACK was lost)" if ack_lost else ""
        raise MissionVerifyError(
            f"uploaded mission differs on read-back{lost}: "
            + "; ".join(diffs[:3])
            + (f"; and {len(diffs) - 3} more" if len(diffs) > 3 else "")
        )
    return UploadResult(
        len(items), upload_s, True, resends, got.download_s, tuple(stored_changes(mission, got.mission, from_seq=1))
    )


def storage_model(link: Link) -> dict[str, bool]:
    """How the connected vehicle stores mission items, as :func:`mission_differences` takes it."""
    vehicle = link.vehicle
    if vehicle is None or not vehicle.is_ardupilot:
        return {"ardupilot": False, "fixed_wing": False}
    return {"ardupilot": True, "fixed_wing": is_fixed_wing(vehicle.mav_type)}


def _resend_until(
    link: Link, send: Callable[[], None], sub: Any, accept: Callable[[Any], bool], timeout_s: float, retries: int
) -> Any | None:
    """Send, wait ``timeout_s`` for a message ``accept`` takes; resend while the retry budget lasts (timeouts
    while the vehicle is heard from do not count); None when it is spent."""
    patience = Patience(retries, retries + 1)
    while True:
        mark = link.rx_from_vehicle
        send()
        deadline = time.monotonic() + timeout_s
        while (msg := sub.get(deadline - time.monotonic())) is not None:
            if accept(msg):
                return msg
        if not patience.timed_out(link.rx_from_vehicle != mark):
            return None


def clear(
    link: Link,
    *,
    mission_type: int = MISSION_TYPE_MISSION,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = DEFAULT_RETRIES,
) -> None:
    """MISSION_CLEAR_ALL and wait for its MISSION_ACK (so a following MISSION_COUNT is not refused as busy)."""

    def send() -> None:
        link.send(link.mav.mission_clear_all_encode(link.target_system, link.target_component, mission_type))

    def ours(msg: Any) -> bool:
        return link.is_for_us(msg) and _mission_type_of(msg) == mission_type

    with link.subscribe({"MISSION_ACK"}) as sub:
        msg = _resend_until(link, send, sub, ours, timeout_s, retries)
    if msg is None:
        raise MissionTransferError(f"mission clear: no MISSION_ACK after {retries + 1} MISSION_CLEAR_ALLs")
    if msg.type != mavlink.MAV_MISSION_ACCEPTED:
        raise MissionRejectedByVehicle(
            f"mission clear refused by the vehicle: {enum_name('MAV_MISSION_RESULT', msg.type)}", msg.type
        )


def set_current(link: Link, seq: int, *, timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = DEFAULT_RETRIES) -> None:
    """Make `seq` the current mission item (MAV_CMD_DO_SET_MISSION_CURRENT; MISSION_SET_CURRENT fallback)."""
    try:
        link.command_long(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (seq,), timeout_s=timeout_s, retries=retries)
        return
    except CommandFailed as exc:
        if exc.result != mavlink.MAV_RESULT_UNSUPPORTED:
            raise

    def send() -> None:
        link.send(link.mav.mission_set_current_encode(link.target_system, link.target_component, seq))

    with link.subscribe({"MISSION_CURRENT"}, predicate=lambda m: m.seq == seq) as sub:
        if _resend_until(link, send, sub, lambda m: True, timeout_s, retries) is None:
            raise LinkTimeout(f"MISSION_SET_CURRENT {seq}: no MISSION_CURRENT with seq {seq}")


# ---------------------------------------------------------------------------------------------- fence and rally


def _same_item(a: MissionItem, b: MissionItem) -> bool:
    """A fence or rally item read back as sent (float32 params, exact x/y)."""
    return (a.command, a.x, a.y) == (b.command, b.x, b.y) and all(
        same_float32(p, q) for p, q in zip((*a.params, a.z), (*b.params, b.z), strict=True)
    )


def upload_plan_items(
    link: Link, items: Sequence[MissionItem], mission_type: int, *, verify: bool = True
) -> UploadResult:
    """Upload MISSION_TYPE_FENCE or _RALLY items (seq from 0, no home; none clears them) and, if ``verify``, read
    them back: MissionVerifyError naming the first item that differs."""
    what = "fence" if mission_type == MISSION_TYPE_FENCE else "rally"
    wire = [dataclasses.replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items)]
    if not wire:
        clear(link, mission_type=mission_type)
        upload_s, resends = 0.0, 0
    else:
        upload_s, resends = upload_items(link, wire, mission_type=mission_type)
    if not verify:
        return UploadResult(len(wire), upload_s, False, resends)
    got, download_s = download_items(link, mission_type=mission_type)
    if len(got) != len(wire):
        raise MissionVerifyError(f"uploaded {what} differs on read-back: {len(wire)} items sent, {len(got)} stored")
    for a, b in zip(wire, got, strict=True):
        if not _same_item(a, b):
            raise MissionVerifyError(
                f"uploaded {what} differs on read-back at item {a.seq} ({command_name(a.command)})"
            )
    return UploadResult(len(wire), upload_s, True, resends, download_s)


def upload_fence(link: Link, fence: Fence, *, verify: bool = True) -> UploadResult:
    """The fence's polygons and circles as MISSION_TYPE_FENCE (an empty fence clears the vehicle's)."""
    return upload_plan_items(link, fence_items(fence), MISSION_TYPE_FENCE, verify=verify)


def upload_rally(link: Link, points: Sequence[RallyPoint], *, verify: bool = True) -> UploadResult:
    """Rally points as MISSION_TYPE_RALLY (none clears the vehicle's)."""
    return upload_plan_items(link, rally_items(tuple(points)), MISSION_TYPE_RALLY, verify=verify)


def download_fence(link: Link) -> Fence:
    """The vehicle's stored fence zones; MissionTransferError if it cannot be read or is not one."""
    items, _ = download_items(link, mission_type=MISSION_TYPE_FENCE)
    try:
        return parse_fence(tuple(dataclasses.replace(it, seq=i) for i, it in enumerate(items)))
    except FenceItemsError as exc:
        raise MissionTransferError(f"the vehicle's fence items are not a fence: {exc}") from None


def download_rally(link: Link, home_alt_m: float = 0.0) -> tuple[RallyPoint, ...]:
    """The vehicle's rally points (altitudes above home; AMSL items converted with ``home_alt_m``)."""
    items, _ = download_items(link, mission_type=MISSION_TYPE_RALLY)
    try:
        return parse_rally(tuple(items), home_alt_m)
    except FenceItemsError as exc:
        raise MissionTransferError(f"the vehicle's rally items are not rally points: {exc}") from None


ARDUPILOT_FENCE_PARAMS = ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_RADIUS", "FENCE_ALT_MAX", "FENCE_ALT_MIN")


def read_vehicle_limits(link: Link, fallback: ArenaLimits, *, timeout_s: float = 0.5) -> ArenaLimits:
    """The vehicle's fence (:meth:`ArenaLimits.from_params`) from ArduPilot's FENCE_* or PX4's GF_* parameters,
    the ``fallback`` for what it does not report."""
    px4 = link.vehicle is not None and link.vehicle.is_px4
    params: dict[str, float] = {}
    for name in PX4_FENCE_PARAMS if px4 else ARDUPILOT_FENCE_PARAMS:
        try:
            params[name] = link.param_read(name, timeout_s=timeout_s, retries=2)
        except LinkError:
            pass
    return ArenaLimits.from_params(params, fallback)
