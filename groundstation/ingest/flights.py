"""Read any demonstration file into its flights at the learning rate: the ingest entry point of the learner.

The format is recognised by the file's first bytes (``ULog`` magic, DataFlash ``A3 95`` records, a MAVLink
frame after an 8-byte timestamp, text DataFlash records ``NAME, v1, v2, ...``), else by its suffix (``.ulg``,
``.bin``, ``.tlog``, ``.log``); anything else is read as a CSV. In the planar frame a file is one demonstration (:mod:`~groundstation.ingest.planar`: a CSV ``t,y,z,
theta`` or a planar vehicle's tlog). In 3-D a CSV (:mod:`~groundstation.ingest.csv3d`) is one flight, and a log
goes through :func:`~groundstation.ingest.logstreams.split_flights` (one flight per armed interval, ground
parts dropped, home from the log). Every flight is resampled by :func:`~groundstation.ingest.track.resample`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from groundstation.frames import PLANAR, Frame
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.logstreams import FlightLog, FlightSettings, LogStreams, split_flights
from groundstation.ingest.track import Demonstration, resample

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_HEAD = b"\xa3\x95"


@dataclass(frozen=True)
class IngestSettings:
    """How flights are found and resampled; None: the frame's default (:class:`~groundstation.frames.Frame`)."""

    rate_hz: float | None = None
    smooth_window_s: float | None = None
    max_gap_s: float | None = None
    min_segment_s: float | None = None
    flights: FlightSettings = field(default_factory=FlightSettings)

    def resample_options(self) -> dict[str, float | None]:
        """Keyword arguments of :func:`~groundstation.ingest.track.resample`."""
        return {
            "rate_hz": self.rate_hz,
            "smooth_window_s": self.smooth_window_s,
            "max_gap_s": self.max_gap_s,
            "min_segment_s": self.min_segment_s,
        }


TEXT_DATAFLASH_NAMES = frozenset({b"FMT", b"PARM", b"MSG", b"GPS", b"ATT", b"IMU", b"MODE", b"POS", b"CTUN", b"CMD"})
"""Message names that make lines ``NAME, ...`` a text DataFlash log (Mission Planner's ``.log``)."""


def is_text_dataflash(head: bytes) -> bool:
    """Whether the first bytes of a file are text DataFlash records: a majority of their first lines are
    ``NAME, ...`` with an upper-case name, among them one of :data:`TEXT_DATAFLASH_NAMES`."""
    lines = [ln.strip() for ln in head.splitlines()[:40] if ln.strip()]
    if not lines:
        return False
    names = [ln.split(b",", 1)[0].strip() for ln in lines if b"," in ln]
    records = [n for n in names if n.isupper() and n.isalnum() and 2 <= len(n) <= 4]
    return 2 * len(records) > len(lines) and any(n in TEXT_DATAFLASH_NAMES for n in records)


def log_kind(path: Path) -> str:
    """``"ulog"``, ``"dataflash"``, ``"dataflash_text"``, ``"tlog"`` or ``"csv"``, by content first, suffix
    second."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError as exc:
        raise DemoFormatError(path, None, f"cannot read file: {exc.strerror or exc}") from exc
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DATAFLASH_HEAD):
        return "dataflash"
    if len(head) > 8 and head[8] in (0xFD, 0xFE):
        return "tlog"
    if is_text_dataflash(head):
        return "dataflash_text"
    suffixes = {".ulg": "ulog", ".bin": "dataflash", ".tlog": "tlog", ".log": "dataflash_text"}
    return suffixes.get(path.suffix.lower(), "csv")


def read_log_streams(path: Path, kind: str) -> LogStreams:
    """The streams of a flight log of a known kind."""
    if kind == "ulog":
        from groundstation.ingest.ulog import read_ulog

        return read_ulog(path)
    if kind in ("dataflash", "dataflash_text"):
        from groundstation.ingest.dataflash import read_dataflash

        return read_dataflash(path, text=kind == "dataflash_text")
    from groundstation.ingest.tlog_streams import read_tlog_streams

    return read_tlog_streams(path)


def read_flight_log(path: str | Path, settings: FlightSettings = FlightSettings()) -> FlightLog:
    """The flights of a ``.tlog``, ``.bin``, ``.log`` or ``.ulg`` (a CSV is not a flight log: use
    :func:`load_flights`)."""
    path = Path(path)
    kind = log_kind(path)
    if kind == "csv":
        raise DemoFormatError(path, None, "not a flight log (.tlog, .bin, .log or .ulg)")
    return split_flights(read_log_streams(path, kind), settings)


def load_flights(
    path: str | Path,
    frame: Frame,
    settings: IngestSettings = IngestSettings(),
    flight: int | None = None,
    streams: LogStreams | None = None,
) -> list[Demonstration]:
    """Every flight of a file in ``frame`` (or only ``flight``, 1-based) at the learning rate; ``streams``: a
    log's streams when they are already read (the frame choice reads them), so a log is read once.

    Raises :class:`DemoFormatError`, one line naming the file and the reason, when nothing can be learned.
    """
    path = Path(path)
    if frame is PLANAR:
        from groundstation.ingest.planar import read_raw

        if flight not in (None, 1):
            raise DemoFormatError(path, None, f"a planar demonstration is one flight; there is no flight {flight}")
        return [resample(read_raw(path), **settings.resample_options())]
    if streams is not None:
        return flights_from_streams(path, streams, settings, flight)
    kind = log_kind(path)
    if kind == "csv":
        from groundstation.ingest.csv3d import read_csv3d

        if flight not in (None, 1):
            raise DemoFormatError(path, None, f"a CSV holds one flight; there is no flight {flight}")
        return [resample(read_csv3d(path), flight=1, **settings.resample_options())]
    return flights_from_streams(path, read_log_streams(path, kind), settings, flight)


def flights_from_streams(
    path: Path, streams: LogStreams, settings: IngestSettings = IngestSettings(), flight: int | None = None
) -> list[Demonstration]:
    """:func:`load_flights` of a 3-D log whose streams are already read."""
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
    return [
        resample(
            f.track,
            flight=f.index,
            home=f.home,
            home_source=f.home_source,
            mission=f.mission,
            **settings.resample_options(),
        )
        for f in chosen
    ]
