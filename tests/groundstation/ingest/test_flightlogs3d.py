"""The 3-D log readers on real files: generated ArduCopter-like tlogs and DataFlash logs with the pathologies of
real logs, and the two real PX4 ULogs, which must be read and refused with a clear reason."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.frames import FRAME_3D
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.flights import load_flights, log_kind, read_flight_log, read_log_streams
from groundstation.ingest.logstreams import armed_intervals, boot_numbers
from groundstation.testing import synthetic3d as s3
from groundstation.testing import synthetic3d_files as f3
from vehicle_sim.protocol.geodesy import DEFAULT_HOME

PX4 = Path("/work/shared/data/px4")


@pytest.fixture(scope="module")
def rows() -> s3.LogRows:
    rng = np.random.default_rng(7)
    plan = s3.FlightPlan(waypoints=s3.random_mission(rng, n_waypoints=4), laps=1, flights=2)
    return s3.simulate_log(plan, rng)


@pytest.fixture(scope="module")
def logs(rows, tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("logs")
    first = float(rows.t_s[np.flatnonzero(rows.flight == 1)[0]])
    gap = (first + 40.0, 6.0)
    return {
        "clean": f3.write_tlog(rows, d / "clean.tlog"),
        "messy": f3.write_tlog(
            rows, d / "messy.tlog", f3.LogFaults(no_fix_s=20.0, reboot_before=(2,), duplicate_link=True, gaps=(gap,))
        ),
        "no_home": f3.write_tlog(rows, d / "no_home.tlog", f3.LogFaults(no_home=True)),
        "bin": f3.write_dataflash(rows, d / "clean.bin"),
        "bin_messy": f3.write_dataflash(rows, d / "messy.bin", f3.LogFaults(no_fix_s=20.0, gaps=(gap,))),
    }


def truth_at(rows: s3.LogRows, t_s: np.ndarray) -> np.ndarray:
    """Generated (north, east, up) rows at times since power-up (the boot clock of a log without reboots)."""
    return np.column_stack([np.interp(t_s, rows.t_s, rows.pose[:, k]) for k in range(3)])


def test_formats_are_recognised_by_content(logs, tmp_path):
    assert log_kind(logs["clean"]) == "tlog" and log_kind(logs["bin"]) == "dataflash"
    assert log_kind(PX4 / "sample_px4_events.ulg") == "ulog"
    renamed = tmp_path / "flight.log"
    renamed.write_bytes(logs["bin"].read_bytes()[:4096])
    assert log_kind(renamed) == "dataflash"


def test_tlog_flights_are_split_by_arming_in_metres_of_the_logged_home(rows, logs):
    log = read_flight_log(logs["clean"])
    assert [f.index for f in log.flights] == [1, 2] and not log.skipped
    demos = load_flights(logs["clean"], FRAME_3D)
    for demo in demos:
        assert demo.home == DEFAULT_HOME and demo.home_source == "log"
        truth = truth_at(rows, demo.t0_s + demo.t_s)
        # the reader's track is the logged one (smoothed at 1 s): within the logged jitter of the generator's rows
        assert np.percentile(np.abs(demo.pose[:, :3] - truth), 95) < 0.6
        # ground parts dropped: the flight starts after the seconds armed on the ground, as the climb begins, and
        # ends before the seconds on the ground after landing
        armed = np.flatnonzero((rows.flight == demo.flight) & rows.armed)
        climbing = armed[rows.vel[armed, 2] > 1.0]
        assert rows.t_s[armed[0]] + 2.5 < demo.t0_s < rows.t_s[climbing[0]] + 1.5
        assert demo.t0_s + demo.t_s[-1] < rows.t_s[armed[-1]] - 2.5
        assert demo.pose[:, 2].max() > 10.0


def test_messy_tlog_gives_the_same_flights_and_says_what_it_fixed(rows, logs):
    log = read_flight_log(logs["messy"])
    notes = " | ".join(log.notes)
    assert "received twice" in notes  # the second link
    assert "before a GPS fix" in notes  # positions of zero
    assert "1 reboot(s)" in notes  # the boot clock went back between the flights
    assert "other systems ignored" in notes  # the ground station's own heartbeats
    assert [f.index for f in log.flights] == [1, 2] and [f.boot for f in log.flights] == [0, 1]
    clean = load_flights(logs["clean"], FRAME_3D)
    messy = load_flights(logs["messy"], FRAME_3D)
    # flight 2 (after the reboot) is the same flight as in the clean log
    n = min(clean[1].n, messy[1].n)
    np.testing.assert_allclose(messy[1].pose[:n, :3], clean[1].pose[:n, :3], atol=1e-6)
    # flight 1 lost 6 s of telemetry: two segments, and no sample inside the gap
    assert set(messy[0].segment.tolist()) == {0, 1}
    jump = np.diff(messy[0].t_s).max()
    assert 5.0 < jump < 8.0


def test_without_a_home_in_the_log_the_arming_position_is_home(rows, logs):
    demos = load_flights(logs["no_home"], FRAME_3D)
    for demo in demos:
        assert demo.home_source == "arming position"
        # the copter arms where it took off: home, up to the logged track's wander of a metre or two
        assert abs(demo.home.lat_deg - DEFAULT_HOME.lat_deg) * 111_000 < 5.0
        assert abs(demo.home.alt_m - DEFAULT_HOME.alt_m) < 3.0


def test_dataflash_and_tlog_readers_agree_on_the_same_flights(logs):
    tlog = load_flights(logs["clean"], FRAME_3D)
    dataflash = load_flights(logs["bin"], FRAME_3D)
    assert [d.flight for d in dataflash] == [1, 2]
    for a, b in zip(tlog, dataflash, strict=True):
        assert b.home == DEFAULT_HOME and b.home_source == "log"
        assert abs(a.n - b.n) <= 3  # landing: the last sample 1 m above the ground, to within 0.6 s
        n = min(a.n, b.n) - 5  # the last second depends on which sample is the last one above the ground
        # same rows, written with different encodings (mm and 1e-7 degrees vs floats): centimetres apart
        np.testing.assert_allclose(a.pose[:n, :3], b.pose[:n, :3], atol=0.05)
        np.testing.assert_allclose(a.vel[:n, :3], b.vel[:n, :3], atol=0.05)


def test_messy_dataflash_is_read(logs):
    log = read_flight_log(logs["bin_messy"])
    assert [f.index for f in log.flights] == [1, 2]
    demos = load_flights(logs["bin_messy"], FRAME_3D)
    assert set(demos[0].segment.tolist()) == {0, 1}


def test_flight_selection_and_its_refusals(logs):
    (second,) = load_flights(logs["clean"], FRAME_3D, flight=2)
    assert second.flight == 2
    with pytest.raises(DemoFormatError, match=r"clean.tlog: there is no flight 5 \(the log has 2\)"):
        load_flights(logs["clean"], FRAME_3D, flight=5)


def test_truncated_and_corrupted_logs(logs, tmp_path):
    data = logs["clean"].read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) // 2 + 5])  # ends inside a record
    assert [d.flight for d in load_flights(cut, FRAME_3D)] == [1]
    flipped = bytearray(data)
    flipped[len(data) // 3 :: 997] = b"\x55" * len(flipped[len(data) // 3 :: 997])
    bad = tmp_path / "bad.tlog"
    bad.write_bytes(bytes(flipped))
    log = read_flight_log(bad)
    assert any("corrupt record" in n for n in log.notes) and len(log.flights) == 2
    garbage = tmp_path / "garbage.tlog"
    for seed in range(40):  # random bytes, some of which pymavlink's own indexer cannot get through
        garbage.write_bytes(np.random.default_rng(seed).bytes(5000))
        with pytest.raises(DemoFormatError, match="garbage.tlog: no GLOBAL_POSITION_INT or LOCAL_POSITION_NED"):
            load_flights(garbage, FRAME_3D)
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(DemoFormatError, match="empty.tlog: file is empty"):
        load_flights(empty, FRAME_3D)
    short_bin = tmp_path / "short.bin"
    short_bin.write_bytes(logs["bin"].read_bytes()[:3000])
    with pytest.raises(DemoFormatError, match="short.bin: "):
        load_flights(short_bin, FRAME_3D)


def test_a_log_without_a_fix_or_without_attitude_is_refused(rows, tmp_path):
    never = f3.write_tlog(rows, tmp_path / "nofix.tlog", f3.LogFaults(no_fix_s=1e9))
    with pytest.raises(DemoFormatError, match="nofix.tlog: .*latitude = longitude = 0 throughout"):
        load_flights(never, FRAME_3D)
    from groundstation.wire.dialect import mavlink as mav
    from groundstation.wire.tlog import tlog_record

    link = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "noatt.tlog"
    with open(path, "wb") as out:
        for i in range(100):
            msg = mav.MAVLink_global_position_int_message(i * 100, 423601000 + i, -710942000, 20000, 10000, 0, 0, 0, 0)
            out.write(tlog_record(msg.pack(link), 1.7e9 + i / 10))
    with pytest.raises(DemoFormatError, match="noatt.tlog: no ATTITUDE messages: the heading is unknown"):
        load_flights(path, FRAME_3D)


def test_the_real_px4_logs_are_read_and_refused_with_the_reason():
    small = PX4 / "sample_log_small.ulg"
    with pytest.raises(DemoFormatError) as err:
        load_flights(small, FRAME_3D)
    assert str(err.value) == (
        f"{small}: no vehicle_global_position or vehicle_local_position samples with a position in this log "
        "(xy_valid or z_valid never set: no GPS or other position fix)"
    )
    events = PX4 / "sample_px4_events.ulg"
    log = read_flight_log(events)  # read: one armed interval, the home_position topic, the global position
    assert not log.flights and [s.index for s in log.skipped] == [1]
    assert read_log_streams(events, "ulog").position_frame == "global"  # vehicle_global_position preferred
    assert any("without a valid position" in n for n in log.notes)
    with pytest.raises(DemoFormatError) as err:
        load_flights(events, FRAME_3D)
    message = str(err.value)
    assert message.startswith(f"{events}: nothing to learn: flight 1: moved only 0.0")
    assert "a take-off, hover and landing in place" in message and "\n" not in message


def test_boots_and_arming_intervals_from_their_definition():
    t = np.array([0.0, 1.0, 2.0, 1.8, 3.0, 0.5, 1.0, 60.0, 2.0])
    np.testing.assert_array_equal(boot_numbers(t), [0, 0, 0, 0, 0, 1, 1, 1, 2])
    ts = np.arange(8.0)
    armed = np.array([1, 1, 0, 0, 1, 1, 1, 0], dtype=bool)
    assert armed_intervals(ts, armed) == [(0.0, 2.0), (4.0, 7.0)]
    assert armed_intervals(ts, ~armed) == [(2.0, 4.0), (7.0, np.inf)]


def test_an_older_px4_home_position_without_valid_hpos_is_read():
    """PX4 before v1.10 logged home_position without ``valid_hpos``: every home sample counts (parsed topics
    as pyulog gives them: name, multi_id, field arrays)."""
    from types import SimpleNamespace

    from groundstation.ingest.ulog import samples_from_ulog

    t_us = np.array([1_000_000, 2_000_000], dtype=np.uint64)
    home = {
        "timestamp": t_us,
        "lat": np.array([47.39, 47.39]),
        "lon": np.array([8.54, 8.54]),
        "alt": np.array([488.0, 488.0]),
        "x": np.zeros(2),
        "y": np.zeros(2),
        "z": np.zeros(2),
    }
    ulog = SimpleNamespace(data_list=[SimpleNamespace(name="home_position", multi_id=0, data=home)])
    samples, _ = samples_from_ulog(ulog)
    assert [s.kind for s in samples] == ["home", "home"]
    assert samples[0].values[:3] == (47.39, 8.54, 488.0)


def test_a_log_that_begins_in_the_air_without_a_home_keeps_the_autopilots_heights(rows, tmp_path):
    """A ground station that connected after take-off: no HOME_POSITION, the first fix 10+ m up. Heights are
    the autopilot's own above its home, not above the first fix."""
    import dataclasses

    first = int(np.flatnonzero((rows.flight == 1) & (rows.pose[:, 2] > 10.0))[0])
    cut = dataclasses.replace(
        rows, **{name: getattr(rows, name)[first:] for name in ("t_s", "armed", "pose", "vel", "roll_pitch", "flight")}
    )
    demos = load_flights(f3.write_tlog(cut, tmp_path / "midair.tlog", f3.LogFaults(no_home=True)), FRAME_3D)
    demo = demos[0]
    assert "begins in the air" in demo.home_source
    assert np.median(demo.pose[:, 2]) > 5.0  # flown heights, not heights above the first fix
    assert abs(demo.home.alt_m - DEFAULT_HOME.alt_m) < 3.0  # home's altitude, from the autopilot's heights
