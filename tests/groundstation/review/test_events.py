"""One event per happening: duplicate reports folded, everything else kept."""

from __future__ import annotations

from groundstation.flight.log import Event
from groundstation.review.events import one_per_happening


def ev(t: float, text: str) -> Event:
    return Event(t, 1e9 + t, text)


def test_a_waypoint_reported_twice_is_listed_once_as_mission_item_reached() -> None:
    events = [ev(4.4, "reached mission item 1"), ev(4.4, "Reached command #1"), ev(5.0, "Reached command #2")]
    kept = [e.text for e in one_per_happening(events)]
    # the text for item 2 has no structured report beside it: it is the only record, so it stays
    assert kept == ["reached mission item 1", "Reached command #2"]


def test_mode_and_arming_texts_fold_into_the_next_heartbeat_within_the_window() -> None:
    events = [
        ev(1.1, "Mode GUIDED"),
        ev(2.0, "GUIDED, disarmed"),
        ev(2.0, "Arming motors"),
        ev(3.0, "GUIDED, armed"),
        ev(3.0, "Mode AUTO"),
        ev(9.0, "AUTO, armed"),
        ev(9.5, "Land complete"),
    ]
    kept = [e.text for e in one_per_happening(events)]
    # "Mode AUTO" is 6 s before its heartbeat: not the same report any more, so it is kept
    assert kept == ["GUIDED, disarmed", "GUIDED, armed", "Mode AUTO", "AUTO, armed", "Land complete"]


def test_a_real_flight_has_each_reached_item_once(flown_flip) -> None:
    kept = one_per_happening(flown_flip.events)
    reached = [e.text for e in kept if "reached" in e.text.lower()]
    assert sorted(reached) == sorted(f"reached mission item {s}" for _, _, s in flown_flip.reached)
    assert len(kept) < len(flown_flip.events)
    assert {e.text for e in flown_flip.events if "complete" in e.text} <= {e.text for e in kept}
