"""`gcs review` of a telemetry log written by another ground station: MAVProxy flying our learned mission."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

from rerun.chunk import RrdReader

from groundstation.flight.log import flightlog_from_tlog
from tests.groundstation.gcs_process import run_gcs

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def gcs(*args: str) -> subprocess.CompletedProcess[str]:
    return run_gcs(*args, timeout=120)


def test_review_of_a_mavproxy_flight_log(sitl_factory, mavproxy, tmp_path: Path) -> None:  # noqa: ANN001
    mission = tmp_path / "flip.waypoints"
    assert gcs("learn", str(MISSIONS / "flip.csv"), "--out", str(mission), "--radius", "0.3").returncode == 0
    sitl = sitl_factory(speedup="4")
    proxy = mavproxy(sitl.url)
    proxy.wait_for("online system 1")
    proxy.send(f"wp load {mission}")
    proxy.wait_for("MISSION_ACK: TYPE_MISSION: ACCEPTED")
    proxy.send("mode AUTO")
    proxy.wait_for("AUTO>")
    proxy.send("arm throttle")
    proxy.wait_for("DISARMED", timeout_s=60)  # the mission ends with a landing and an automatic disarm
    tlog = next(tmp_path.rglob("mav.tlog"))  # MAVProxy's own telemetry log in its state directory
    deadline = time.monotonic() + 20  # MAVProxy writes its log from a thread: wait for the last item's report
    while 6 not in flightlog_from_tlog(str(tlog)).reached_seqs and time.monotonic() < deadline:
        time.sleep(0.5)
    proxy.close()
    log = flightlog_from_tlog(str(tlog))
    assert log.sysid == 1 and log.position.shape[0] > 20
    rrd = tmp_path / "mavproxy.rrd"
    proc = gcs("review", str(tlog), "--rrd", str(rrd), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["vehicle"] == {"sysid": 1, "compid": 1}
    assert out["reached"][-1] == 6 and out["positions"] > 20 and out["attitudes"] > 20
    chunks = {c.entity_path: c.to_record_batch() for c in RrdReader(rrd).stream()}
    rolls = [r[0] for r in chunks["/telemetry/roll_deg"].column("Scalars:scalars").to_pylist()]
    assert max(abs(r) for r in rolls) > 170  # the flip MAVProxy flew is in the review
    assert "/plane/flight/path" in chunks and "/events" in chunks
