"""The MAVLink link against the real SITL over loopback: discovery, identity, tlog, commands, params, home."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

from groundstation.learning.subgoals import Subgoal
from groundstation.mavlink import mission_client as mc
from groundstation.mavlink.link import (
    BadConnectionString,
    CommandFailed,
    Link,
    LinkError,
    LinkTimeout,
    ParamError,
    mavlink,
    parse_connection,
)
from groundstation.mission.items import subgoals_to_mission
from groundstation.wire.tlog import TlogWriter, read_tlog


def test_discovers_the_autopilot_and_targets_it_explicitly(sitl) -> None:  # noqa: ANN001
    with Link.connect(sitl.url, timeout_s=20) as link:
        assert link.vehicle is not None
        assert (link.vehicle.system_id, link.vehicle.component_id) == (1, 1)
        assert link.vehicle.mav_type == mavlink.MAV_TYPE_QUADROTOR
        assert link.vehicle.is_ardupilot
        assert (link._conn.target_system, link._conn.target_component) == (1, 1)


def test_tlog_records_both_directions_in_mavlink2_with_gcs_identity(sitl, tmp_path: Path) -> None:  # noqa: ANN001
    path = tmp_path / "link.tlog"
    with TlogWriter(path) as tlog, Link.connect(sitl.url, timeout_s=20, tlog=tlog) as link:
        link.param_read("FENCE_RADIUS")
        link.wait_heartbeat(lambda hb: True, 20, "heard")
        sent_before_close = link.tx_packets
    records = list(read_tlog(path))
    ours = [m for _, m in records if (m.get_srcSystem(), m.get_srcComponent()) == (255, 190)]
    theirs = [m for _, m in records if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)]
    assert len(ours) == sent_before_close
    assert {"HEARTBEAT", "PARAM_REQUEST_READ"} <= {m.get_type() for m in ours}
    gcs_heartbeat = next(m for m in ours if m.get_type() == "HEARTBEAT")
    assert (gcs_heartbeat.type, gcs_heartbeat.autopilot) == (mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID)
    assert {"HEARTBEAT", "PARAM_VALUE"} <= {m.get_type() for m in theirs}
    assert all(m.get_msgbuf()[0] == 0xFD for _, m in records)  # MAVLink 2 framing, both ways
    times = [t for t, _ in records]
    assert times == sorted(times) and abs(times[-1] - time.time()) < 600


def test_parameters_read_set_and_unknown(sitl) -> None:  # noqa: ANN001
    with Link.connect(sitl.url, timeout_s=20) as link:
        radius = link.param_read("FENCE_RADIUS")
        assert radius > 0
        assert link.param_set("FENCE_RADIUS", radius + 1.5) == radius + 1.5
        assert link.param_read("FENCE_RADIUS") == radius + 1.5
        with pytest.raises(ParamError, match="NO_SUCH_PARAM: no PARAM_VALUE after 2 requests"):
            link.param_read("NO_SUCH_PARAM", timeout_s=0.3, retries=1)


def test_home_position_is_the_vehicles(sitl_factory) -> None:  # noqa: ANN001
    sitl = sitl_factory("--home", "47.3977419,8.5455939,488.1")
    with Link.connect(sitl.url, timeout_s=20) as link:
        home = link.request_home()
    assert (home.lat_deg, home.lon_deg) == (47.3977419, 8.5455939)
    assert home.alt_m == pytest.approx(488.1, abs=1e-3)  # HOME_POSITION carries millimetres


def test_mode_arm_disarm_with_acks(sitl) -> None:  # noqa: ANN001
    with Link.connect(sitl.url, timeout_s=20) as link:
        link.set_mode("GUIDED", confirm_timeout_s=20)
        assert link.heartbeat.custom_mode == 4
        link.arm(confirm_timeout_s=20)
        assert link.armed
        link.disarm(confirm_timeout_s=20)
        assert not link.armed
        link.set_mode("LOITER", confirm_timeout_s=20)
        assert link.mode_number("LAND") == 9


def test_refused_command_is_a_one_line_error(sitl) -> None:  # noqa: ANN001
    with Link.connect(sitl.url, timeout_s=20) as link:
        with pytest.raises(CommandFailed) as info:
            link.command_long(31999, (1, 2, 3))
    assert str(info.value) == "MAV_CMD_31999 refused by the vehicle: MAV_RESULT_UNSUPPORTED"
    assert info.value.result == mavlink.MAV_RESULT_UNSUPPORTED


def test_silent_peer_times_out_instead_of_hanging() -> None:
    quiet = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    quiet.bind(("127.0.0.1", 0))  # a port that receives but never answers
    try:
        t0 = time.monotonic()
        with pytest.raises(LinkTimeout, match=r"no vehicle heartbeat on udpout:127.0.0.1:\d+ within 0.5 s"):
            Link.connect(f"udpout:127.0.0.1:{quiet.getsockname()[1]}", timeout_s=0.5)
        assert time.monotonic() - t0 < 30  # bounded, not a hang (generous for loaded machines)
    finally:
        quiet.close()


def test_command_without_answer_times_out_after_retries(sitl, lossy_relay) -> None:  # noqa: ANN001
    relay = lossy_relay(sitl.ports[0], loss=0.0, duplicate=0.0, reorder=0.0)
    with Link.connect(relay.url, timeout_s=20) as link:
        relay.cut()
        with pytest.raises(LinkTimeout, match="MAV_CMD_COMPONENT_ARM_DISARM: no COMMAND_ACK after 3 attempts"):
            link.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), timeout_s=0.2, retries=2)


@pytest.mark.parametrize(
    "url, expected",
    [
        ("udpin:0.0.0.0:14550", ("udpin:0.0.0.0:14550", 0)),
        ("udpout:127.0.0.1:5760", ("udpout:127.0.0.1:5760", 0)),
        ("tcp:localhost:5760", ("tcp:localhost:5760", 0)),
        ("/dev/ttyACM0", ("/dev/ttyACM0", 57600)),
        ("/dev/ttyUSB0,921600", ("/dev/ttyUSB0", 921600)),
        ("serial:/dev/ttyUSB1:115200", ("/dev/ttyUSB1", 115200)),
    ],
)
def test_connection_strings(url: str, expected: tuple[str, int]) -> None:
    assert parse_connection(url) == expected


@pytest.mark.parametrize(
    "url", ["", "udpin:14550", "udpout:host:port", "flight.tlog", "http://x:1", "/dev/ttyUSB0,fast"]
)
def test_bad_connection_strings(url: str, tmp_path: Path) -> None:
    with pytest.raises(BadConnectionString):
        parse_connection(url)
    existing = tmp_path / "log.bin"
    existing.write_bytes(b"")
    with pytest.raises(BadConnectionString, match="names a file"):
        parse_connection(str(existing))


def test_guided_takeoff_climbs(sitl) -> None:  # noqa: ANN001
    with Link.connect(sitl.url, timeout_s=20) as link:
        link.set_mode("GUIDED", confirm_timeout_s=20)
        link.arm(confirm_timeout_s=20)
        link.takeoff(1.2)
        climbed = link.recv({"GLOBAL_POSITION_INT"}, 60, predicate=lambda m: m.relative_alt > 1000)
        assert climbed.relative_alt > 1000  # millimetres above home


def test_mission_start_runs_the_uploaded_mission(sitl) -> None:  # noqa: ANN001
    mission = subgoals_to_mission([Subgoal(0.5, 1.0, 0.0, 1.0)], [0])
    with Link.connect(sitl.url, timeout_s=20) as link:
        mc.upload(link, mission)
        link.set_mode("GUIDED", confirm_timeout_s=20)
        link.arm(confirm_timeout_s=20)
        with link.subscribe({"MISSION_ITEM_REACHED"}, predicate=lambda m: m.seq == 2) as reached:
            link.mission_start(1, len(mission) - 1)
            assert reached.get(60) is not None  # the waypoint after takeoff


def test_a_listening_link_still_reaches_the_vehicle_after_a_reopen(sitl_factory) -> None:  # noqa: ANN001
    """udpin (the vehicle sends to 14550-style ports): after re-opening a silent link, commands go out again."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    link = Link(f"udpin:127.0.0.1:{port}")
    try:
        sitl_factory("--connect", f"udpout:127.0.0.1:{port}")
        link.discover(timeout_s=20.0)
        before = link.param_read("WPNAV_SPEED", timeout_s=2.0)
        link.reopen()
        assert link.param_read("WPNAV_SPEED", timeout_s=2.0, retries=4) == before
    finally:
        link.close()


