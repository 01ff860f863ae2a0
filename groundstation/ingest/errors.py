"""What every demonstration reader shares: the one-line file error, and the limits every track is held to."""

from __future__ import annotations

from pathlib import Path

MIN_SAMPLES = 10
"""Fewest samples a demonstration (or a flight) may have after resampling."""
MAX_GAP_S = 3.0
"""Longest gap between two samples that is interpolated across (planar CSVs refuse longer ones; 3-D tracks are
split into segments at them)."""


class DemoFormatError(ValueError):
    """A demonstration file that cannot be used; the message names file and line."""

    def __init__(self, path: str | Path, line: int | None, problem: str) -> None:
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {problem}")
        self.path = str(path)
        self.line = line
        self.problem = problem
