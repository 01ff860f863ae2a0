"""Fixtures of the review tests: real learning runs and one real flight (the flip), read back from files."""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from groundstation.flight.log import FlightLog, flightlog_from_tlog
from groundstation.learning.pipeline import LearnResult, LearnSettings, learn_file

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


@pytest.fixture(scope="session")
def learned_flip() -> LearnResult:
    """The flip demonstration learned as ``gcs fly`` learns it."""
    return learn_file(MISSIONS / "flip.csv", LearnSettings())[0]


@pytest.fixture(scope="session")
def learned_square() -> LearnResult:
    """The square demonstration learned with a short sampler run."""
    return learn_file(MISSIONS / "square.csv", LearnSettings(sweeps=20))[0]


@pytest.fixture(scope="session")
def flown_flip(tmp_path_factory) -> FlightLog:
    """The flip flown by the bundled SITL through ``gcs fly``, read back from its telemetry log."""
    tlog = tmp_path_factory.mktemp("flip") / "flip.tlog"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation.cli.main",
            "fly",
            str(MISSIONS / "flip.csv"),
            "--speedup",
            "40",
            "--tlog",
            str(tlog),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tlog.parent,
    )
    assert proc.returncode == 0, proc.stderr
    return flightlog_from_tlog(str(tlog))


def as_python(column: pa.Array) -> list:
    """Column values as Python objects; durations and timestamps as float seconds (they are nanoseconds)."""
    if pa.types.is_duration(column.type) or pa.types.is_timestamp(column.type):
        return (column.cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9).tolist()
    return column.to_pylist()


def read_recording(rrd: Path) -> dict[str, dict[str, list]]:
    """Every entity of a recording: ``column name -> values`` over all its chunks (static and temporal)."""
    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for chunk in RrdReader(rrd).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            out[chunk.entity_path][name].extend(as_python(batch.column(name)))
    return out


def blueprint_columns(rrd: Path, column: str) -> list:
    """All values of one column (e.g. ``ViewBlueprint:display_name``) in the recording's default blueprint."""
    reader = RrdReader(rrd)
    (store,) = reader.blueprints()
    values = []
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if column in batch.schema.names:
            values.extend(batch.column(column).to_pylist())
    return values
