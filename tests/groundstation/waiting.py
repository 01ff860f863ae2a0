"""Waiting for a condition in tests that watch another thread or process (bounded, never a fixed sleep)."""

from __future__ import annotations

import time
from collections.abc import Callable


def eventually(condition: Callable[[], bool], timeout_s: float = 20.0) -> bool:
    """Poll ``condition`` every 50 ms until it holds (True) or ``timeout_s`` passes (False); generous, for a
    loaded machine."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True
