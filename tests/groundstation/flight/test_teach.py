"""Teaching live without a vehicle: pose sources, the end of a demonstration, and what ``demonstrate`` writes and
learns (the real loop with the SITL is in tests/groundstation/cli/test_teach_cli.py)."""

from __future__ import annotations

import math
import queue
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.atomic_file import OutputError
from groundstation.flight.poses import CsvPoses, LinkPoses, WorldPose, roll_pitch_yaw
from groundstation.flight.teach import EndDetector, EndRules, as_written, csv_text, demonstrate, frame_of
from groundstation.frames import FRAME_3D, PLANAR
from groundstation.ingest.csv3d import read_csv3d
from groundstation.ingest.planar import parse_csv_text, read_csv
from groundstation.learning.pipeline import LearnSettings, learn_file
from groundstation.learning.streaming import same_subgoals

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def _settings(frame):
    return LearnSettings.for_frame(frame)


def _poses_of(path: Path) -> list[WorldPose]:
    raw = read_csv(path)
    return [
        WorldPose(float(t), 0.0, float(p[0]), float(p[1]), float(p[2])) for t, p in zip(raw.t_s, raw.pose, strict=True)
    ]


def _decoded(msg) -> object:
    """A message as the link hands it over: packed, then parsed from the bytes."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=197)
    return mavlink.MAVLink(None).parse_buffer(msg.pack(mav))[0]


# --- pose sources ---------------------------------------------------------------------------------------------


def test_att_pos_mocap_is_a_pose_in_north_east_up():
    roll, pitch, yaw = 0.3, -0.2, 1.1
    cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    q = [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy]  # fmt: skip
    msg = _decoded(mavlink.MAVLink_att_pos_mocap_message(2_500_000, q, 1.5, -0.5, -2.0))
    pose = LinkPoses().add(msg)
    assert pose is not None
    assert (pose.t_s, pose.north_m, pose.east_m, pose.up_m) == pytest.approx((2.5, 1.5, -0.5, 2.0))
    assert (pose.roll_rad, pose.pitch_rad, pose.yaw_rad) == pytest.approx((roll, pitch, yaw), abs=1e-6)
    assert math.isnan(pose.v_east_m_s)


def test_vision_position_estimate_is_a_pose_and_a_bridge_outranks_the_vehicle():
    poses = LinkPoses()
    att = _decoded(mavlink.MAVLink_attitude_message(1000, 0.1, 0.0, 0.2, 0.0, 0.0, 0.0))
    lpn = _decoded(mavlink.MAVLink_local_position_ned_message(1000, 0.0, 1.0, -2.0, 0.0, 0.5, -0.25))
    assert poses.add(att) is None
    vehicle = poses.add(lpn)
    assert vehicle is not None and (vehicle.east_m, vehicle.up_m, vehicle.v_up_m_s) == pytest.approx((1.0, 2.0, 0.25))
    assert vehicle.roll_rad == pytest.approx(0.1)
    vision = _decoded(mavlink.MAVLink_vision_position_estimate_message(3_000_000, 0.0, 2.0, -1.0, 0.4, 0.0, 0.0))
    pose = poses.add(vision)
    assert pose is not None and (pose.t_s, pose.east_m, pose.up_m, pose.roll_rad) == pytest.approx((3, 2, 1, 0.4))
    assert poses.add(att) is None and poses.add(lpn) is None  # the capture system is the truth from now on


def test_roll_pitch_yaw_of_the_identity_and_a_quarter_turn():
    assert roll_pitch_yaw(1, 0, 0, 0) == pytest.approx((0, 0, 0))
    assert roll_pitch_yaw(math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)) == pytest.approx((0, 0, math.pi / 2))


def test_csv_poses_planar_and_3d():
    planar = CsvPoses()
    assert planar.add("t,y,z,theta\n") is None
    assert planar.add("# a comment\n") is None
    p = planar.add("0.5, 1.0, 2.0, 0.1\n")
    assert p is not None and (p.t_s, p.north_m, p.east_m, p.up_m, p.roll_rad) == (0.5, 0.0, 1.0, 2.0, 0.1)
    assert planar.frame is PLANAR
    world = CsvPoses()
    assert world.frame is None
    world.add("t,x,y,z,yaw,roll,pitch")
    assert world.frame is FRAME_3D
    q = world.add("1,10,20,30,0.5,0.1,0.2")
    assert q is not None and (q.north_m, q.east_m, q.up_m, q.yaw_rad, q.roll_rad, q.pitch_rad) == (
        10,
        20,
        30,
        0.5,
        0.1,
        0.2,
    )


@pytest.mark.parametrize(
    ("lines", "needle"),
    [
        (["t,a,b"], "stdin:1: header must name"),
        (["t,y,z,theta", "1,2,x,4"], "stdin:2: expected 4 numbers"),
        (["t,y,z,theta", "", "1,2,3"], "stdin:3: expected 4 numbers"),
        (["t,y,z,theta", "1,2,nan,4"], "stdin:2: non-finite"),
    ],
)
def test_csv_poses_name_the_line_of_a_bad_input(lines, needle):
    reader = CsvPoses("stdin")
    with pytest.raises(ValueError, match=needle):
        for line in lines:
            reader.add(line)


# --- the end of a demonstration -------------------------------------------------------------------------------


def _detector_end(rules: EndRules, poses: list[WorldPose]) -> tuple[str | None, int]:
    detector = EndDetector(rules)
    for k, p in enumerate(poses):
        reason = detector.sample(p)
        if reason:
            return reason, k
    return None, len(poses)


def _hold(t0: float, seconds: float, east: float, up: float, rate_hz: float = 50.0) -> list[WorldPose]:
    return [WorldPose(t0 + k / rate_hz, 0.0, east, up, v_north_m_s=0, v_east_m_s=0, v_up_m_s=0)
            for k in range(int(seconds * rate_hz))]  # fmt: skip


def test_still_on_the_floor_before_being_carried_does_not_end_it():
    reason, _ = _detector_end(EndRules(still_s=1.0), _hold(0.0, 5.0, 0.0, 0.0))
    assert reason is None


def test_set_down_and_still_ends_it_and_the_still_part_is_marked():
    carried = [WorldPose(k / 50, 0.0, k / 50, 1.0) for k in range(100)]
    reason, k = _detector_end(EndRules(still_s=1.0), carried + _hold(2.0, 3.0, 2.0, 0.05))
    assert reason == "set down"
    assert k == 100 + 50  # the first sample 1 s after the still began


def test_still_in_the_air_does_not_end_it_and_duration_does():
    carried = [WorldPose(k / 50, 0.0, k / 50, 1.0) for k in range(100)]
    reason, _ = _detector_end(EndRules(still_s=0.5), carried + _hold(2.0, 3.0, 2.0, 1.0))
    assert reason is None
    reason, k = _detector_end(EndRules(duration_s=1.0, still_s=0.0), carried)
    assert (reason, k) == ("duration", 50)


def test_the_carried_modes_finished_text_ends_it():
    detector = EndDetector(EndRules())
    assert detector.text("carry: started") is None
    assert detector.text("carry: finished") == "vehicle finished"


# --- what is written ------------------------------------------------------------------------------------------


def test_the_csv_reads_back_as_the_stream_saw_it():
    poses = _poses_of(MISSIONS / "flip.csv")[:200]
    poses = [WorldPose(p.t_s + 7.0, p.north_m, p.east_m, p.up_m, p.roll_rad, v_north_m_s=0.0, v_east_m_s=0.1,
                       v_up_m_s=0.2, roll_rate_rad_s=0.3) for p in poses]  # fmt: skip
    text = csv_text(PLANAR, poses, poses[0].t_s)
    assert text.splitlines()[0] == "t,y,z,theta,vy,vz,omega"
    raw = parse_csv_text(text, "written")
    for k in (0, 57, 199):
        t_s, pose, rates = as_written(PLANAR, poses[k], poses[0].t_s)
        assert raw.t_s[k] == t_s and tuple(raw.pose[k]) == pose and tuple(raw.vel[k]) == rates


def test_frame_of_a_track_off_the_east_axis_is_3d():
    planar = [WorldPose(k * 0.1, 0.0, k * 0.1, 1.0) for k in range(100)]
    world = [WorldPose(k * 0.1, k * 0.5, k * 0.1, 10.0) for k in range(100)]
    assert frame_of(planar) is PLANAR and frame_of(world) is FRAME_3D


def _queue(items: list) -> queue.Queue:
    q: queue.Queue = queue.Queue()
    for item in items:
        q.put(item)
    return q


def _paced_queue(items: list, per_s: float) -> queue.Queue:
    """The items put by a thread at ``per_s`` a second, as a reader thread puts a stream's."""
    q: queue.Queue = queue.Queue()

    def feed() -> None:
        t0 = time.perf_counter()
        for k, item in enumerate(items):
            time.sleep(max(0.0, t0 + k / per_s - time.perf_counter()))
            q.put(item)

    threading.Thread(target=feed, daemon=True).start()
    return q


