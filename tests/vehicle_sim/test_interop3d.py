"""Other ground stations fly the 3-D vehicle (``vehicle-sim --model quad3d``): MAVProxy (the PyPI package) loads a
3-D QGC WPL mission with a vertical leg, sets AUTO, arms and it is flown to the landing; a pymavlink observer
follows it (its GLOBAL_POSITION_INT shows it went north, which the planar vehicle cannot)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.vehicle_sim.peer import HOME_ALT, HOME_LAT, HOME_LON, MissionProgress, recv
from tests.vehicle_sim.test_mavproxy import MavProxy, load_and_start
from vehicle_sim.protocol.geodesy import Home, global_from_offsets, offsets_from_home_m

pytestmark = pytest.mark.slow
M = mavlink
HOME = Home(HOME_LAT, HOME_LON, HOME_ALT)
LEGS = ((30.0, 0.0, 12.0), (30.0, 25.0, 12.0), (30.0, 25.0, 25.0))


def write_3d_square(tmp_path):
    """Take-off to 10 m, north 30 m, east 25 m, straight up 13 m, land at home (frame 3, relative altitude)."""
    rows = [(0, 1, 0, 16, HOME_LAT, HOME_LON, HOME_ALT), (1, 0, 3, 22, 0.0, 0.0, 10.0)]
    for k, (n, e, u) in enumerate(LEGS, start=2):
        lat, lon = global_from_offsets(n, e, HOME)
        rows.append((k, 0, 3, 16, float(lat), float(lon), u))
    rows.append((len(rows), 0, 3, 21, HOME_LAT, HOME_LON, 0.0))
    path = tmp_path / "square3d.waypoints"
    with open(path, "w") as f:
        f.write("QGC WPL 110\n")
        for seq, cur, frame, cmd, lat, lon, alt in rows:
            f.write(f"{seq}\t{cur}\t{frame}\t{cmd}\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.6f}\t1\n")
    return path, len(rows)


def test_mavproxy_flies_a_3d_mission_on_the_3d_vehicle(sitl, tmp_path):
    s = sitl("--connect", "udpin:127.0.0.1:0", "--model", "quad3d", "--param", "DISARM_DELAY=0", speedup="10")
    proxy = MavProxy(s.ports()[1], tmp_path)
    try:
        assert proxy.wait_line("online system 1"), proxy.seen
        wpl, n_items = write_3d_square(tmp_path)
        load_and_start(proxy, wpl)
        progress = MissionProgress()
        north_max = 0.0
        while not progress.complete:
            r = recv(s.gcs, ["MISSION_ITEM_REACHED", "MISSION_CURRENT", "GLOBAL_POSITION_INT"], timeout=60)
            assert r is not None, (progress.reached, progress.currents, proxy.seen[-20:])
            if r.get_type() == "GLOBAL_POSITION_INT":
                north_max = max(north_max, float(offsets_from_home_m(r.lat / 1e7, r.lon / 1e7, HOME)[0]))
            else:
                progress.add(r)
        assert progress.done() == set(range(1, n_items))
        assert north_max > 25.0  # it went north: a planar vehicle cannot
        assert recv(s.gcs, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    finally:
        proxy.close()
