"""MAVLink telemetry logs (.tlog): 8-byte big-endian microseconds since the Unix epoch + raw packet, per record.

This is the format MAVProxy, QGroundControl and pymavlink write and read. The writer records both directions,
is safe to call from several threads and hands every record to the file as it comes, so a log survives a crash of
the ground station; a disk that fills cuts the log at its last whole record and never stops the flight.
"""

from __future__ import annotations

import os
import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from groundstation.atomic_file import OutputError, RecordFile

_TIMESTAMP = struct.Struct(">Q")


def tlog_record(packet: bytes, t_s: float) -> bytes:
    """One tlog record: timestamp (us since epoch, low 2 bits 0 = link 0, as pymavlink writes) + packet."""
    usec = int(t_s * 1.0e6) & ~3
    return _TIMESTAMP.pack(usec) + bytes(packet)


class TlogWriter:
    """Append MAVLink packets to a .tlog, one record per packet written straight to the file, from any thread.

    A write that fails (a disk that fills, a size limit) never reaches the caller, which is flying a vehicle:
    the file is cut back to its last whole record, later records are kept in memory (so the flight's report
    still reads the whole flight: :func:`recorded_messages`), and :attr:`error` names the file and the reason
    for the command to report once the flight is over.
    """

    def __init__(self, path: str | os.PathLike[str], append: bool = False) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._file = RecordFile(self.path, append)
        self.records = 0
        self.unwritten: list[tuple[float, bytes]] = []
        """``(t_s, packet)`` of the records after a failed write, in order."""
        self._last_s = 0.0

    @property
    def error(self) -> OutputError | None:
        """Why the file stopped taking records (a full disk), or None."""
        return self._file.error

    def write(self, packet: bytes, t_s: float | None = None) -> None:
        """Record one raw MAVLink packet (sent or received) stamped with t_s (default: now, taken under the lock
        and never before the last record's, so records from two threads stay in time order)."""
        with self._lock:
            if t_s is None:
                t_s = max(time.time(), self._last_s)
            self._last_s = max(self._last_s, t_s)
            if self._file.write(tlog_record(packet, t_s)):
                self.records += 1
            elif self.error is not None:
                self.unwritten.append((t_s, bytes(packet)))

    def close(self) -> None:
        """Sync and close the log (further writes are ignored); a sync that fails is kept in :attr:`error`."""
        with self._lock:
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


PLAUSIBLE_UNIX_S = (1.0e8, 4.1e9)
"""A tlog record's time must lie between 1973 and 2099 (seconds since the Unix epoch) to be taken as one."""


def plausible_unix_s(t_s: float) -> bool:
    """Whether ``t_s`` can be a tlog record's wall-clock time (:data:`PLAUSIBLE_UNIX_S`)."""
    return PLAUSIBLE_UNIX_S[0] <= t_s <= PLAUSIBLE_UNIX_S[1]


def read_tlog(path: str | os.PathLike[str]) -> Iterator[tuple[float, Any]]:
    """Yield (t_s, message) for every decodable record of a tlog, skipping corrupt data.

    Reads with pymavlink's sequential log reader (robust parsing: it resynchronises after garbage). Its
    memory-mapped reader, which ``mavlink_connection`` would pick, fails on some corrupt files; and a reader error
    on a damaged tail ends the log there instead of escaping as a traceback. A record time that cannot be a wall
    clock (little-endian, zero, all ones: :func:`plausible_unix_s`) is replaced by the last one that can, or 0.0
    before any: the messages still count, their own boot times still order them."""
    from groundstation.wire.dialect import mavutil

    if not Path(path).is_file():
        raise FileNotFoundError(f"{path}: no such tlog")
    log = mavutil.mavlogfile(str(path), robust_parsing=True)
    last_s = 0.0
    try:
        while True:
            try:
                msg = log.recv_msg()
            except Exception:  # noqa: BLE001 - pymavlink on a damaged record: the readable part is the log
                return
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                continue
            t = float(getattr(msg, "_timestamp", 0.0) or 0.0)
            if plausible_unix_s(t):
                last_s = t
            yield last_s, msg
    finally:
        log.close()


def recorded_messages(tlog: TlogWriter) -> Iterator[tuple[float, Any]]:
    """Every message a writer was given, as :func:`read_tlog` yields them: those in its file, then those kept in
    memory after its file could not take them."""
    yield from read_tlog(tlog.path)
    if tlog.unwritten:
        from groundstation.wire.dialect import mavlink

        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        for t_s, packet in tlog.unwritten:
            for msg in parser.parse_buffer(packet) or ():
                if msg.get_type() != "BAD_DATA":
                    yield t_s, msg


def write_note(tlog: TlogWriter, text: str, *, system: int, component: int, text_id: int) -> int:
    """Record ``text`` in the log as a long STATUSTEXT from (system, component), chunked per MAVLink 2 (``id``,
    ``chunk_seq``, the last chunk shorter than 50 characters). The note is for the log only: it is never sent on a
    link. Returns the number of chunks written."""
    from groundstation.wire.dialect import mavlink

    packer = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    data = text.encode("utf-8")
    chunks = [data[i : i + 50] for i in range(0, len(data), 50)]
    if not chunks or len(chunks[-1]) == 50:
        chunks.append(b"")  # the spec's end marker: a chunk with a NUL in it
    for seq, chunk in enumerate(chunks):
        msg = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, chunk, text_id, seq)
        tlog.write(bytes(msg.pack(packer)))
    return len(chunks)
