"""Real logs no one here made (/work/shared/data, see its READMEs), through ``gcs learn`` as a user runs it: an
ArduCopter 4.0.3 DataFlash log of a LOITER hover in place is learned (a hover is a subgoal), a real Solo-era
telemetry log of seven arm/disarm cycles gives its flights with a kind per subgoal, ``--joint`` over flights of
different routes names them as not fitting, and every refusal of a damaged real log or a PX4 bench log is one line
naming the file, exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from groundstation.learning.kinds import KINDS
from tests.groundstation.gcs_process import run_gcs

ARDUPILOT = Path("/work/shared/data/ardupilot")
PX4 = Path("/work/shared/data/px4")
HOVER_BIN = ARDUPILOT / "ape_loiter_ac403.bin"
SOLO_TLOG = ARDUPILOT / "dronekit_flight_replay.tlog"


def errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("gcs: error:")]


def test_a_real_arducopter_4_hover_in_place_is_learned_as_one_held_subgoal():
    proc = run_gcs("learn", str(HOVER_BIN), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["frame"] == "3d" and out["home"]["source"] == "log"  # ORGN type 1 of ArduCopter 4.0
    assert out["home"]["lat"] == pytest.approx(35.67155, abs=1e-4)
    (hover,) = out["subgoals"]  # take-off, about 50 s of LOITER within 2 m, landing: one point demonstrated
    assert hover["hold_s"] >= 30.0 and hover["support"] == 1.0
    assert abs(hover["x"]) < 2.0 and abs(hover["y"]) < 2.0 and 0.5 < hover["z"] < 3.0
    assert "log_mission" not in out  # flown by hand: no mission in the log


def test_a_real_telemetry_log_gives_its_flights_with_a_kind_per_subgoal():
    proc = run_gcs("learn", str(SOLO_TLOG), "--jsonl")
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(t) for t in proc.stdout.splitlines()]
    assert [x["flight"] for x in lines] == [1, 2, 5, 6, 7]  # flights 3 and 4 hold nothing to learn
    for x in lines:
        assert x["home"]["lat"] == pytest.approx(-35.3623, abs=1e-3)
        assert x["subgoals"] and all(s["kind"] in KINDS for s in x["subgoals"])
        assert "log_mission" not in x  # the README: the mission was not uploaded in this log
        assert len(x["subgoals"]) <= 8


def test_joint_over_real_flights_of_different_routes_names_them():
    proc = run_gcs("learn", str(SOLO_TLOG), "--joint", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert [f["flight"] for f in out["flights"]] == [1, 2, 5, 6, 7]
    assert not any(f["fits"] for f in out["flights"])  # five different hand-flown routes: none is the route
    assert len(out["misfits"]) == 5
    assert all(m.startswith(f"{SOLO_TLOG} flight ") for m in out["misfits"])
    assert sum("does not fit the route" in line for line in proc.stderr.splitlines()) == 5


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda data: data[:300_000], "a take-off, hover and landing in place"),  # cut after 8 s in the air
        (lambda data: data[-300_000:], "no POS or GPS messages with a position"),  # cut before its formats
        (lambda data: b"", "file is empty"),
    ],
)
def test_a_damaged_real_dataflash_log_is_refused_in_one_line(tmp_path, make, reason):
    damaged = tmp_path / "damaged.bin"
    damaged.write_bytes(make(HOVER_BIN.read_bytes()))
    proc = run_gcs("learn", str(damaged), "--json")
    assert proc.returncode == 2 and json.loads(proc.stdout)["exit_status"] == 2  # --json: the one failure object
    assert proc.stderr.strip().splitlines() == errors(proc.stderr)  # nothing else: pymavlink's chatter held back
    (line,) = errors(proc.stderr)
    assert line.startswith(f"gcs: error: {damaged}: ") and reason in line


def test_every_real_log_that_cannot_be_learned_is_one_line_and_the_others_are_learned():
    files = [HOVER_BIN, SOLO_TLOG, PX4 / "sample_log_small.ulg", PX4 / "sample_px4_events.ulg"]
    proc = run_gcs("learn", *map(str, files), "--jsonl", "--workers", "1")
    assert proc.returncode == 2
    learned = {Path(json.loads(t)["file"]).name for t in proc.stdout.splitlines()}
    assert learned == {HOVER_BIN.name, SOLO_TLOG.name}
    refused = errors(proc.stderr)
    assert [r.split(": ")[2] for r in refused] == [
        str(PX4 / "sample_log_small.ulg"),
        str(PX4 / "sample_px4_events.ulg"),
    ]
    assert "Traceback" not in proc.stderr
