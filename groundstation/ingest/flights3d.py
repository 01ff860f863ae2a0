"""Read any 3-D demonstration file into flights at the learning rate: the ingest entry point of the 3-D learner.

The format is recognised by the file's first bytes (``ULog`` magic, DataFlash ``A3 95`` records, a MAVLink
frame after an 8-byte timestamp), else by its suffix (``.ulg``, ``.bin``, ``.tlog``); anything else is read as a
3-D CSV (:mod:`~groundstation.ingest.csv3d`), which is one flight. Logs go through
:func:`~groundstation.ingest.logstreams.split_flights` (one flight per armed interval, ground parts dropped,
home from the log) and every flight is resampled (:func:`~groundstation.ingest.track3d.resample_track`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.logstreams import FlightLog, FlightSettings, LogStreams, split_flights
from groundstation.ingest.track3d import (
    DEFAULT_MAX_GAP_S,
    DEFAULT_MIN_SEGMENT_S,
    DEFAULT_RATE_HZ_3D,
    DEFAULT_SMOOTH_WINDOW_S_3D,
    Demonstration3D,
    resample_track,
)

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_HEAD = b"\xa3\x95"


@dataclass(frozen=True)
class Ingest3DSettings:
    """How flights are found and resampled."""

    rate_hz: float = DEFAULT_RATE_HZ_3D
    smooth_window_s: float = DEFAULT_SMOOTH_WINDOW_S_3D
    max_gap_s: float = DEFAULT_MAX_GAP_S
    min_segment_s: float = DEFAULT_MIN_SEGMENT_S
    flights: FlightSettings = field(default_factory=FlightSettings)


def log_kind(path: Path) -> str:
    """``"ulog"``, ``"dataflash"``, ``"tlog"`` or ``"csv"``, by content first, suffix second."""
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise DemoFormatError(path, None, f"cannot read file: {exc.strerror or exc}") from exc
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DATAFLASH_HEAD):
        return "dataflash"
    if len(head) > 8 and head[8] in (0xFD, 0xFE):
        return "tlog"
    return {".ulg": "ulog", ".bin": "dataflash", ".tlog": "tlog"}.get(path.suffix.lower(), "csv")


def read_log_streams(path: Path, kind: str) -> LogStreams:
    """The streams of a flight log of a known kind."""
    if kind == "ulog":
        from groundstation.ingest.ulog3d import read_ulog3d

        return read_ulog3d(path)
    if kind == "dataflash":
        from groundstation.ingest.dataflash3d import read_dataflash3d

        return read_dataflash3d(path)
    from groundstation.ingest.tlog3d import read_tlog3d

    return read_tlog3d(path)


def read_flight_log(path: str | Path, settings: FlightSettings = FlightSettings()) -> FlightLog:
    """The flights of a ``.tlog``, ``.bin`` or ``.ulg`` (a CSV is not a flight log: use :func:`load_flights_3d`)."""
    path = Path(path)
    kind = log_kind(path)
    if kind == "csv":
        raise DemoFormatError(path, None, "not a flight log (.tlog, .bin or .ulg)")
    return split_flights(read_log_streams(path, kind), settings)


def load_flights_3d(
    path: str | Path,
    settings: Ingest3DSettings = Ingest3DSettings(),
    flight: int | None = None,
    streams: LogStreams | None = None,
) -> list[Demonstration3D]:
    """Every flight of a file (or only ``flight``, 1-based) as a :class:`Demonstration3D` at the learning rate;
    ``streams``: the log's streams when they are already read (the frame choice reads them), so it is read once.

    Raises :class:`DemoFormatError`, one line naming the file and the reason, when nothing can be learned.
    """
    path = Path(path)
    if streams is not None:
        return flights_from_streams(path, streams, settings, flight)
    kind = log_kind(path)
    if kind == "csv":
        from groundstation.ingest.csv3d import read_csv3d

        if flight not in (None, 1):
            raise DemoFormatError(path, None, f"a CSV holds one flight; there is no flight {flight}")
        return [resample_track(read_csv3d(path), flight=1, **_resample_options(settings))]
    return flights_from_streams(path, read_log_streams(path, kind), settings, flight)


def _resample_options(settings: Ingest3DSettings) -> dict[str, float]:
    return {
        "rate_hz": settings.rate_hz,
        "smooth_window_s": settings.smooth_window_s,
        "max_gap_s": settings.max_gap_s,
        "min_segment_s": settings.min_segment_s,
    }


def flights_from_streams(
    path: Path, streams: LogStreams, settings: Ingest3DSettings = Ingest3DSettings(), flight: int | None = None
) -> list[Demonstration3D]:
    """:func:`load_flights_3d` of a log whose streams are already read (the frame choice reads them first)."""
    resample = _resample_options(settings)
    log = split_flights(streams, settings.flights)
    chosen = [f for f in log.flights if flight is None or f.index == flight]
    if not chosen:
        if flight is not None:
            reason = {s.index: s.reason for s in log.skipped}.get(flight)
            total = len(log.flights) + len(log.skipped)
            raise DemoFormatError(
                path,
                None,
                f"flight {flight}: {reason}" if reason else f"there is no flight {flight} (the log has {total})",
            )
        raise DemoFormatError(path, None, log.refusal())
    return [resample_track(f.track, flight=f.index, home=f.home, home_source=f.home_source, **resample) for f in chosen]
