"""A learned mission carries the settings it was learned with (in the .plan, the .waypoints and the tlog of its
flight), and `gcs review --demo` re-learns with them."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from pymavlink import mavwp
from rerun.chunk import RrdReader

from groundstation.flight.log import flightlog_from_tlog
from groundstation.learning.pipeline import LearnSettings
from groundstation.mission.files import read_mission
from groundstation.mission.provenance import ProvenanceError, settings_from_record
from tests.groundstation.gcs_process import run_gcs

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def gcs(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return run_gcs(*args, cwd=cwd, timeout=300)


def test_mission_files_record_the_learning_settings(tmp_path: Path) -> None:
    for suffix in (".plan", ".waypoints"):
        out = tmp_path / f"m{suffix}"
        proc = gcs(
            "learn",
            str(MISSIONS / "square.csv"),
            "--out",
            str(out),
            "--eta",
            "3",
            "--sweeps",
            "20",
            "--seed",
            "5",
            "--controller",
            "lqr",
        )
        assert proc.returncode == 0, proc.stderr
        record = read_mission(out).provenance
        assert record is not None and record["demonstration"] == "square.csv"
        settings = settings_from_record(record)
        assert (settings.eta, settings.sweeps, settings.seed, settings.controller.name) == (3.0, 20, 5, "lqr")
        assert settings == LearnSettings(eta=3.0, sweeps=20, seed=5, controller=settings.controller)
    plan = json.loads((tmp_path / "m.plan").read_text())
    assert plan["bnirl"]["settings"]["eta"] == 3.0 and plan["fileType"] == "Plan"
    loader = mavwp.MAVWPLoader()  # what MAVProxy's wp load uses: the comment line is skipped
    assert loader.load(str(tmp_path / "m.waypoints")) == len(read_mission(tmp_path / "m.waypoints"))


def test_unusable_records_are_refused_whole() -> None:
    with pytest.raises(ProvenanceError):
        settings_from_record({"version": 1, "settings": {"eta": -1.0}})
    with pytest.raises(ProvenanceError):
        settings_from_record({"version": 1, "settings": {"controller": "lqr"}})
    tolerant = settings_from_record({"version": 2, "settings": {"sweeps": 7, "from_the_future": True}})
    assert tolerant == LearnSettings(sweeps=7)


@pytest.mark.slow
def test_review_relearns_with_the_settings_of_the_flown_mission(tmp_path: Path) -> None:
    plan, tlog, rrd = tmp_path / "one.plan", tmp_path / "f.tlog", tmp_path / "r.rrd"
    # alpha 0.3 makes one subgoal of the square's four: a review with default settings would show four
    assert gcs("learn", str(MISSIONS / "square.csv"), "--alpha", "0.3", "--out", str(plan)).returncode == 0
    fly = gcs("fly", str(plan), "--speedup", "40", "--tlog", str(tlog), "--quiet", cwd=tmp_path)
    assert fly.returncode == 0, fly.stderr
    assert flightlog_from_tlog(str(tlog)).provenance == read_mission(plan).provenance
    review = gcs("review", str(tlog), "--rrd", str(rrd), "--demo", str(MISSIONS / "square.csv"), "--json")
    assert review.returncode == 0, review.stderr
    chunks = {c.entity_path: c.to_record_batch() for c in RrdReader(rrd).stream()}
    assert len(chunks["/plane/subgoals"].column("Points2D:positions").to_pylist()[0]) == 1
