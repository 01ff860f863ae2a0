"""Any bytes into the demonstration ingest (CSV and tlog): a valid Demonstration or one clean DemoFormatError
naming the file, never a traceback."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.planar import load_demonstration
from groundstation.ingest.track import Demonstration
from groundstation.wire.tlog import TlogWriter

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def ingest_outcome(path: Path) -> tuple[Demonstration | None, list[str]]:
    """Load ``path``: the demonstration (None if refused) and what is wrong with the outcome (empty when it is a
    valid demonstration or one clean, one-line error naming the file)."""
    try:
        demo = load_demonstration(path)
    except DemoFormatError as exc:
        text = str(exc)
        return None, [] if text.startswith(str(path)) and "\n" not in text else [f"unclean error {text!r}"]
    problems = []
    if not (isinstance(demo, Demonstration) and demo.n >= 10):
        problems.append("not a demonstration of at least 10 samples")
    elif not (np.all(np.isfinite(demo.pose)) and np.all(np.isfinite(demo.vel))):
        problems.append("non-finite pose or velocity")
    return demo, problems


CELLS = st.sampled_from(
    [
        "0",
        "1.5",
        "-2",
        "nan",
        "inf",
        "1e308",
        "1e309",
        "",
        " ",
        "x",
        "0.1",
        "3",
        "é",
        "\x00",
        "t",
        "y",
        "z",
        "theta",
        "vy",
        "1,2",
    ]
)


@SETTINGS
@given(data=st.binary(max_size=800), suffix=st.sampled_from([".csv", ".tlog"]))
def test_any_bytes_give_a_demonstration_or_a_clean_error(data: bytes, suffix: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"demo{suffix}"
        path.write_bytes(data)
        _, problems = ingest_outcome(path)
    assert problems == []


@SETTINGS
@given(
    header=st.lists(
        st.sampled_from(["t", "y", "z", "theta", "vy", "vz", "omega", "T", "extra", ""]), min_size=1, max_size=8
    ),
    rows=st.lists(st.lists(CELLS, min_size=1, max_size=8), max_size=30),
    increasing=st.booleans(),
)
def test_csv_shaped_text(header: list[str], rows: list[list[str]], increasing: bool) -> None:
    lines = [",".join(header)]
    for k, row in enumerate(rows):
        lines.append(",".join([f"{0.05 * k:.2f}" if increasing else row[0], *row[1:]]))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "demo.csv"
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        _, problems = ingest_outcome(path)
    assert problems == []


@pytest.fixture(scope="module")
def real_tlog(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """A short tlog a ground station would record: heartbeats, LOCAL_POSITION_NED and ATTITUDE at 20 Hz."""
    path = tmp_path_factory.mktemp("tlog") / "demo.tlog"
    packer = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with TlogWriter(path) as tlog:
        for k in range(60):
            t_ms = 50 * k
            if k % 20 == 0:
                tlog.write(mavlink.MAVLink_heartbeat_message(2, 3, 0, 5, 4, 3).pack(packer), 1.7e9 + k / 20)
            roll = 0.5 * math.sin(k / 10)
            tlog.write(mavlink.MAVLink_attitude_message(t_ms, roll, 0, 0, 0.05, 0, 0).pack(packer), 1.7e9 + k / 20)
            tlog.write(
                mavlink.MAVLink_local_position_ned_message(t_ms, 0, 0.01 * k, -1.0, 0, 0.2, 0).pack(packer),
                1.7e9 + k / 20,
            )
    return path.read_bytes()


def test_the_intact_tlog_is_a_demonstration(real_tlog: bytes, tmp_path: Path) -> None:
    path = tmp_path / "demo.tlog"
    path.write_bytes(real_tlog)
    demo, problems = ingest_outcome(path)
    assert problems == []
    assert demo is not None and demo.pose[:, 1] == pytest.approx(np.ones(demo.n), abs=1e-9)


@SETTINGS
@given(
    flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=20),
    cut=st.integers(0, 10**6) | st.none(),
)
def test_a_mutated_tlog_gives_a_demonstration_or_a_clean_error(
    real_tlog: bytes, flips: list[tuple[int, int]], cut: int | None
) -> None:
    data = bytearray(real_tlog)
    for where, value in flips:
        data[where % len(data)] = value
    if cut is not None:
        data = data[: cut % (len(data) + 1)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "demo.tlog"
        path.write_bytes(bytes(data))
        _, problems = ingest_outcome(path)
    assert problems == []
