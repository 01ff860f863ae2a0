"""The vehicle's MAVLink 2 datagram parser: pymavlink's, with signatures checked in the spec's order."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.protocol.signing import Signing


class VerifyingParser(mavlink.MAVLink):
    """pymavlink's MAVLink 2 parser with :meth:`~vehicle_sim.protocol.signing.Signing.verify` as its signature
    check (installed by :meth:`Signing.install`)."""

    def __init__(self, signing: Signing) -> None:
        super().__init__(None)
        self.robust_parsing = True
        signing.install(self)

    def parse_datagram(self, data: bytes) -> list:
        """Every packet of one UDP datagram; a partial packet at its end is discarded (packets never span
        datagrams)."""
        self.buf = bytearray()
        self.buf_index = 0
        self.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.have_prefix_error = False
        return self.parse_buffer(data) or []
