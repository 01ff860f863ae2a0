"""`benchmarks/bench_gridworld.py --merge` (parts put back together, re-runs replace) and `--probe`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "bench_gridworld.py"


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=600)


def test_parts_merge_in_order_a_rerun_replaces_and_the_tables_are_written(tmp_path: Path):
    parts = []
    for name, sizes, methods in (("a", "100,400", "bnirl-vi,bnirl-rtdp"),
                                 ("b", "900", "bnirl-vi,bnirl-rtdp"),
                                 ("c", "100", "bnirl-rtdp")):
        out = tmp_path / f"{name}.json"
        proc = _bench("--sizes", sizes, "--methods", methods, "--repeats", "2", "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        parts.append(out)
    md = tmp_path / "t.md"
    proc = _bench("--merge", *map(str, parts), "--markdown", str(md), "--plot", str(tmp_path / "f.png"))
    assert proc.returncode == 0, proc.stderr
    merged = json.loads(proc.stdout)
    keys = [(r["method"], r["states"]) for r in merged["results"]]
    assert keys == [("bnirl-vi", 100), ("bnirl-rtdp", 100), ("bnirl-vi", 400), ("bnirl-rtdp", 400),
                    ("bnirl-vi", 900), ("bnirl-rtdp", 900)]
    assert merged["replaced"] == [{"method": "bnirl-rtdp", "states": 100, "by_part": 2}]
    rerun = json.loads(parts[2].read_text())["results"][0]
    assert merged["results"][1] == rerun  # the later part's cell, not the first one's
    assert merged["config"]["sizes"] == [100, 400, 900] and merged["config"]["complete"] is True
    text = md.read_text()
    assert text.count("| 10^2 | `bnirl-rtdp` | 2 |") == 1 and "| BNIRL, RTDP (paper) |" in text
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_a_missing_part_is_one_line_and_status_2(tmp_path: Path):
    proc = _bench("--merge", str(tmp_path / "nope.json"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "nope.json" in proc.stderr


def test_probe_plans_a_sample_of_one_demonstrations_candidates():
    proc = _bench("--probe", "--sizes", "400", "--repeat", "1", "--candidates", "3")
    assert proc.returncode == 0, proc.stderr
    p = json.loads(proc.stdout)["probe"]
    assert p["sampled"] == len(p["runs"]) == min(3, p["candidates"])
    assert all(r["rounds"] >= 1 and 0 < r["sample_states"] <= 400 for r in p["runs"])
    mean_s = sum(r["seconds"] for r in p["runs"]) / len(p["runs"])
    assert p["extrapolated_planning_s"] == pytest.approx(mean_s * p["candidates"])
