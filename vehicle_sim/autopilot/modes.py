"""ArduCopter flight-mode numbers (HEARTBEAT.custom_mode), taken from pymavlink's table, never spelled by hand.

The SITL flies five of ArduCopter's modes; every other ArduCopter mode number is refused (DENIED).
"""

from __future__ import annotations

import os

# mavutil loads a default dialect at import: make it the one the SITL already uses (MAVLink 2 ardupilotmega)
os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")
from pymavlink import mavutil  # noqa: E402

_NUMBER_OF = {name: number for number, name in mavutil.mode_mapping_acm.items()}

AUTO = _NUMBER_OF["AUTO"]
GUIDED = _NUMBER_OF["GUIDED"]
LOITER = _NUMBER_OF["LOITER"]
RTL = _NUMBER_OF["RTL"]
LAND = _NUMBER_OF["LAND"]

FLOWN = frozenset({AUTO, GUIDED, LOITER, RTL, LAND})
"""The modes this vehicle implements."""


def mode_name(number: int) -> str:
    """ArduCopter's name of a mode number ('MODE_<n>' for a number ArduCopter does not have)."""
    return mavutil.mode_mapping_acm.get(number, f"MODE_{number}")
