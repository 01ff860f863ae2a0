"""The real Vehicle in the test's own process, on a real loopback socket, stepped by the test with a fake wall clock.

No subprocess and no pacing: :meth:`InProcessVehicle.pump` handles what arrived and advances sim time by ticks;
the wall clock the link timers read (peer expiry, rate limits, mission retries, GCS failsafe) is a
:class:`FakeClock` the test advances. Ground stations are :class:`Station` objects: a UDP socket and a pymavlink
encoder/parser.
"""

from __future__ import annotations

import math
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.mavlink.endpoint import LinkSpec
from vehicle_sim.sim import SimOptions, Vehicle

M = mavlink


class FakeClock:
    """A wall clock that moves only when told to."""

    def __init__(self, t_s: float = 1000.0) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s

    def advance(self, dt_s: float) -> None:
        self.t_s += dt_s


class Station:
    """A ground station on its own loopback socket talking to the in-process vehicle."""

    def __init__(self, vehicle: InProcessVehicle, sysid: int, compid: int, key: bytes | None = None) -> None:
        self.vehicle = vehicle
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.enc = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        if key is not None:
            self.enc.signing.secret_key, self.enc.signing.sign_outgoing = key, True
        self.inbox: list = []

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def send(self, msg) -> None:
        """One message to the vehicle."""
        self.sock.sendto(msg.pack(self.enc), ("127.0.0.1", self.vehicle.port))

    def heartbeat(self) -> None:
        """A GCS heartbeat, as every ground station sends at 1 Hz."""
        self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3))

    def read(self) -> list:
        """Everything received since the last read (also kept in ``inbox``)."""
        out = []
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                break
            out.extend(m for m in self.parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA")
        self.inbox.extend(out)
        return out

    def ask(self, msg, want: str, cond=None, ticks: int = 5):
        """Send ``msg``, pump the vehicle, and return the first reply of type ``want`` (None if none came)."""
        self.read()
        self.send(msg)
        for _ in range(ticks):
            self.vehicle.pump()
            for m in self.read():
                if m.get_type() == want and (cond is None or cond(m)):
                    return m
        return None

    def command(self, cmd: int, *params: float):
        """COMMAND_LONG to 1/1 and its COMMAND_ACK (or None)."""
        p = list(params) + [0.0] * (7 - len(params))
        return self.ask(M.MAVLink_command_long_message(1, 1, cmd, 0, *p), "COMMAND_ACK", lambda a: a.command == cmd)

    def close(self) -> None:
        self.sock.close()


class InProcessVehicle:
    """``vehicle_sim.sim.Vehicle`` on ``udpin:127.0.0.1:0`` in this process; ``params`` as ``--param`` NAME=VALUE."""

    def __init__(self, *, params: dict[str, float] | None = None, **opts) -> None:
        self.clock = FakeClock()
        options = SimOptions(
            links=[LinkSpec("udpin", "127.0.0.1", 0)], speedup=math.inf, params=dict(params or {}), **opts
        )
        self.v = Vehicle(options, now=self.clock)
        self.port = self.v.endpoint.local_ports()[0]
        self.stations: list[Station] = []

    def station(self, sysid: int = 255, compid: int = 190, key: bytes | None = None) -> Station:
        """A new ground station socket."""
        st = Station(self, sysid, compid, key)
        self.stations.append(st)
        return st

    def pump(self, ticks: int = 1, wall_s_per_tick: float = 0.0) -> None:
        """Handle what arrived and advance ``ticks`` 20 ms ticks (and the fake wall clock)."""
        for _ in range(ticks):
            self.v.poll_links()
            self.v.step()
            self.clock.advance(wall_s_per_tick)

    def fly_until(self, cond, max_s: float, st: Station | None = None, heartbeat_every_s: float = 1.0) -> bool:
        """Step (wall clock at sim pace, ``st`` heartbeating) until ``cond()``; False if ``max_s`` sim s passed."""
        dt = self.v.cfg.block_s
        next_beat = 0.0
        for k in range(int(round(max_s / dt))):
            if st is not None and k * dt >= next_beat:
                st.heartbeat()
                next_beat += heartbeat_every_s
            self.pump(1, dt)
            if cond():
                return True
        return False

    def close(self) -> None:
        for st in self.stations:
            st.close()
        self.v.endpoint.close()
