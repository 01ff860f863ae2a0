"""`gcs fly` over a signed link, end to end against the real SITL subprocess: with the vehicle's passphrase the
mission is flown and every packet heard is correctly signed; with another passphrase (or none) nothing the vehicle
says is believed and the command fails cleanly, leaving the vehicle on the ground."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from groundstation.mavlink.link import Link
from groundstation.wire.dialect import mavlink
from tests.groundstation.gcs_process import run_gcs
from vehicle_sim.protocol.signing import Signing, key_from_passphrase

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
PASSPHRASE = "correct horse battery staple"

pytestmark = pytest.mark.slow


def fly(*args: str, cwd: Path, timeout_s: float = 240) -> subprocess.CompletedProcess[str]:
    return run_gcs("fly", *args, cwd=cwd, timeout=timeout_s)


def test_signed_fly_against_a_signed_vehicle_completes_with_only_good_signatures(sitl_factory, tmp_path) -> None:  # noqa: ANN001
    sitl = sitl_factory("--signing-key", PASSPHRASE, speedup="20")
    proc = fly(
        str(MISSIONS / "square.csv"),
        "--connect",
        sitl.url,
        "--signing-key",
        PASSPHRASE,
        "--json",
        "--tlog",
        str(tmp_path / "f.tlog"),
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["completed"] and report["all_reached"]
    signing = report["link"]["signing"]
    assert signing["good"] > 100 and signing["bad"] == 0


@pytest.mark.parametrize("key_args", [("--signing-key", "not the vehicle's passphrase"), ()], ids=["wrong", "none"])
def test_fly_without_the_vehicles_key_fails_and_the_vehicle_stays_disarmed(sitl_factory, tmp_path, key_args) -> None:  # noqa: ANN001
    sitl = sitl_factory("--signing-key", PASSPHRASE, links=2, speedup="20")
    proc = fly(
        str(MISSIONS / "square.csv"),
        "--connect",
        sitl.url_for(0),
        *key_args,
        "--json",
        "--link-timeout",
        "5",
        cwd=tmp_path,
        timeout_s=120,
    )
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    # nothing half-reported: the only stdout is the one --json failure object
    assert json.loads(proc.stdout) == {
        "error": proc.stderr.strip().splitlines()[-1].removeprefix("gcs: error: "),
        "exit_status": 1,
    }
    hint = "do the keys match?" if key_args else "does it need --signing-key?"
    assert hint in proc.stderr.strip().splitlines()[-1], proc.stderr
    # a correctly signed observer on the second link sees a vehicle that never armed
    signing = Signing(key_from_passphrase(PASSPHRASE))
    with Link.connect(sitl.url_for(1), timeout_s=20, signing=signing) as observer:
        hb = observer.wait_heartbeat(lambda hb: True, 10, "heard")
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
