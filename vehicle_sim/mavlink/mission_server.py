"""Vehicle side of the MAVLink mission protocol (upload, download, clear), per the spec.

* Upload goes into a staging buffer that replaces the mission only when the last
  item has been received and checked (then MISSION_ACK ACCEPTED with the plan's
  opaque id); any error ACK, a cancel or a timeout leaves the old mission as it was.
* Items are requested with MISSION_REQUEST_INT, re-requested after
  ``RETRY_S`` of wall time without progress, and the transfer is cancelled
  (MISSION_ACK OPERATION_CANCELLED) after ``GIVE_UP_S`` of silence.
* The transfer partner is the (link address, sysid, compid) that sent MISSION_COUNT:
  a duplicate MISSION_COUNT from it restarts the transfer (item 0 re-requested; the
  old mission is still intact); a COUNT or item from anyone else during a transfer,
  even a second ground station with the same ids on another address (255/190 is
  also QGroundControl's default), is answered DENIED. Out-of-sequence
  items are dropped (the retry timer re-requests). The final item received
  again after completion is re-ACKed; a late duplicate of an earlier item of
  that upload is ignored (it carries no error to report).
* MISSION_ITEM (legacy, float) is accepted like MISSION_ITEM_INT; download
  answers MISSION_REQUEST_INT with MISSION_ITEM_INT and the legacy MISSION_REQUEST
  with MISSION_ITEM (float), as ArduPilot and PX4 do, for any seq in range, seq 0
  being the live home (ArduPilot convention).
* An item is checked completely before it is staged (non-finite or out-of-range
  parameters -> the matching INVALID_PARAMn), so accepting a mission cannot fail
  half-way: the stored mission is replaced whole, or not at all.
* mission_type FENCE and RALLY (ArduPilot's ``MissionItemProtocol_Fence`` / ``_Rally``): the same protocol,
  items from seq 0 (no home), each checked as it arrives (:mod:`vehicle_sim.protocol.geofence`), the whole set
  when the last arrives (an incomplete polygon: MAV_MISSION_ERROR, as ArduPilot); stored whole on the final
  ACCEPTED and enforced from then on; downloads return them; an empty upload or a clear removes them;
  MISSION_CLEAR_ALL with MAV_MISSION_TYPE_ALL clears all three.

All replies are addressed to the sender's sysid/compid and sent back on the
link (peer address) the request came from. Timers read the injected ``now``
(wall seconds; ``time.monotonic`` by default).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.mission_store import MAX_ITEMS, mission_id, validate_item
from vehicle_sim.mavlink.guided import GUIDED_ITEM_CURRENT
from vehicle_sim.protocol.geodesy import Home, lat_to_north_m
from vehicle_sim.protocol.geofence import (
    MAX_FENCE_ITEMS,
    MAX_RALLY_POINTS,
    FenceItemsError,
    check_fence_item,
    check_rally_item,
)
from vehicle_sim.protocol.mission_item import MissionItem, home_item

RETRY_S = 0.25
"""Re-request an item after this much wall time without it (spec: 250 ms for plan items)."""
GIVE_UP_S = 5.0
"""Cancel an upload after this much wall time without progress."""

MT_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
MT_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
MT_RALLY = mavlink.MAV_MISSION_TYPE_RALLY
MT_ALL = mavlink.MAV_MISSION_TYPE_ALL


@dataclass
class Upload:
    """An upload in progress."""

    partner: tuple[int, int]
    link: Hashable
    count: int
    mission_type: int = MT_MISSION
    next_seq: int = 0
    items: list[MissionItem] = field(default_factory=list)
    last_activity_s: float = 0.0
    last_request_s: float = 0.0


class MissionServer:
    """Mission protocol state machine; calls back into the vehicle to read or swap the mission."""

    def __init__(
        self,
        send: Callable[[object, Any], None],  # (message, the link it came from: opaque here)
        home: Callable[[], Home],
        current_items: Callable[[], tuple[MissionItem, ...]],
        current_plan_id: Callable[[], int],
        accept: Callable[[tuple[MissionItem, ...], int], None],
        may_clear: Callable[[], bool],
        say: Callable[[str], None],
        now: Callable[[], float] = time.monotonic,
        planar: bool = True,
        other_items: Callable[[int], tuple[MissionItem, ...]] = lambda mt: (),
        accept_other: Callable[[int, tuple[MissionItem, ...]], None] = lambda mt, items: None,
        live_home: Callable[[], Home] | None = None,
    ) -> None:
        """``planar``: locations must lie on the planar vehicle's east axis (False for the 3-D vehicle).
        ``other_items(mt)``: the stored fence or rally items; ``accept_other(mt, items)`` stores a complete
        fence / rally upload (raises FenceItemsError for a set that is not one)."""
        self._live_home = live_home or home
        self._other_items = other_items
        self._accept_other = accept_other
        self._planar = planar
        self._send = send  # send(msg, link)
        self._home = home
        self._items = current_items
        self._plan_id = current_plan_id
        self._accept = accept
        self._may_clear = may_clear
        self._say = say
        self._now = now
        self.upload: Upload | None = None
        self._last_done: tuple[Hashable, tuple[int, int], int, int] | None = None  # link, partner, last seq, plan

    # ----- replies -------------------------------------------------------------------------
    def _ack(self, link, src: tuple[int, int], result: int, mission_type: int = MT_MISSION, opaque_id: int = 0) -> None:
        # This pymavlink's MISSION_ACK has no opaque_id extension: the plan id is kept internally only.
        self._send(mavlink.MAVLink_mission_ack_message(src[0], src[1], result, mission_type), link)

    def _request(self, up: Upload) -> None:
        up.last_request_s = self._now()
        self._send(
            mavlink.MAVLink_mission_request_int_message(up.partner[0], up.partner[1], up.next_seq, up.mission_type),
            up.link,
        )

    # ----- dispatch ------------------------------------------------------------------------
    def handle(self, msg, link) -> bool:
        """Handle a mission-protocol message; False if ``msg`` is not one."""
        t = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mt = int(getattr(msg, "mission_type", 0) or 0)
        if t == "MISSION_COUNT":
            self._on_count(msg, link, src, mt)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, link, src, mt)
        elif t == "MISSION_REQUEST_LIST":
            self._on_request_list(link, src, mt)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(msg, link, src, mt)
        elif t == "MISSION_CLEAR_ALL":
            self._on_clear(link, src, mt)
        elif t == "MISSION_ACK":
            self._on_ack(msg, link, src)
        elif t in ("MISSION_WRITE_PARTIAL_LIST", "MISSION_REQUEST_PARTIAL_LIST"):
            self._ack(link, src, mavlink.MAV_MISSION_UNSUPPORTED, mt)
        else:
            return False
        return True

    def _on_count(self, msg, link, src, mt: int) -> None:
        count = int(msg.count)
        if mt not in (MT_MISSION, MT_FENCE, MT_RALLY):
            self._ack(link, src, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        up = self.upload
        if up is not None and not _is_partner(up, link, src):
            self._ack(link, src, mavlink.MAV_MISSION_DENIED, mt)
            return
        if count == 0:  # an empty upload clears the mission, as MISSION_CLEAR_ALL does
            self.upload = None
            self._clear(link, src, mt)
            return
        if count > {MT_MISSION: MAX_ITEMS, MT_FENCE: MAX_FENCE_ITEMS, MT_RALLY: MAX_RALLY_POINTS}[mt]:
            self.upload = None
            self._ack(link, src, mavlink.MAV_MISSION_NO_SPACE, mt)
            return
        # New transfer, or the partner's duplicate / restarted COUNT: (re)start from item 0.
        self.upload = Upload(src, link, count, mt, last_activity_s=self._now())
        self._request(self.upload)

    def _on_item(self, msg, link, src, mt: int) -> None:
        up = self.upload
        if mt not in (MT_MISSION, MT_FENCE, MT_RALLY):
            self._ack(link, src, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        if up is None:
            done = self._last_done
            same = done is not None and done[0] == link and done[1] == src
            if same and done is not None and int(msg.seq) == done[2]:
                self._ack(link, src, mavlink.MAV_MISSION_ACCEPTED, mt, done[3])  # our final ACK was lost
            elif same and done is not None and int(msg.seq) < done[2]:
                return  # a late duplicate of the upload just completed (a lossy link): ignored, as PX4 does
            elif int(getattr(msg, "current", 0)) in GUIDED_ITEM_CURRENT:
                return  # ArduPilot's guided-goto item: handled by the vehicle, not the protocol
            else:
                self._ack(link, src, mavlink.MAV_MISSION_ERROR, mt)
            return
        if not _is_partner(up, link, src):
            self._ack(link, src, mavlink.MAV_MISSION_DENIED, mt)
            return
        if mt != up.mission_type:
            self._ack(link, src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)  # an item of another plan: not ours
            return
        seq = int(msg.seq)
        if seq != up.next_seq:
            return  # out of sequence: dropped; the retry timer re-requests the expected item
        item = MissionItem.from_message(msg)
        result, reason = self._check(item, up)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self.upload = None
            self._say(f"Mission rejected: {reason}")
            self._ack(link, src, result, mt)
            return
        up.items.append(item)
        up.next_seq += 1
        up.last_activity_s = self._now()
        if up.next_seq < up.count:
            self._request(up)
            return
        items = tuple(up.items)
        self.upload = None
        if mt != MT_MISSION:
            try:
                self._accept_other(mt, items)
            except FenceItemsError as exc:
                self._say(f"{'Fence' if mt == MT_FENCE else 'Rally'} rejected: {exc}")
                self._ack(link, src, exc.result, mt)
                return
            self._last_done = (link, src, up.count - 1, 0)
            self._ack(link, src, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        plan = mission_id(items) if len(items) > 1 else 0
        self._accept(items, plan)
        self._last_done = (link, src, up.count - 1, plan)
        self._ack(link, src, mavlink.MAV_MISSION_ACCEPTED, mt, plan)

    def _check(self, item: MissionItem, up: Upload) -> tuple[int, str]:
        """MAV_MISSION_RESULT and reason for one received item of the upload ``up``."""
        if up.mission_type == MT_MISSION:
            return validate_item(item, up.count, self._home(), self._planar)
        try:
            (check_fence_item if up.mission_type == MT_FENCE else check_rally_item)(item)
        except FenceItemsError as exc:
            return exc.result, str(exc)
        if self._planar and up.mission_type == MT_RALLY and abs(lat_to_north_m(item.lat_deg, self._home())) > 1.0:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {item.seq}: rally point off the flight line"
        return mavlink.MAV_MISSION_ACCEPTED, ""

    def _on_request_list(self, link, src, mt: int) -> None:
        if self.upload is not None:
            self._ack(link, src, mavlink.MAV_MISSION_DENIED, mt)
            return
        if mt in (MT_FENCE, MT_RALLY):
            self._send(mavlink.MAVLink_mission_count_message(src[0], src[1], len(self._other_items(mt)), mt), link)
            return
        if mt != MT_MISSION:
            self._ack(link, src, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        count = max(1, len(self._items()))
        self._send(mavlink.MAVLink_mission_count_message(src[0], src[1], count, mt), link)

    def _on_request(self, msg, link, src, mt: int) -> None:
        if self.upload is not None and _is_partner(self.upload, link, src):
            return  # a request during our own upload from this partner makes no sense: ignore
        legacy = msg.get_type() == "MISSION_REQUEST"
        if mt in (MT_FENCE, MT_RALLY):
            stored = self._other_items(mt)
            seq = int(msg.seq)
            if not 0 <= seq < len(stored):
                self._ack(link, src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)
                return
            it = stored[seq]
            self._send(it.to_float_message(src[0], src[1]) if legacy else it.to_message(src[0], src[1]), link)
            return
        if mt != MT_MISSION:
            self._ack(link, src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        items = self._items()
        seq = int(msg.seq)
        n = max(1, len(items))
        if not 0 <= seq < n:
            self._ack(link, src, mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        it = dataclasses.replace(
            home_item(self._live_home()) if seq == 0 else items[seq],
            current=1 if seq == 0 else 0,
            mission_type=MT_MISSION,
        )
        self._send(it.to_float_message(src[0], src[1]) if legacy else it.to_message(src[0], src[1]), link)

    def _on_clear(self, link, src, mt: int) -> None:
        if mt not in (MT_MISSION, MT_FENCE, MT_RALLY, MT_ALL):
            self._ack(link, src, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self.upload is not None:
            self._ack(link, src, mavlink.MAV_MISSION_DENIED, mt)
            return
        self._clear(link, src, mt)

    def _clear(self, link, src, mt: int) -> None:
        """Clear the stored mission (unless it is being flown in AUTO), fence or rally points; ACK either way."""
        if mt in (MT_FENCE, MT_RALLY):
            self._accept_other(mt, ())
            self._ack(link, src, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        if not self._may_clear():
            self._say("Mission: cannot clear while flying it in AUTO")
            self._ack(link, src, mavlink.MAV_MISSION_DENIED, mt)
            return
        self._accept((), 0)
        if mt == MT_ALL:
            self._accept_other(MT_FENCE, ())
            self._accept_other(MT_RALLY, ())
        self._ack(link, src, mavlink.MAV_MISSION_ACCEPTED, mt)

    def _on_ack(self, msg, link, src) -> None:
        up = self.upload
        if up is not None and _is_partner(up, link, src) and int(msg.type) != mavlink.MAV_MISSION_ACCEPTED:
            self.upload = None  # the partner cancelled / failed the upload: old mission stays
            self._say("Mission upload cancelled by ground station")

    # ----- timers --------------------------------------------------------------------------
    def poll(self) -> None:
        """Re-request on timeout, give up after GIVE_UP_S (wall time: these are about the link)."""
        up = self.upload
        if up is None:
            return
        now = self._now()
        if now - up.last_activity_s >= GIVE_UP_S:
            self.upload = None
            self._say("Mission upload timed out")
            self._ack(up.link, up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            return
        if now - up.last_request_s >= RETRY_S:
            self._request(up)


def _is_partner(up: Upload, link: Hashable, src: tuple[int, int]) -> bool:
    """The transfer partner is one ground station: same link address and same sysid/compid."""
    return up.link == link and up.partner == src
