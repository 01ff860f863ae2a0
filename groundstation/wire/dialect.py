"""The MAVLink dialect of the ground station: pymavlink's ``ardupilotmega`` in MAVLink 2 framing.

Importing this module sets ``MAVLINK20`` before pymavlink's ``mavutil`` is first imported (pymavlink reads it
then), so every module of the ground station that speaks MAVLink imports ``mavutil`` and ``mavlink`` from here.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # must precede the first import of pymavlink.mavutil: MAVLink 2 framing

from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mavlink = mavutil.mavlink
"""The pymavlink ardupilotmega MAVLink 2 dialect module used for every message we build."""


def enum_name(enum: str, value: int) -> str:
    """Name of a MAVLink enum value (e.g. MAV_RESULT 3 -> 'MAV_RESULT_UNSUPPORTED'), or ``ENUM_<value>``."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}_{value}"
