"""ArduCopter's GCS failsafe: FS_GCS_ENABLE / FS_GCS_TIMEOUT / SYSID_MYGCS, watched on the wall clock.

The timer starts with the first HEARTBEAT from the ground station whose system id is SYSID_MYGCS (as
ArduCopter, the failsafe never fires for a vehicle that has not seen its GCS). When no such heartbeat has come
for FS_GCS_TIMEOUT seconds *of wall time* (the GCS heartbeats in wall time: at ``--speedup K`` the vehicle flies
K x that many sim seconds before reacting) the failsafe triggers once; the next heartbeat clears it (the mode is
not restored, as ArduCopter). What the vehicle then does is :meth:`Autopilot.gcs_failsafe
<vehicle_sim.autopilot.autopilot.Autopilot.gcs_failsafe>`, by FS_GCS_ENABLE:

| FS_GCS_ENABLE | ArduCopter | here |
|---|---|---|
| 0 | disabled | disabled (default, as ArduCopter) |
| 1 | RTL | RTL |
| 2 | RTL, or continue the mission in AUTO (deprecated) | the same |
| 3 | SmartRTL or RTL | RTL (there is no SmartRTL path) |
| 4 | SmartRTL or LAND | LAND (there is no SmartRTL path) |
| 5 | LAND | LAND |
| 6 | AUTO DO_LAND_START or RTL | AUTO from the mission's DO_LAND_START (the nearest), else RTL |
| 7 | BRAKE or LAND | LAND (there is no BRAKE mode) |
"""

from __future__ import annotations

import time
from collections.abc import Callable

from vehicle_sim.autopilot.modes import LAND, RTL

ACTION_MODE: dict[int, int] = {1: RTL, 2: RTL, 3: RTL, 4: LAND, 5: LAND, 6: RTL, 7: LAND}
"""The mode each FS_GCS_ENABLE value flies, when this vehicle has no better option (see the table above)."""
CONTINUE_IN_AUTO = 2
"""FS_GCS_ENABLE value that lets a mission in AUTO go on."""
LAND_START = 6
"""FS_GCS_ENABLE value that flies the mission's landing sequence (DO_LAND_START) when it has one."""

LOST, REGAINED = "lost", "regained"


class GcsFailsafe:
    """When the ground station's heartbeats stop (``lost``) and come back (``regained``), on an injected clock."""

    def __init__(self, now: Callable[[], float] = time.monotonic) -> None:
        self._now = now
        self.last_heard_s: float | None = None
        self.triggered = False

    def heard(self) -> None:
        """A heartbeat from our ground station (system id SYSID_MYGCS)."""
        self.last_heard_s = self._now()

    def check(self, enabled: bool, timeout_s: float) -> str | None:
        """LOST the first time the silence exceeds ``timeout_s``, REGAINED when heartbeats return, else None."""
        if not enabled:
            self.triggered = False  # switched off while triggered: nothing to clear
            return None
        if self.last_heard_s is None:
            return None
        silent = self._now() - self.last_heard_s > timeout_s
        if silent and not self.triggered:
            self.triggered = True
            return LOST
        if not silent and self.triggered:
            self.triggered = False
            return REGAINED
        return None