def test_demonstrate_writes_everything_and_ends_where_gcs_learn_does(tmp_path):
    poses = _poses_of(MISSIONS / "square.csv")
    last = poses[-1]
    set_down = [WorldPose(last.t_s + 0.02 * (k + 1), 0.0, last.east_m, 0.0, v_north_m_s=0, v_east_m_s=0, v_up_m_s=0)
                for k in range(150)]  # fmt: skip
    items = _paced_queue([("pose", p) for p in poses + set_down], per_s=2000.0)
    shown = demonstrate(
        items,
        settings_for=_settings,
        demo_path=tmp_path / "demo.csv",
        raw_path=tmp_path / "demo.poses.csv",
        rules=EndRules(still_s=2.0),
        update_every_s=0.05,
    )
    assert shown.end_reason == "set down" and shown.frame is PLANAR
    assert shown.samples == len(poses) + 1  # the still part is cut where it began
    raw_lines = (tmp_path / "demo.poses.csv").read_text().splitlines()
    assert len(raw_lines) == 1 + len(poses) + 101  # every pose received, the still ones too
    assert len(read_csv(tmp_path / "demo.csv").t_s) == shown.samples
    offline = learn_file(tmp_path / "demo.csv", _settings(PLANAR))[0]
    assert shown.finished is not None and same_subgoals(shown.finished.result, offline)
    assert shown.updates and len(shown.lags_s) == len(shown.updates)
    assert all(oldest >= newest >= 0 for oldest, newest in shown.lags_s)


