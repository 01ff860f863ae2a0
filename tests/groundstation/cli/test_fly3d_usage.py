"""`gcs fly` refusals about the 3-D options: one line on stderr, exit 2, nothing flown (no SITL is started)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.groundstation.cli.test_fly_cli import MISSIONS, gcs


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--wind-mps", "3"], "--wind-mps is an option of the 3-D SITL"),
        (["--frame", "3d", "--gust-mps", "-2"], "--gust-mps must be >= 0"),
    ],
)
def test_3d_options_are_checked_before_anything_flies(tmp_path, args, needle):
    proc = gcs(
        "fly", str(MISSIONS / "square.csv"), *args, "--tlog", str(tmp_path / "x.tlog"), cwd=tmp_path, timeout=120
    )
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr.strip().splitlines()[-1]
    assert "Traceback" not in proc.stderr
    assert not Path(tmp_path / "x.tlog").exists()


def test_a_3d_log_without_flights_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "nothing.csv"
    bad.write_text("t,x,y,z,yaw\n0,0,0,0,0\n1,0,0,0,0\n")
    proc = gcs("fly", str(bad), "--tlog", str(tmp_path / "x.tlog"), cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert "nothing.csv" in last and "Traceback" not in proc.stderr
