"""3-D CSV demonstrations and resampling: the frames, the refusals (file and line), exact derivatives, gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.frames import FRAME_3D
from groundstation.ingest.csv3d import parse_csv3d_text, read_csv3d
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.flights import load_flights
from groundstation.ingest.track import RawTrack, resample, segment_bounds


def csv_text(t: np.ndarray, cols: dict[str, np.ndarray]) -> str:
    header = "t," + ",".join(cols)
    rows = [",".join(f"{v:.6f}" for v in [t[i], *(c[i] for c in cols.values())]) for i in range(t.shape[0])]
    return header + "\n" + "\n".join(rows) + "\n"


def test_csv_columns_in_any_order_and_case_map_to_north_east_up_yaw(tmp_path):
    t = np.arange(20) * 0.1
    text = "# a comment\n\nYAW,Z,t,y,x\n" + "\n".join(
        f"{0.1 * i},{3.0 + i},{t[i]},{-2.0 * i},{5.0 * i}" for i in range(20)
    )
    path = tmp_path / "demo.csv"
    path.write_text(text)
    raw = read_csv3d(path)
    np.testing.assert_allclose(raw.pose[:, 0], 5.0 * np.arange(20))  # x is north
    np.testing.assert_allclose(raw.pose[:, 1], -2.0 * np.arange(20))  # y is east
    np.testing.assert_allclose(raw.pose[:, 2], 3.0 + np.arange(20))  # z is up
    np.testing.assert_allclose(raw.pose[:, 3], 0.1 * np.arange(20))
    assert raw.vel is None and raw.roll_pitch is None


@pytest.mark.parametrize(
    ("text", "line", "needle"),
    [
        ("t,x,y,z\n" + "0,0,0,0\n" * 12, 1, "missing column(s) yaw"),
        ("t,x,y,z,yaw,roll\n" + "0,0,0,0,0,0\n" * 12, 1, "roll,pitch must be given together"),
        ("t,x,y,z,yaw,vx,vy,vz\n" + "0,0,0,0,0,0,0,0\n" * 12, 1, "vx,vy,vz,yaw_rate must be given together"),
        (
            "t,x,y,z,yaw,speed\n" + "".join(f"{i},0,0,0,0,fast\n" for i in range(5)) + "5,0,abc,0,0,x\n",
            7,
            "'abc' in column 'y'",
        ),
        ("t,x,y,z,yaw\n" + "".join(f"{i},0,0,0,0\n" for i in range(5)) + "5,0,abc,0,0\n", 7, "'abc' in column 'y'"),
        ("t,x,y,z,yaw\n" + "".join(f"{i},0,0,0,0\n" for i in range(5)) + "5,0,0,nan,0\n", 7, "non-finite"),
        ("t,x,y,z,yaw\n" + "".join(f"{i},0,0,0,0\n" for i in range(12)) + "3,0,0,0,0\n", 14, "time does not increase"),
        ("t,x,y,z,yaw\n0,1,2,3\n", 2, "expected 5 fields, found 4"),
        ("t,x,y,z,yaw\n0,0,0,0,0\n", 1, "only 1 samples"),
    ],
)
def test_bad_csv_is_one_line_naming_file_and_line(text, line, needle):
    with pytest.raises(DemoFormatError) as err:
        parse_csv3d_text(text, "flight.csv")
    message = str(err.value)
    assert message.startswith(f"flight.csv:{line}: ") and needle in message and "\n" not in message


def test_other_columns_quotes_and_trailing_commas_are_ignored():
    rows = [(f"{i / 10}", f"{i}", f"{-2 * i}", "3", "0.1") for i in range(20)]
    plain = parse_csv3d_text("t,x,y,z,yaw\n" + "".join(",".join(r) + "\n" for r in rows), "a.csv")
    quoted = '"T","X","Y","Z","YAW","label",\n' + "".join(
        ",".join(f'"{v}"' for v in r) + f',"leg {k}, slow",\n' for k, r in enumerate(rows)
    )
    other = parse_csv3d_text(quoted, "b.csv")
    assert np.array_equal(plain.t_s, other.t_s) and np.array_equal(plain.pose, other.pose)


def test_binary_and_missing_files_are_refused(tmp_path):
    binary = tmp_path / "x.csv"
    binary.write_bytes(b"\x00\x01\x02" * 10)
    with pytest.raises(DemoFormatError, match="binary file"):
        read_csv3d(binary)
    with pytest.raises(DemoFormatError, match="cannot read file"):
        read_csv3d(tmp_path / "absent.csv")


def test_resampling_differentiates_a_known_trajectory_exactly():
    # a quadratic path is differentiated exactly by a quadratic Savitzky-Golay filter, away from the ends
    t = np.arange(0, 30, 0.1)
    north, east, up = 2.0 * t + 0.05 * t**2, -1.5 * t, 10.0 + 0.5 * t
    yaw = 0.2 * t  # crosses +pi: unwrapping must keep the rate constant
    raw = RawTrack(t_s=t, pose=np.column_stack([north, east, up, np.angle(np.exp(1j * yaw))]), vel=None, source="q")
    demo = resample(raw, rate_hz=5.0, smooth_window_s=1.0)
    assert demo.rate_hz == 5.0 and np.allclose(np.diff(demo.t_s), 0.2)
    inner = slice(5, -5)
    tt = demo.t_s[inner]
    np.testing.assert_allclose(demo.vel[inner, 0], 2.0 + 0.1 * tt, atol=1e-9)
    np.testing.assert_allclose(demo.vel[inner, 1], -1.5, atol=1e-9)
    np.testing.assert_allclose(demo.vel[inner, 2], 0.5, atol=1e-9)
    np.testing.assert_allclose(demo.vel[inner, 3], 0.2, atol=1e-9)
    np.testing.assert_allclose(demo.pose[inner, 0], 2.0 * tt + 0.05 * tt**2, atol=1e-9)


def test_measured_velocities_are_used_as_given():
    t = np.arange(0, 20, 0.1)
    pose = np.column_stack([t, 0 * t, 0 * t, 0 * t])
    measured = np.column_stack([np.full_like(t, 7.0), np.full_like(t, -1.0), np.zeros_like(t)])
    demo = resample(
        RawTrack(t_s=t, pose=pose, vel=np.column_stack([measured, np.full(t.shape[0], np.nan)]), source="m"),
        rate_hz=2.0,
    )
    np.testing.assert_allclose(demo.vel[:, :3], measured[: demo.n], atol=1e-12)
    np.testing.assert_allclose(demo.vel[:, 3], 0.0, atol=1e-12)


def test_gaps_split_segments_and_are_not_interpolated_across():
    t = np.concatenate([np.arange(0, 20, 0.1), np.arange(30, 50, 0.1)])
    north = np.where(t < 25, t, 100.0 + t)  # a jump across the gap
    raw = RawTrack(t_s=t, pose=np.column_stack([north, 0 * t, 5 + 0 * t, 0 * t]), vel=None, source="g")
    assert segment_bounds(t, 3.0) == [(0, 200), (200, 400)]
    demo = resample(raw, rate_hz=5.0, max_gap_s=3.0)
    assert set(demo.segment.tolist()) == {0, 1}
    # no sample lies inside the gap, and the speed stays 1 m/s in both segments (no fake 100 m jump)
    assert not np.any((demo.t_s > 19.9) & (demo.t_s < 30.0))
    np.testing.assert_allclose(demo.vel[:, 0], 1.0, atol=1e-9)
    # a segment shorter than min_segment_s is dropped
    short = RawTrack(
        t_s=np.concatenate([t, [60.0, 60.5]]), pose=np.vstack([raw.pose, raw.pose[-2:]]), vel=None, source="s"
    )
    assert set(resample(short, rate_hz=5.0).segment.tolist()) == {0, 1}


def test_too_short_a_track_is_refused_with_the_file_name():
    t = np.arange(0, 1.0, 0.1)
    raw = RawTrack(t_s=t, pose=np.zeros((10, 4)), vel=None, source="tiny.csv")
    with pytest.raises(DemoFormatError, match=r"^tiny.csv: only \d+ samples"):
        resample(raw, rate_hz=5.0)


def test_a_csv_is_one_flight_with_no_home(tmp_path):
    t = np.arange(0, 30, 0.1)
    cols = {"x": 3 * t, "y": 0 * t, "z": 10 + 0 * t, "yaw": 0 * t, "roll": 0 * t, "pitch": 0.05 + 0 * t}
    path = tmp_path / "flight.csv"
    path.write_text(csv_text(t, cols))
    (demo,) = load_flights(path, FRAME_3D)
    assert demo.flight == 1 and demo.home is None and demo.source == str(path)
    np.testing.assert_allclose(demo.roll_pitch[:, 1], 0.05, atol=1e-12)
    np.testing.assert_allclose(demo.vel[5:-5, 0], 3.0, atol=1e-9)
    with pytest.raises(DemoFormatError, match="a CSV holds one flight; there is no flight 2"):
        load_flights(path, FRAME_3D, flight=2)
    assert math.isclose(demo.t_s[-1], 29.8, abs_tol=0.21)
