"""The hand-held demonstration generator: its truth is what the samples show, and it covers the families."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.ingest.planar import parse_csv_text
from groundstation.testing import handheld as H

SEEDS = range(0, 60)


@pytest.fixture(scope="module")
def demos() -> list[H.HandheldDemo]:
    return [H.generate(s) for s in SEEDS]


def test_same_seed_same_demonstration_and_seeds_differ():
    a, b, c = H.generate(7), H.generate(7), H.generate(8)
    assert np.array_equal(a.samples, b.samples)
    assert a.task.visits == b.task.visits
    assert a.samples.shape != c.samples.shape or not np.allclose(a.samples, c.samples)


def test_the_families_of_the_issue_are_all_drawn(demos):
    rates = [d.capture.rate_hz for d in demos]
    assert min(rates) >= 20 and max(rates) <= 200 and len({round(r) for r in rates}) >= 5
    counts = [d.task.stations.shape[0] for d in demos]
    assert min(counts) >= 2 and max(counts) <= 10 and {3, 10} <= set(counts)
    fam = [d.families for d in demos]
    for key, values in {
        "layout": {"polygon", "scatter"},
        "order": {"tour", "repeated", "back_and_forth", "random"},
        "profile": {"minjerk", "sloppy"},
        "bank": {"velocity", "acceleration", "none"},
        "roll": {"level", "partial", "flip"},
        "pass_through": {"yes", "no"},
        "ends": {"away", "station"},
    }.items():
        assert {f[key] for f in fam} == values, key
    banks = [d.person.bank_max_rad for d in demos]
    assert max(banks) <= math.radians(12) + 1e-12 and max(banks) > math.radians(9)
    speeds = [v for d in demos for v in d.person.speed_m_s]
    assert min(speeds) >= 0.3 and max(speeds) <= 1.5
    dwells = [w for d in demos for w in d.task.dwell_s if w > 0]
    assert min(dwells) >= 0.3 and max(dwells) <= 3.0


def test_time_increases_at_the_capture_rate_with_drop_outs(demos):
    for d in demos:
        dt = np.diff(d.samples[:, 0])
        assert np.all(dt > 0)
        assert np.median(dt) == pytest.approx(1.0 / d.capture.rate_hz, rel=0.1)
        if d.capture.dropouts:
            assert dt.max() > 0.04  # at least one drop-out of 0.05-0.4 s (or a dropped run) shows


def test_stations_are_apart_and_legs_keep_clear_of_other_stations(demos):
    for d in demos:
        st = d.task.stations[:, :2]
        gaps = np.hypot(st[:, None, 0] - st[None, :, 0], st[:, None, 1] - st[None, :, 1])
        assert np.all(gaps[np.triu_indices(st.shape[0], 1)] >= H.MIN_SEPARATION_M)
        for a, b in zip(d.task.visits[:-1], d.task.visits[1:], strict=True):
            others = np.array([st[k] for k in range(st.shape[0]) if k not in (a, b)]).reshape(-1, 2)
            # distance of every other station to the segment a-b, from its definition
            for p in others:
                ab = st[b] - st[a]
                tau = np.clip((p - st[a]) @ ab / (ab @ ab), 0, 1)
                assert np.linalg.norm(p - (st[a] + tau * ab)) >= H.CLEARANCE_M - 1e-9


def _wrapped(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def test_during_each_dwell_the_vehicle_is_held_at_its_station(demos):
    """The truth is the samples': while dwelling, within 6 cm of the station (placement error up to 1.2 cm
    per axis, sway up to 8 mm rms); in the middle of a long dwell
    (a roll may lag the arrival or lead the departure), within 12 deg of its roll."""
    checked = 0
    for d in demos:
        for k, (station, dwell) in enumerate(zip(d.task.visits, d.task.dwell_s, strict=True)):
            arrive, leave = d.visit_times_s[k]
            t = d.samples[:, 0]
            s = d.samples[(t > arrive + 0.3) & (t < leave - 0.1)]
            if dwell < 0.6 or s.shape[0] < 3:
                continue
            pos = np.hypot(s[:, 1] - d.task.stations[station, 0], s[:, 2] - d.task.stations[station, 1])
            assert np.max(pos) < 0.06, (d.seed, k)
            middle = d.samples[np.abs(t - (arrive + leave) / 2) < dwell / 6]
            if dwell >= 1.5 and middle.shape[0]:
                roll_err = np.abs(_wrapped(middle[:, 3] - d.task.stations[station, 2]))
                assert np.max(roll_err) < math.radians(12), (d.seed, k)
            checked += 1
    assert checked > 300


def test_pass_through_corners_are_turns_taken_without_stopping(demos):
    found, corner_speeds = 0, []
    for d in demos:
        for k, dwell in enumerate(d.task.dwell_s):
            if dwell != 0.0:
                continue
            v = d.task.visits
            st = d.task.stations
            a, b = st[v[k], :2] - st[v[k - 1], :2], st[v[k + 1], :2] - st[v[k], :2]
            turn = math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))
            assert H.PASS_TURN_DEG[0] - 1e-9 <= turn <= H.PASS_TURN_DEG[1] + 1e-9
            arrive, leave = d.visit_times_s[k]
            near = (d.samples[:, 0] > leave - 0.5) & (d.samples[:, 0] < arrive + 0.5)
            s = d.samples[near]
            dist = np.hypot(s[:, 1] - st[v[k], 0], s[:, 2] - st[v[k], 1])
            assert dist.min() < 0.06, (d.seed, k)  # the corner is cut by a few centimetres at most
            speed = np.hypot(*np.gradient(s[:, 1:3], s[:, 0], axis=0).T)
            corner_speeds.append(speed[np.argmin(dist)])
            found += 1
    assert found > 10
    assert min(corner_speeds) > 0.01 and np.median(corner_speeds) > 0.15  # moving through, not dwelling


def test_bank_follows_the_lateral_motion_up_to_its_maximum():
    """A level-station demonstrator who banks with velocity: roll and lateral speed correlate."""
    for seed in SEEDS:
        d = H.generate(seed)
        if (
            d.person.bank_mode == "velocity"
            and d.person.bank_max_rad > math.radians(8)
            and d.families["roll"] == "level"
            and d.capture.rate_hz >= 50
        ):
            break
    else:
        pytest.fail("no level velocity-banking demonstration among the seeds")
    t, y, theta = d.samples[:, 0], d.samples[:, 1], d.samples[:, 3]
    vy = np.gradient(y, t)
    smooth = np.convolve(vy, np.ones(9) / 9, mode="same")
    assert np.corrcoef(smooth, theta)[0, 1] > 0.6
    assert np.max(np.abs(theta)) < d.person.bank_max_rad + math.radians(8)  # + wobble and noise


def test_expected_sequence_numbers_stations_by_first_visit():
    assert H.first_visit_sequence([3, 1, 3, 3, 0, 1]) == [0, 1, 0, 2, 1]
    d = H.generate(3)
    assert d.expected_sequence == H.first_visit_sequence(d.task.visits)
    assert d.expected_subgoals == len(set(d.task.visits))


def test_csv_text_reads_back_as_a_demonstration():
    d = H.generate(11)
    raw = parse_csv_text(d.csv_text(), "gen")
    np.testing.assert_allclose(raw.t_s, d.samples[:, 0], atol=1e-5)
    np.testing.assert_allclose(raw.pose, d.samples[:, 1:], atol=1e-5)


def test_long_task_legs_are_all_clear_and_visits_never_repeat_in_place():
    task = H.long_task(np.random.default_rng(1), 5, 200)
    assert len(task.visits) == 200 and set(task.visits) == set(range(5))
    assert all(a != b for a, b in zip(task.visits[:-1], task.visits[1:], strict=True))


def test_evaluation_and_tuning_seeds_do_not_overlap():
    assert len(H.EVALUATION_SEEDS) >= 200
    assert not set(H.EVALUATION_SEEDS) & set(H.TUNING_SEEDS)