def test_a_px4_vehicle_gets_its_own_modes_for_guided_and_auto() -> None:
    """A PX4 heartbeat: GUIDED and AUTO (what gcs fly asks for) go out as PX4's Hold and Mission main/sub modes
    (pymavlink's px4_map), answered by a real UDP peer speaking as PX4."""
    from pymavlink import mavutil

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    modes: list[tuple[float, float, float]] = []
    stop = threading.Event()

    def px4() -> None:
        peer, next_hb = None, 0.0
        while not stop.is_set():
            try:
                data, peer = sock.recvfrom(4096)
                for msg in mav.parse_buffer(data) or []:
                    if msg.get_type() == "COMMAND_LONG":
                        if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
                            modes.append((msg.param1, msg.param2, msg.param3))
                        sock.sendto(mav.command_ack_encode(msg.command, mavlink.MAV_RESULT_ACCEPTED).pack(mav), peer)
            except (TimeoutError, mavlink.MAVError):
                pass
            if peer is not None and time.monotonic() >= next_hb:
                hb = mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3)
                sock.sendto(hb.pack(mav), peer)
                next_hb = time.monotonic() + 0.2

    thread = threading.Thread(target=px4, daemon=True)
    thread.start()
    try:
        with Link.connect(f"udpout:127.0.0.1:{sock.getsockname()[1]}", timeout_s=10.0) as link:
            link.set_mode("GUIDED")
            link.set_mode("AUTO")
            with pytest.raises(LinkError, match="unknown PX4 mode 'SPORT'"):
                link.set_mode("SPORT")
    finally:
        stop.set()
        thread.join(5.0)
        sock.close()
    assert modes == [
        tuple(float(v) for v in mavutil.px4_map["LOITER"]),
        tuple(float(v) for v in mavutil.px4_map["MISSION"]),
    ]
