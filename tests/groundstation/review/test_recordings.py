"""Structure of the review recordings, written to real files and read back: entities, timelines, colours,
series styles and the default blueprint (no viewer, no browser)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.review import style
from groundstation.review.layout import FLIGHT_PLOTS, FLIGHT_TOP_VIEW, LEARN_PLOTS
from groundstation.review.plane import write_flight_recording, write_learn_recording
from tests.groundstation.review.conftest import blueprint_columns, read_recording


@pytest.fixture(scope="module")
def flip_rrd(tmp_path_factory, flown_flip, learned_flip) -> Path:
    rrd = tmp_path_factory.mktemp("rec") / "flip.rrd"
    write_flight_recording(rrd, flown_flip, flown_flip.mission, learned_flip)
    return rrd


@pytest.fixture(scope="module")
def learn_rrd(tmp_path_factory, learned_square) -> Path:
    rrd = tmp_path_factory.mktemp("rec") / "learn.rrd"
    write_learn_recording(rrd, learned_square)
    return rrd


def series(rec: dict, entity: str) -> np.ndarray:
    return np.array([v[0] for v in rec[entity]["Scalars:scalars"]], dtype=np.float64)


def test_flight_views_are_named_for_their_questions_and_the_layout_is_stored(flip_rrd: Path) -> None:
    names = {n for row in blueprint_columns(flip_rrd, "ViewBlueprint:display_name") for n in row}
    assert {FLIGHT_TOP_VIEW, *FLIGHT_PLOTS.values(), "What happened, when?"} <= names
    assert not list(flip_rrd.parent.glob(".*.part")), "written atomically"


def test_the_flip_is_in_the_plots_without_wrap_jumps(flip_rrd: Path, flown_flip) -> None:
    rec = read_recording(flip_rrd)
    roll = series(rec, "/telemetry/roll_deg")
    assert np.max(np.abs(roll)) > 170  # the inverted hold
    assert np.max(np.abs(np.diff(roll))) < 90  # no +-180 wrap drawn as a vertical line
    demo = series(rec, "/demo/roll_deg")
    assert np.nanmax(np.abs(demo)) > 170 and np.nanmax(np.abs(np.diff(demo))) < 90
    east = series(rec, "/telemetry/speed_m_s/east")
    np.testing.assert_allclose(east, flown_flip.position[:, 4])  # signed, as flown
    assert "/telemetry/speed_m_s/climb" in rec


def test_the_demonstration_is_on_the_flights_clock_arriving_when_the_flight_did(
    flip_rrd: Path, flown_flip, learned_flip
) -> None:
    rec = read_recording(flip_rrd)["/demo/altitude_m"]
    t_flight = np.array(rec["vehicle_time"])
    t_demo = np.array(rec["demo_time"])
    alt = np.array([v[0] for v in rec["Scalars:scalars"]])
    assert np.all(np.diff(t_flight) > 0)
    # at the flight's arrival at the inverted subgoal (#3 reached), the demonstration is there too
    top = max(learned_flip.subgoals, key=lambda s: s.up_m)
    t_reached = {seq: t for t, _, seq in flown_flip.reached}[3]
    assert np.interp(t_reached, t_flight, alt) == pytest.approx(top.up_m, abs=0.1)
    np.testing.assert_allclose(t_demo, learned_flip.demo.t_s)


def test_series_have_distinct_colours_and_the_mission_item_is_drawn_as_steps(flip_rrd: Path) -> None:
    rec = read_recording(flip_rrd)
    plotted = {
        "/telemetry/altitude_m",
        "/demo/altitude_m",
        "/telemetry/speed_m_s/east",
        "/telemetry/speed_m_s/climb",
        "/telemetry/roll_deg",
        "/demo/roll_deg",
        "/telemetry/mission_item",
    }
    colour = {e: rec[e]["SeriesLines:colors"][0][0] for e in plotted}
    names = {e: rec[e]["SeriesLines:names"][0][0] for e in plotted}
    for a, b in [
        ("/telemetry/speed_m_s/east", "/telemetry/speed_m_s/climb"),
        ("/telemetry/altitude_m", "/demo/altitude_m"),
        ("/telemetry/roll_deg", "/demo/roll_deg"),
    ]:
        assert colour[a] != colour[b] and names[a] != names[b], (a, b)
    assert rec["/telemetry/mission_item"]["SeriesLines:interpolation_mode"][0] == [2]  # StepAfter
    assert rec["/telemetry/mission_item"]["SeriesLines:aggregation_policy"][0] == [1]  # Off: no half items
    assert "SeriesLines:interpolation_mode" not in rec["/telemetry/altitude_m"] or rec["/telemetry/altitude_m"][
        "SeriesLines:interpolation_mode"
    ][0] in (None, [])


def rgb_of(packed: int) -> tuple[int, int, int]:
    return ((packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255)


def test_top_view_colours_labels_and_the_inverted_subgoal(flip_rrd: Path, learned_flip) -> None:
    rec = read_recording(flip_rrd)
    assert rgb_of(rec["/plane/flight/path"]["LineStrips2D:colors"][0][0]) == style.FLIGHT
    assert rgb_of(rec["/plane/mission/route"]["LineStrips2D:colors"][0][0]) == style.MISSION
    assert rgb_of(rec["/plane/demo/path"]["LineStrips2D:colors"][0][0]) == style.DEMONSTRATION
    path_radius = rec["/plane/flight/path"]["LineStrips2D:radii"][0][0]
    assert path_radius > max(
        rec["/plane/mission/route"]["LineStrips2D:radii"][0][0], rec["/plane/demo/path"]["LineStrips2D:radii"][0][0]
    )
    labels = rec["/plane/labels"]["Points2D:labels"][0]
    assert "g1 inverted / #3" in labels and "#6 land" in labels and any(lb.startswith("g0 / ") for lb in labels)
    assert rec["/plane/subgoals"]["Points2D:show_labels"][0] == [False]  # the detail is hover text
    # the subgoal held inverted is drawn with its rotors below its arm
    k = int(np.argmax([abs(s.roll_rad) for s in learned_flip.subgoals]))
    strips = np.array(rec["/plane/subgoals/pose"]["LineStrips2D:strips"][0], dtype=np.float64)[3 * k : 3 * k + 3]
    assert -strips[1:, 1, 1].max() < -strips[0, :, 1].mean()  # screen y is down
    for entity in ("/plane/reference/ground", "/plane/reference/ticks", "/plane/legend/text"):
        assert entity in rec, entity


def test_each_waypoint_is_one_event(flip_rrd: Path, flown_flip) -> None:
    texts = [row[0] if isinstance(row, list) else row for row in read_recording(flip_rrd)["/events"]["TextLog:text"]]
    for _, _, seq in flown_flip.reached:
        assert sum(f"#{seq}" in t or t.endswith(f"item {seq}") for t in texts) == 1, seq


def test_learn_recording_opens_on_the_sweep_with_the_trace_in_two_plots(learn_rrd: Path, learned_square) -> None:
    rec = read_recording(learn_rrd)
    sweeps = len(learned_square.posterior.trace_log_posterior)
    for entity in ("/learn/log_posterior", "/learn/partitions"):
        assert rec[entity]["sweep"] == list(range(sweeps)), entity
    np.testing.assert_allclose(series(rec, "/learn/partitions"), learned_square.posterior.trace_partitions)
    names = {n for row in blueprint_columns(learn_rrd, "ViewBlueprint:display_name") for n in row}
    assert {LEARN_PLOTS["log_posterior"], LEARN_PLOTS["partitions"]} <= names
    assert ["sweep"] in blueprint_columns(learn_rrd, "TimePanelBlueprint:timeline")
    sub_colours = [rgb_of(c) for c in rec["/plane/subgoals"]["Points2D:colors"][0]]
    assert len(set(sub_colours)) == len(learned_square.subgoals) == 4
