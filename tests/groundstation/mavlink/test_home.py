"""Finding the vehicle's home when it does not answer MAV_CMD_REQUEST_MESSAGE: GET_HOME_POSITION, the
HOME_POSITION stream, item 0 of its mission, or a clear error naming each attempt. The vehicles are pymavlink
peers over real loopback UDP; the mission is served by the SITL's own mission server."""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink import mavutil

from groundstation.mavlink.link import HomeUnavailable, Link
from groundstation.mavlink.mission_client import vehicle_home
from groundstation.wire.dialect import mavlink
from vehicle_sim.mavlink.mission_server import MissionServer
from vehicle_sim.protocol.geodesy import Home
from vehicle_sim.protocol.mission_item import home_item

HOME = Home(47.3977419, 8.5455939, 488.125)
FAST = {"timeout_s": 0.3, "retries": 1, "stream_wait_s": 1.5}


class HomePeer:
    """An ArduPilot-like vehicle that answers only what it is told to: ``acks`` {command: MAV_RESULT} (others get
    no COMMAND_ACK at all), ``sends_home_on`` commands after whose ACK it sends HOME_POSITION, ``stream_home``
    at 2 Hz, and mission downloads (item 0 = home) when ``serves_mission``."""

    def __init__(
        self,
        *,
        acks: dict[int, int] | None = None,
        sends_home_on: tuple[int, ...] = (),
        stream_home: bool = False,
        serves_mission: bool = False,
    ) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=1, dialect="ardupilotmega"
        )
        self.acks = acks or {}
        self.sends_home_on = sends_home_on
        self.stream_home = stream_home
        self.commands: list[int] = []
        home = home_item(HOME)
        self.server = (
            MissionServer(
                lambda msg, link: self.conn.mav.send(msg),
                lambda: HOME,
                lambda: (home,),
                lambda: 0,
                lambda items, plan: None,
                lambda: True,
                lambda text: None,
            )
            if serves_mission
            else None
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.conn.port.getsockname()[1]}"

    def _send_home(self) -> None:
        self.conn.mav.home_position_send(
            int(round(HOME.lat_deg * 1e7)),
            int(round(HOME.lon_deg * 1e7)),
            int(round(HOME.alt_m * 1000)),
            0,
            0,
            0,
            [1, 0, 0, 0],
            0,
            0,
            0,
        )

    def _run(self) -> None:
        next_hb = next_home = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.conn.clients and now >= next_hb:
                self.conn.mav.heartbeat_send(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mavlink.MAV_STATE_STANDBY
                )
                next_hb = now + 0.2
            if self.stream_home and self.conn.clients and now >= next_home:
                self._send_home()
                next_home = now + 0.5
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            if msg.get_type() == "COMMAND_LONG":
                self.commands.append(msg.command)
                if msg.command in self.acks:
                    self.conn.mav.command_ack_send(msg.command, self.acks[msg.command], 0, 0, 255, 190)
                    if msg.command in self.sends_home_on:
                        self._send_home()
            elif self.server is not None:
                self.server.handle(msg, "gcs")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()


@pytest.fixture
def peer():  # noqa: ANN201
    made: list[HomePeer] = []

    def make(**kwargs: object) -> HomePeer:
        made.append(HomePeer(**kwargs))  # type: ignore[arg-type]
        return made[-1]

    yield make
    for p in made:
        p.close()


def assert_home(home: Home) -> None:
    assert (home.lat_deg, home.lon_deg) == (HOME.lat_deg, HOME.lon_deg)
    assert home.alt_m == pytest.approx(HOME.alt_m, abs=1e-3)


def test_get_home_position_when_request_message_is_unsupported(peer) -> None:  # noqa: ANN001
    vehicle = peer(
        acks={
            mavlink.MAV_CMD_REQUEST_MESSAGE: mavlink.MAV_RESULT_UNSUPPORTED,
            mavlink.MAV_CMD_GET_HOME_POSITION: mavlink.MAV_RESULT_ACCEPTED,
        },
        sends_home_on=(mavlink.MAV_CMD_GET_HOME_POSITION,),
    )
    with Link.connect(vehicle.url, timeout_s=10) as link:
        assert_home(link.request_home(**FAST))
    assert vehicle.commands[:1] == [mavlink.MAV_CMD_REQUEST_MESSAGE]
    assert mavlink.MAV_CMD_GET_HOME_POSITION in vehicle.commands


def test_the_streamed_home_position_when_no_command_is_answered(peer) -> None:  # noqa: ANN001
    vehicle = peer(stream_home=True)
    with Link.connect(vehicle.url, timeout_s=10) as link:
        assert_home(link.request_home(**FAST))


def test_item_0_of_the_mission_when_no_home_position_comes_at_all(peer) -> None:  # noqa: ANN001
    vehicle = peer(serves_mission=True)
    with Link.connect(vehicle.url, timeout_s=10) as link:
        assert_home(vehicle_home(link, **FAST))
    assert {mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_GET_HOME_POSITION} <= set(vehicle.commands)


def test_a_vehicle_that_gives_no_home_is_a_one_line_error_naming_each_attempt(peer) -> None:  # noqa: ANN001
    vehicle = peer(acks={mavlink.MAV_CMD_GET_HOME_POSITION: mavlink.MAV_RESULT_ACCEPTED})
    with Link.connect(vehicle.url, timeout_s=10) as link:
        with pytest.raises(HomeUnavailable) as info:
            vehicle_home(link, **FAST)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(
        "no HOME_POSITION from the vehicle: MAV_CMD_REQUEST_MESSAGE unanswered after 2 attempts; "
        "MAV_CMD_GET_HOME_POSITION accepted but no HOME_POSITION followed; none streamed "
        "within 1.5 s; and its mission could not be read for item 0: mission download: no "
        "MISSION_COUNT"
    )
