"""The minimum-altitude fence in flight, as the operator hears of it: a guided target below the floor is refused
naming the floor, and sinking through it is a breach named "floor" that returns home (FENCE_ACTION 1); and the
fence's judged position is a value (immutable, equal by its fields)."""

from __future__ import annotations

import dataclasses

import pytest

from tests.vehicle_sim.autopilot.test_autopilot import RTL, Flight
from vehicle_sim.autopilot import fence as fn


def test_sinking_through_the_floor_is_a_floor_breach_that_returns_home():
    f = Flight(DISARM_DELAY=0, FENCE_ENABLE=1, FENCE_TYPE=8, FENCE_ALT_MIN=0.6, FENCE_ACTION=1)
    f.take_off(1.2)
    assert f.ap.floor_armed
    assert f.ap.destination_refusal(0.0, 0.3) == "outside the floor fence"
    assert f.ap.destination_refusal(0.0, 0.7) == ""
    f.ap.hold_z = 0.3  # sink below the floor as a downdraft would
    assert f.run(20, lambda: f.ap.mode == RTL)
    assert "Fence breach: floor, RTL" in f.texts()


def test_where_is_a_value():
    a = fn.Where(1.0, 2.0, 3.0)
    assert a == fn.Where(1.0, 2.0, 3.0) and hash(a) == hash(fn.Where(1.0, 2.0, 3.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.alt_m = 0.0  # type: ignore[misc]
