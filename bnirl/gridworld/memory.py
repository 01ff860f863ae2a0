"""Peak resident memory of this process and its worker processes (Linux ``/proc``).

A run's peak is the high-water mark ``VmHWM`` of every process involved, reset
before the run by writing 5 to ``/proc/PID/clear_refs``. Workers are this
process's live ``multiprocessing`` children (the local planning pool).
Elsewhere the reset is unavailable and the peak falls back to the process's
lifetime maximum (``getrusage``).
"""

from __future__ import annotations

import multiprocessing
import os
import resource


def process_tree() -> list[int]:
    """This process and its live multiprocessing children (local worker pools)."""
    return [os.getpid(), *(int(p.pid) for p in multiprocessing.active_children() if p.pid)]


def reset_peak(pids: list[int]) -> bool:
    """Reset the peak-RSS high-water mark of the given processes; False where impossible."""
    ok = True
    for pid in pids:
        try:
            with open(f"/proc/{pid}/clear_refs", "w") as fh:
                fh.write("5")
        except OSError:
            ok = False
    return ok


def peak_mb(pids: list[int]) -> float:
    """Sum of the peak RSS (VmHWM) of the given processes, in MB."""
    total = 0.0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmHWM:"):
                        total += float(line.split()[1]) / 1024.0
                        break
        except OSError:
            if pid == os.getpid():
                total += resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return total
