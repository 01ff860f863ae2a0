"""``gcs`` as a user runs it, for the tests: a fresh ``python -m groundstation.cli.main`` process."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

GCS = [sys.executable, "-m", "groundstation.cli.main"]


def run_gcs(*args: str, cwd: Path | None = None, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    """Run ``gcs ARGS`` to the end; stdout and stderr captured as text."""
    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


def start_gcs(*args: str, cwd: Path | None = None) -> subprocess.Popen[str]:
    """Start ``gcs ARGS`` in the background, stdout and stderr piped as text."""
    return subprocess.Popen([*GCS, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd)
