"""What a generated log gets wrong on purpose (:class:`LogFaults`), and the clock and rows it implies: the pathologies
of real logs for the writers of :mod:`groundstation.testing.synthetic3d_files` and
:mod:`groundstation.testing.dataflash_writer`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.testing.synthetic3d import LogRows


@dataclass(frozen=True)
class LogFaults:
    """Pathologies to put into a written log."""

    no_fix_s: float = 0.0
    """The first seconds have no position (GLOBAL_POSITION_INT with latitude = longitude = 0)."""
    reboot_before: tuple[int, ...] = ()
    """Flights (1-based) before which the autopilot reboots: its boot clock starts again."""
    duplicate_link: bool = False
    """Every message is recorded a second time, 50 ms later, as if received over a second link."""
    gaps: tuple[tuple[float, float], ...] = ()
    """``(start_s, length_s)`` spans of lost telemetry (times since power-up)."""
    no_home: bool = False
    """The log states no home (no HOME_POSITION, no ORGN home): the reader must take the arming position."""
    telemetry_hz: float = 0.0
    """Position and attitude streamed at this rate (a ground station's radio link: 1-2 Hz); 0: every 10 Hz row."""
    telemetry_jitter_s: float = 0.0
    """Each streamed message is sent up to this much before or after its nominal time."""
    telemetry_drop: float = 0.0
    """Fraction of the streamed position and attitude messages lost on the link."""
    telemetry_seed: int = 0


def boot_times(rows: LogRows, faults: LogFaults) -> np.ndarray:
    """Each row's time on the autopilot's boot clock: time since power-up, restarted (at 2.5 s) by reboots."""
    t = rows.t_s.copy()
    boot_t = t.copy()
    for f in sorted(faults.reboot_before):
        first = np.flatnonzero(rows.flight == f)
        if first.size == 0:
            continue
        at = t[first[0]] - 12.0  # rebooted on the ground, 12 s before arming
        after = t >= at
        boot_t[after] = t[after] - at + 2.5
    return boot_t


def kept_rows(rows: LogRows, faults: LogFaults) -> np.ndarray:
    """(M,) the rows not lost in a gap of ``faults``."""
    keep = np.ones(rows.t_s.shape[0], dtype=bool)
    for start, length in faults.gaps:
        keep &= ~((rows.t_s >= start) & (rows.t_s < start + length))
    return keep
