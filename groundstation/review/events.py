"""One event per happening: the flight log's events with the duplicate reports of one happening folded.

A telemetry log reports many happenings twice: a waypoint as MISSION_ITEM_REACHED ("reached mission
item 3") and as the autopilot's STATUSTEXT ("Reached command #3"); a mode change or arming as a
STATUSTEXT ("Mode AUTO", "Arming motors") and by the next heartbeat ("AUTO, armed"). The structured
report is kept (it is what every autopilot sends); a text that says nothing more within
:data:`WINDOW_S` of it is dropped. Texts that say something else are all kept.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from groundstation.flight.log import Event

WINDOW_S = 2.0
"""Reports of one happening arrive within this much vehicle time of each other (heartbeats are 1 Hz)."""

_REACHED_ITEM = re.compile(r"^reached mission item (\d+)$")
_REACHED_TEXT = re.compile(r"^reached command #?(\d+)$", re.IGNORECASE)
_HEARTBEAT = re.compile(r"^([A-Z_]+|mode \d+), (armed|disarmed)$")
_MODE_TEXT = re.compile(r"^mode ([A-Z_]+)$", re.IGNORECASE)
_ARMING_TEXT = re.compile(r"^(arming|disarming) motors", re.IGNORECASE)


def structured_keys(event: Event) -> frozenset[tuple]:
    """What a structured report (MISSION_ITEM_REACHED, a heartbeat's mode and arming) says happened."""
    if m := _REACHED_ITEM.match(event.text):
        return frozenset({("reached", int(m.group(1)))})
    if m := _HEARTBEAT.match(event.text):
        return frozenset({("mode", m.group(1).upper()), ("armed", m.group(2) == "armed")})
    return frozenset()


def text_keys(event: Event) -> frozenset[tuple]:
    """What an autopilot text says happened, where it is one of the known duplicates (else empty)."""
    if m := _REACHED_TEXT.match(event.text):
        return frozenset({("reached", int(m.group(1)))})
    if m := _MODE_TEXT.match(event.text):
        return frozenset({("mode", m.group(1).upper())})
    if m := _ARMING_TEXT.match(event.text):
        return frozenset({("armed", m.group(1).lower() == "arming")})
    return frozenset()


def one_per_happening(events: Sequence[Event], window_s: float = WINDOW_S) -> list[Event]:
    """``events`` without the texts that only repeat a structured report within ``window_s``."""
    structured = [(e.t_boot_s, structured_keys(e)) for e in events]
    out = []
    for e in events:
        keys = text_keys(e)
        covered = bool(keys) and all(
            any(key in ks and abs(t - e.t_boot_s) <= window_s for t, ks in structured) for key in keys
        )
        if not covered:
            out.append(e)
    return out