def test_demonstrate_learns_a_3d_track_in_3d(tmp_path):
    t = np.arange(0, 60, 0.1)
    north = np.interp(t, [0, 20, 40, 60], [0, 40, 40, 0])
    east = np.interp(t, [0, 20, 40, 60], [0, 0, 40, 40])
    items = _queue(
        [("pose", WorldPose(float(a), float(n), float(e), 15.0)) for a, n, e in zip(t, north, east, strict=True)]
    )
    items.put(("end", "end of input"))
    shown = demonstrate(items, settings_for=_settings, demo_path=tmp_path / "d.csv", raw_path=tmp_path / "d.raw")
    assert shown.frame is FRAME_3D and shown.end_reason == "end of input"
    assert read_csv3d(tmp_path / "d.csv").t_s.shape[0] == t.shape[0]
    offline = learn_file(tmp_path / "d.csv", _settings(FRAME_3D))[0]
    assert shown.finished is not None and same_subgoals(shown.finished.result, offline)


def test_a_declared_frame_holds_from_the_first_pose_though_the_track_stays_in_a_plane(tmp_path):
    t = np.arange(0, 40, 0.1)
    east = np.interp(t, [0, 20, 40], [0, 30, 30])
    up = np.interp(t, [0, 20, 40], [10, 10, 25])
    poses = [("pose", WorldPose(float(a), 0.0, float(e), float(u))) for a, e, u in zip(t, east, up, strict=True)]
    for declared, expected in ((None, PLANAR), (FRAME_3D, FRAME_3D)):
        head = [("frame", declared)] if declared else []
        items = _paced_queue([*head, *poses, ("end", "end of input")], per_s=500.0)
        shown = demonstrate(
            items, settings_for=_settings, demo_path=tmp_path / "d.csv", raw_path=tmp_path / "d.raw", update_every_s=0.1
        )
        assert shown.frame is expected  # a CSV header's 3-D columns make a 3-D demonstration, as for gcs learn
        assert shown.updates and all(u.result.frame is expected for u in shown.updates)


