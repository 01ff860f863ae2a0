"""Fixtures for the vehicle_sim tests: the real SITL as a subprocess, real pymavlink peers over loopback, and the
real Vehicle in process with a fake wall clock."""

from __future__ import annotations

import pytest

from tests.vehicle_sim.harness import InProcessVehicle
from tests.vehicle_sim.peer import Sitl, start_sitl


@pytest.fixture
def sitl(tmp_path):
    """A fresh SITL at 10x with its GCS link; stopped afterwards."""
    started: list[Sitl] = []

    def make(*extra: str, speedup: str = "10", connect_gcs: bool = True) -> Sitl:
        s = start_sitl(tmp_path, *extra, speedup=speedup, connect_gcs=connect_gcs)
        started.append(s)
        return s

    yield make
    for s in started:
        s.stop()
    for s in started:  # whatever the test did, no input may have made the vehicle's handlers raise
        escaped = [line for line in s.stderr_lines if "Ignored bad" in line or "Traceback" in line]
        assert not escaped, escaped


@pytest.fixture
def vehicle():
    """Factory: vehicle(params={...}, **SimOptions) -> an InProcessVehicle; closed afterwards."""
    made: list[InProcessVehicle] = []

    def make(**kwargs) -> InProcessVehicle:
        v = InProcessVehicle(**kwargs)
        made.append(v)
        return v

    yield make
    for v in made:
        v.close()
