"""The mission traffic of a generated telemetry log: the transfer of the plan's mission (an upload by the ground
station or a download from the vehicle, MISSION_ITEM_INT or legacy MISSION_ITEM) and what the vehicle reports
while flying it (MISSION_CURRENT once a second, MISSION_ITEM_REACHED and ``Reached command #N`` at each waypoint).

The protocol follows the MAVLink mission protocol as the ground stations run it: upload = GCS ``MISSION_COUNT``,
vehicle ``MISSION_REQUEST_INT`` (``MISSION_REQUEST`` for float items) per item, GCS item, vehicle
``MISSION_ACK``; download = GCS ``MISSION_REQUEST_LIST``, vehicle ``MISSION_COUNT``, GCS request per item,
vehicle item, GCS ``MISSION_ACK``. The vehicle is system 1 component 1, the ground station 255/190.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from groundstation.testing.flown_mission import current_items, mission_items, reached_reports
from groundstation.testing.synthetic3d import LogRows

MISSION_AT_S = 5.0
"""Time since power-up at which the mission is transferred (on the ground, before the first arming)."""
VEHICLE, GCS = (1, 1), (255, 190)


class MissionTraffic:
    """The mission messages of a log, row by row (module docstring)."""

    def __init__(self, rows: LogRows, mode: str, float_items: bool, mav) -> None:
        if mode not in ("upload", "download"):
            raise ValueError(f"mission must be 'upload' or 'download', got {mode!r}")
        self.mav = mav
        self.items = mission_items(rows)
        self.mode = mode
        self.float_items = float_items
        self.current = current_items(rows)
        self.t_s = rows.t_s
        self.transfer_row = int(np.searchsorted(rows.t_s, MISSION_AT_S))
        reports = reached_reports(rows)
        rows_at = np.searchsorted(rows.t_s, np.array([t for t, _ in reports]))
        self.reached: dict[int, list[int]] = {}
        for row, (_, seq) in zip(rows_at.tolist(), reports, strict=True):
            self.reached.setdefault(row, []).append(seq)

    def _item_message(self, item, target: tuple[int, int]):
        if self.float_items:
            return item.to_float_message(*target)
        return item.to_message(*target)

    def _request(self, seq: int, target: tuple[int, int]):
        if self.float_items:
            return self.mav.MAVLink_mission_request_message(*target, seq, 0)
        return self.mav.MAVLink_mission_request_int_message(*target, seq, 0)

    def transfer(self) -> Iterator[tuple[object, int]]:
        """The whole transfer, ``(message, source system)``."""
        mav, n = self.mav, len(self.items)
        if self.mode == "upload":
            yield mav.MAVLink_mission_count_message(*VEHICLE, n, 0), GCS[0]
            for item in self.items:
                yield self._request(item.seq, GCS), VEHICLE[0]
                yield self._item_message(item, VEHICLE), GCS[0]
            yield mav.MAVLink_mission_ack_message(*GCS, 0, 0), VEHICLE[0]
            return
        yield mav.MAVLink_mission_request_list_message(*VEHICLE, 0), GCS[0]
        yield mav.MAVLink_mission_count_message(*GCS, n, 0), VEHICLE[0]
        for item in self.items:
            yield self._request(item.seq, VEHICLE), GCS[0]
            yield self._item_message(item, GCS), VEHICLE[0]
        yield mav.MAVLink_mission_ack_message(*VEHICLE, 0, 0), GCS[0]

    def at_row(self, i: int) -> Iterator[tuple[object, int]]:
        """What is sent at row ``i`` (after its position messages)."""
        mav = self.mav
        if i == self.transfer_row:
            yield from self.transfer()
        for seq in self.reached.get(i, ()):
            yield mav.MAVLink_mission_item_reached_message(seq), VEHICLE[0]
            yield mav.MAVLink_statustext_message(mav.MAV_SEVERITY_INFO, f"Reached command #{seq}".encode()), VEHICLE[0]
        if i % 10 == 0 and i >= self.transfer_row:
            yield mav.MAVLink_mission_current_message(int(self.current[i])), VEHICLE[0]
