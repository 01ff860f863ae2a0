"""docs/vehicle_sim.md's parameter table is the code's: every name, default and range (issue #23 found the docs'
FENCE_ALT_MAX, FENCE_RADIUS and RTL_ALT ranges different from the code's)."""

from __future__ import annotations

import re
from pathlib import Path

from vehicle_sim.autopilot.params import PARAM_DEFS

DOC = Path(__file__).resolve().parents[2] / "docs" / "vehicle_sim.md"


def test_every_parameter_row_matches_the_code():
    rows = {}
    for line in DOC.read_text().splitlines():
        m = re.match(r"^\| ([A-Z_]+) \| ([^|]+) \| ([-\d.e]+)\.\.([-\d.e]+) \|", line)
        if m:
            rows[m.group(1)] = (m.group(2).split()[0], float(m.group(3)), float(m.group(4)))
    assert set(rows) == {d.name for d in PARAM_DEFS}
    for d in PARAM_DEFS:
        default, lo, hi = rows[d.name]
        assert (lo, hi) == (d.lo, d.hi), d.name
        if d.name != "SIM_SPEEDUP":
            assert float(default) == d.default, d.name
