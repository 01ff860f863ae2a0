"""Issue #23's packed-frames flood on the real SITL subprocess: one source sends datagrams each packed with
thousands of frames; the real ground station keeps its telemetry and every command is answered."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import drain

pytestmark = pytest.mark.slow
M = mavlink


def _packed(bad_crc: bool, n: int = 2500) -> bytes:
    hb = bytearray(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(M.MAVLink(None, srcSystem=200, srcComponent=190)))
    if bad_crc:
        hb[-1] ^= 0xFF
    return bytes(hb) * n


@pytest.mark.parametrize("bad_crc", [False, True])
def test_the_ground_station_keeps_half_its_telemetry_and_every_answer_under_packed_frames(sitl, bad_crc):
    s = sitl(speedup="1")
    m = s.gcs
    port = s.ports()[0]
    data = _packed(bad_crc)
    stop = threading.Event()

    def flood() -> None:  # 58 datagrams a second from one source, as in the issue
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as f:
            while not stop.is_set():
                f.sendto(data, ("127.0.0.1", port))
                stop.wait(1 / 58)

    flooder = threading.Thread(target=flood, daemon=True)
    flooder.start()
    try:
        time.sleep(0.5)
        drain(m)
        t_end = time.monotonic() + 3.0
        attitudes, answered, asked = 0, 0, 0
        while time.monotonic() < t_end:
            asked += 1
            m.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + 0.5
            acked = False
            while time.monotonic() < deadline:
                msg = m.recv_match(type=["ATTITUDE", "COMMAND_ACK"], blocking=True, timeout=0.05)
                if msg is None or msg.get_srcSystem() != 1:
                    continue
                if msg.get_type() == "ATTITUDE":
                    attitudes += 1
                elif msg.command == M.MAV_CMD_REQUEST_MESSAGE:
                    acked = True
            answered += acked
    finally:
        stop.set()
        flooder.join(5)
    assert answered == asked, (answered, asked)
    assert attitudes / 3.0 >= 5.0, attitudes  # at least half the nominal 10 Hz