def test_an_interrupt_keeps_what_was_shown(tmp_path):
    poses = _poses_of(MISSIONS / "flip.csv")
    seen = []

    def on_sample(p: WorldPose) -> None:
        seen.append(p)
        if len(seen) == 300:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        demonstrate(
            _queue([("pose", p) for p in poses]),
            settings_for=_settings,
            demo_path=tmp_path / "d.csv",
            raw_path=tmp_path / "d.raw",
            on_sample=on_sample,
        )
    assert read_csv(tmp_path / "d.csv").t_s.shape[0] == 300
    assert len((tmp_path / "d.raw").read_text().splitlines()) == 301


def test_an_unwritable_raw_file_is_one_output_error(tmp_path):
    with pytest.raises(OutputError, match="d.raw"):
        demonstrate(
            _queue([]),
            settings_for=_settings,
            demo_path=tmp_path / "d.csv",
            raw_path=tmp_path / "missing" / "d.raw",
        )


def test_without_rates_a_vehicle_slid_along_the_floor_is_not_still():
    slid = [WorldPose(k / 50, 0.0, 0.5 + 0.02 * k, 0.0) for k in range(300)]  # 1 m/s on the floor, no rates
    detector = EndDetector(EndRules(still_s=1.0))
    assert all(detector.sample(p) is None for p in slid)
    assert detector.carried


def test_the_rest_on_the_floor_before_the_pick_up_is_not_shown(tmp_path):
    rest = [WorldPose(k / 100, 0.0, 0.0, 0.0) for k in range(300)]  # no rates: a capture system's
    lifted = [WorldPose(3.0 + p.t_s, 0.0, p.east_m, p.up_m, p.roll_rad) for p in _poses_of(MISSIONS / "flip.csv")]
    items = _paced_queue([("pose", p) for p in rest + lifted] + [("end", "enter")], per_s=3000.0)
    shown = demonstrate(
        items, settings_for=_settings, demo_path=tmp_path / "d.csv", raw_path=tmp_path / "d.raw", update_every_s=0.05
    )
    written = read_csv(tmp_path / "d.csv")
    assert shown.end_reason == "enter"
    assert written.t_s.shape[0] == len(lifted) + 1  # from the last resting sample on
    assert all(s.samples <= len(lifted) + 1 for s in shown.updates)  # nothing learned from the rest
    assert same_subgoals(shown.finished.result, learn_file(tmp_path / "d.csv", _settings(PLANAR))[0])


def test_a_capture_system_heard_after_the_vehicle_starts_the_demonstration_again(tmp_path):
    vehicle = [WorldPose(100 + k / 50, 0.0, 0.0, 0.0, source="LOCAL_POSITION_NED") for k in range(50)]
    bridge = [
        WorldPose(p.t_s, 0.0, p.east_m, p.up_m, p.roll_rad, source="ATT_POS_MOCAP")
        for p in _poses_of(MISSIONS / "flip.csv")
    ]  # its clock starts at 0: older than the vehicle's samples
    restarted = []
    shown = demonstrate(
        _queue([("pose", p) for p in vehicle + bridge] + [("end", "enter")]),
        settings_for=_settings,
        demo_path=tmp_path / "d.csv",
        raw_path=tmp_path / "d.raw",
        on_restart=restarted.append,
    )
    assert restarted == ["ATT_POS_MOCAP"] and shown.restarts == 1
    assert shown.samples == len(bridge)
    raw = (tmp_path / "d.raw").read_text().splitlines()
    assert len(raw) == 1 + len(vehicle) + len(bridge) and raw[-1].endswith(",ATT_POS_MOCAP")
