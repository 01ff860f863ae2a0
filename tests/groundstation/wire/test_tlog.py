"""tlog writer/reader: the standard record format, flushing, threads, corrupt data."""

from __future__ import annotations

import os
import struct
import threading
from pathlib import Path

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from groundstation.wire.tlog import TlogWriter, read_tlog, tlog_record  # noqa: E402


def packets(n: int, src_system: int = 1) -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=1)
    out = []
    for i in range(n):
        msg = (
            mavlink.MAVLink_attitude_message(i, 0.01 * i, 0.0, 0.0, 0.1, 0.0, 0.0)
            if i % 2
            else mavlink.MAVLink_heartbeat_message(2, 3, 81, 4, 3, 3)
        )
        out.append(bytes(msg.pack(mav)))
    return out


def test_record_layout_is_big_endian_microseconds_then_packet() -> None:
    packet = packets(1)[0]
    record = tlog_record(packet, 1_700_000_000.123456)
    (usec,) = struct.unpack(">Q", record[:8])
    assert usec == 1_700_000_000_123456 & ~3
    assert record[8:] == packet


def test_written_log_reads_back_with_pymavlink_and_with_our_reader(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    raw = packets(20)
    with TlogWriter(path) as log:
        for i, packet in enumerate(raw):
            log.write(packet, t_s=1_700_000_000.0 + i * 0.25)
    got = list(read_tlog(path))
    assert [t for t, _ in got] == [1_700_000_000.0 + i * 0.25 for i in range(20)]
    assert [bytes(m.get_msgbuf()) for _, m in got] == raw
    conn = mavutil.mavlink_connection(str(path))  # pymavlink's own tlog reader
    types = []
    while (msg := conn.recv_msg()) is not None:
        types.append(msg.get_type())
    assert types == ["HEARTBEAT", "ATTITUDE"] * 10


def test_every_record_is_on_disk_before_close(tmp_path: Path) -> None:
    path = tmp_path / "live.tlog"
    raw = packets(3)
    log = TlogWriter(path)
    expected = 0
    for packet in raw:
        log.write(packet)
        expected += 8 + len(packet)
        assert path.stat().st_size == expected
    assert len(list(read_tlog(path))) == 3
    log.close()
    log.write(raw[0])  # after close: ignored, not an exception
    assert path.stat().st_size == expected


def test_concurrent_writers_never_interleave_records(tmp_path: Path) -> None:
    path = tmp_path / "threads.tlog"
    per_thread = 200
    with TlogWriter(path) as log:

        def worker(sysid: int) -> None:
            for packet in packets(per_thread, src_system=sysid):
                log.write(packet)

        threads = [threading.Thread(target=worker, args=(s,)) for s in (1, 2, 3, 4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    got = list(read_tlog(path))
    assert len(got) == 4 * per_thread
    for sysid in (1, 2, 3, 4):
        assert sum(1 for _, m in got if m.get_srcSystem() == sysid) == per_thread


def test_reader_skips_corrupt_and_truncated_records(tmp_path: Path) -> None:
    path = tmp_path / "bad.tlog"
    raw = packets(6)
    corrupt = bytearray(raw[2])
    corrupt[12] ^= 0xFF  # payload byte flipped: CRC fails
    with open(path, "wb") as fh:
        t = 1_700_000_000.0
        for i, packet in enumerate(raw[:5]):
            fh.write(tlog_record(bytes(corrupt) if i == 2 else packet, t + i))
        fh.write(tlog_record(raw[5], t + 5)[:-4])  # cut short, as if the ground station died mid-write
    got = list(read_tlog(path))
    assert [bytes(m.get_msgbuf()) for _, m in got] == [raw[0], raw[1], raw[3], raw[4]]
    assert [ts for ts, _ in got] == [t, t + 1, t + 3, t + 4]
