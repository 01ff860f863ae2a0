"""What the autopilot tells the MAVLink side, as plain values the endpoint drains and broadcasts."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT to broadcast."""

    severity: int
    text: str


@dataclass(frozen=True)
class ItemReached:
    """A MISSION_ITEM_REACHED to broadcast."""

    seq: int


@dataclass(frozen=True)
class MissionCurrentChanged:
    """MISSION_CURRENT should be broadcast now."""
