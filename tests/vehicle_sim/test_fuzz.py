"""A short seeded run of the fuzz campaign (benchmarks/fuzz_sitl.py) against the real SITL subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "fuzz_sitl.py"


def test_seeded_fuzz_run_escapes_nothing_answers_every_command_and_the_mission_completes():
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--packets", "4000", "--seed", "7", "--rate", "1500", "--speedup", "5"],
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout)
    assert report["packets_sent"] == 4000 and report["sitl_alive"]
    assert report["exceptions_escaped"] == 0
    assert report["commands_sent"] > 50 and report["commands_unanswered"] == 0 and report["unexpected_acks"] == 0
    assert report["mission_completed"] is True
    assert report["message_ids_sent"] > 0.9 * report["dialect_message_ids"]
    assert set(report["frames_by_kind"]) >= {
        "valid_any_id",
        "valid_handled",
        "mutated_recrc",
        "bad_crc",
        "truncated",
        "mavlink1",
        "multi",
        "garbage",
    }
