"""Atomic output files: written to a temporary file beside the target, then renamed over it.

A reader (or a killed run) never sees a half-written figure or results file.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable


def write_atomic(path: str, write: Callable[[str], None], suffix: str = "") -> None:
    """Call ``write(tmp_path)`` on a temporary file in ``path``'s directory, then rename it to ``path``."""
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".gridworld-", suffix=suffix, dir=directory)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; results are for sharing
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json_atomic(obj: object, path: str) -> None:
    """Write ``obj`` as one JSON object to ``path`` atomically."""

    def write(tmp: str) -> None:
        with open(tmp, "w") as fh:
            json.dump(obj, fh)
            fh.write("\n")

    write_atomic(path, write, suffix=".json")
