"""``gcs learn A B --joint`` as a user runs it: the flights of one route (two in one DataFlash log, the same two in
its telemetry log) learned as one set of subgoals with one visit order and one mission, a flight of another route
named as not fitting, files that cannot be read named on stderr (exit 2), and too few flights refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from groundstation.mission.files import read_mission
from groundstation.testing import box_flights as bf
from groundstation.testing.box_eval import log_truths
from groundstation.testing.score3d import score_flight
from tests.groundstation.gcs_process import run_gcs

ROUTE_SEED = 1000
OTHER_SEED = 1001


@pytest.fixture(scope="module")
def route(tmp_path_factory) -> dict:
    """One route flown twice (a DataFlash log and a telemetry log of both flights) and another route flown once."""
    d = tmp_path_factory.mktemp("joint")
    case = bf.draw_case(ROUTE_SEED, flights=2)
    rows = bf.simulate_case(case)
    (d / "route").mkdir()
    paths = bf.write_case(case, d / "route", rows)
    (d / "other").mkdir()
    other = bf.write_case(bf.draw_case(OTHER_SEED), d / "other")
    return {"dir": d, "rows": rows, "paths": paths, "other": other["onboard"]}


def subgoal_array(out: dict) -> np.ndarray:
    return np.array([[s["x"], s["y"], s["z"]] for s in out["subgoals"]])


def test_two_flights_of_one_log_give_one_route_meeting_the_target_for_both(route, tmp_path):
    log = route["paths"]["onboard"]
    mission = tmp_path / "route.waypoints"
    proc = run_gcs("learn", str(log), "--joint", "--json", "--out", str(mission))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["joint"] is True and out["files"] == [str(log)] and out["misfits"] == []
    assert [(f["flight"], f["fits"]) for f in out["flights"]] == [(1, True), (2, True)]
    assert all(f["sequence"] == out["sequence"] for f in out["flights"])  # both flights visit in the one order
    assert sum(f["observations"] for f in out["flights"]) == out["observations"]
    sg = subgoal_array(out)
    kinds = [s["kind"] for s in out["subgoals"]]
    for truth in log_truths(route["rows"], log):
        score = score_flight(sg, kinds, truth)
        assert score.all_found and score.count_ok, score
    for f in out["flights"]:  # each flight's own mission beside the route: every waypoint reached and near
        waypoints = [m for m in f["log_mission"] if m["name"] == "NAV_WAYPOINT" and m["seq"] > 0]  # 0: home
        assert len(waypoints) == len(route["rows"].waypoints)
        assert all(m["reached"] and m["horizontal_m"] < 6.0 for m in waypoints)
    items = read_mission(mission).items
    assert out["mission"] == {"path": str(mission), "items": len(items)}
    assert sum(1 for i in items if i.command == 16) >= len(route["rows"].waypoints)


def test_flights_of_several_files_and_a_flight_that_does_not_fit(route):
    onboard, telemetry, other = route["paths"]["onboard"], route["paths"]["telemetry"], route["other"]
    proc = run_gcs("learn", str(onboard), str(telemetry), str(other), "--joint", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["files"] == [str(onboard), str(telemetry), str(other)]
    fits = {(Path(f["file"]).name, f["flight"]): f["fits"] for f in out["flights"]}
    assert fits == {
        (onboard.name, 1): True,
        (onboard.name, 2): True,
        (telemetry.name, 1): True,
        (telemetry.name, 2): True,
        (other.name, 1): False,
    }
    (misfit,) = out["misfits"]
    assert misfit.startswith(f"{other} flight 1: ")
    assert f"learn: does not fit the route: {misfit}" in proc.stderr.splitlines()
    # the route is learned again without the misfit: every subgoal of the one order serves the route's flights
    sg = subgoal_array(out)
    kinds = [s["kind"] for s in out["subgoals"]]
    for truth in log_truths(route["rows"], telemetry):
        assert score_flight(sg, kinds, truth).all_found


def test_unreadable_files_are_named_and_too_few_flights_refused(route, tmp_path):
    onboard = route["paths"]["onboard"]
    missing = tmp_path / "absent.bin"
    proc = run_gcs("learn", str(onboard), str(missing), "--joint", "--json")
    assert proc.returncode == 2  # learned from what could be read, but a file was not
    assert json.loads(proc.stdout)["files"] == [str(onboard)]
    assert f"gcs: error: {missing}: no such file or directory" in proc.stderr.splitlines()
    one = run_gcs("learn", str(route["other"]), "--joint", "--json")
    assert one.returncode == 2 and json.loads(one.stdout)["exit_status"] == 2  # the one --json failure object
    assert one.stderr.strip().splitlines() == ["gcs: error: --joint needs two flights or more; 1 could be read"]
    jsonl = run_gcs("learn", str(onboard), "--joint", "--jsonl")
    assert jsonl.returncode == 2 and jsonl.stderr.count("\n") == 1 and "--joint" in jsonl.stderr
