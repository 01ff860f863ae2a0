"""Every output of every command fails as one line naming the path and the reason, with a non-zero exit and nothing
half-written; a flight that flew keeps its report; ``--json`` failures are one object; odd tlogs never traceback."""

from __future__ import annotations

import json
import os
import resource
import signal
import struct
import subprocess
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from groundstation.cli.main import main
from tests.groundstation.gcs_process import GCS

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
SQUARE = str(MISSIONS / "square.csv")
FSIZE_LIMIT = 150_000
"""A file-size limit (RLIMIT_FSIZE) that stands for a full disk: the compiled controllers (~20 kB), tlogs of a
short flight (~40 kB) and missions fit; a recording (~220 kB) does not."""


def places(tmp_path: Path) -> dict[str, Path]:
    """Unwritable places: an existing directory, a pseudo file system, a folder that does not exist."""
    directory = tmp_path / "a_directory.plan"  # the suffix of a mission, for --out
    directory.mkdir()
    return {"directory": directory, "proc": Path("/proc/nope.plan"), "missing": tmp_path / "no_such_dir" / "f.plan"}


def output_commands(tmp_path: Path) -> dict[str, callable]:
    """Each command with an output option pointed at ``place`` (the other options valid)."""
    return {
        "learn --out": lambda place: ["learn", SQUARE, "--out", str(place)],
        "learn --rrd": lambda place: ["learn", SQUARE, "--rrd", str(place)],
        "review --rrd": lambda place: ["review", str(MISSIONS / "survey3d.tlog"), "--rrd", str(place)],
        "fly --tlog": lambda place: ["fly", SQUARE, "--tlog", str(place), "--quiet"],
        "fly --rrd": lambda place: ["fly", SQUARE, "--rrd", str(place), "--tlog", str(tmp_path / "t.tlog"), "--quiet"],
        "record --out": lambda place: ["record", "--connect", "udpout:127.0.0.1:9", "--out", str(place)],
        "download --out": lambda place: ["download", "--connect", "udpout:127.0.0.1:9", "--out", str(place)],
        "teach --out": lambda place: ["teach", "--demo", SQUARE, "--yes", "--out", str(place)],
        "teach --tlog": lambda place: ["teach", "--demo", SQUARE, "--yes", "--tlog", str(place), "--quiet"],
        "teach --rrd": lambda place: ["teach", "--demo", SQUARE, "--yes", "--rrd", str(place), "--quiet"],
        "signing-key --out": lambda place: ["signing-key", "words", "--out", str(place)],
    }


def listing(tmp_path: Path) -> set[str]:
    return {str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")}


@pytest.mark.parametrize("command", list(output_commands(Path("."))))
def test_every_output_refuses_an_unwritable_place_before_any_work(tmp_path, capsys, command, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a command refused here must leave nothing in the working directory either
    make = output_commands(tmp_path)[command]
    for name, place in places(tmp_path).items():
        before = listing(tmp_path)
        argv = make(place)
        status = main(argv)
        out, err = capsys.readouterr()
        lines = err.strip().splitlines()
        target = argv[argv.index("--out") + 1] if "--out" in argv else str(place)
        assert status == 2, (command, name, err)
        assert len(lines) == 1 and lines[0].startswith("gcs: error: ") and target in lines[0], (command, name, err)
        assert "cannot write" in lines[0] and "Traceback" not in err
        assert out == ""
        assert listing(tmp_path) == before, (command, name)  # nothing written, not even a tlog


@pytest.fixture(scope="module")
def warm_caches() -> None:
    """The compiled controllers and numba's cached sampler of both frames on disk before a limited process runs (a
    process that cannot write its caches compiles them again, for half a minute on a busy machine)."""
    for source in (SQUARE, str(MISSIONS / "survey3d.tlog")):
        subprocess.run([*GCS, "learn", source, "--json"], capture_output=True, timeout=600, check=True)


def limited(*args: str, cwd: Path, limit_bytes: int = FSIZE_LIMIT) -> subprocess.CompletedProcess[str]:
    """``gcs ARGS`` in a process whose files cannot grow past ``limit_bytes`` (a full disk)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails with EFBIG

    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=240, cwd=cwd, preexec_fn=limit)


@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
def test_a_mission_file_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, suffix, warm_caches):
    out = tmp_path / "out" / f"square{suffix}"
    out.parent.mkdir()
    proc = limited("learn", SQUARE, "--out", str(out), "--json", cwd=tmp_path, limit_bytes=200)
    errors = [line for line in proc.stderr.splitlines() if line.startswith("gcs: error:")]
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert errors == [f"gcs: error: {out}: cannot write: File too large"], proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert list(out.parent.iterdir()) == []


def test_a_key_file_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    out = tmp_path / "out" / "gcs.key"
    out.parent.mkdir()
    proc = limited("signing-key", "words", "--out", str(out), cwd=tmp_path, limit_bytes=32)  # a key file is 65 B
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip().splitlines() == [f"gcs: error: {out}: cannot write: File too large"]
    assert list(out.parent.iterdir()) == []


@pytest.mark.parametrize("command", ["learn", "review"])
def test_a_full_disk_is_one_line_and_leaves_no_partial_recording(tmp_path, command, warm_caches):
    rrd = tmp_path / "out" / "r.rrd"
    rrd.parent.mkdir()
    source = SQUARE if command == "learn" else str(MISSIONS / "survey3d.tlog")
    proc = limited(command, source, "--rrd", str(rrd), "--json", cwd=tmp_path)
    errors = [line for line in proc.stderr.splitlines() if line.startswith("gcs: error:")]
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert errors == [f"gcs: error: {rrd}: cannot write: File too large"], proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert json.loads(proc.stdout) == {"error": errors[0][len("gcs: error: ") :], "exit_status": 1}
    assert list(rrd.parent.iterdir()) == []  # no recording, no temporary part of one


@pytest.mark.slow
def test_a_flight_that_flew_keeps_its_report_when_its_recording_cannot_be_written(tmp_path, warm_caches):
    rrd, tlog = tmp_path / "out" / "flight.rrd", tmp_path / "flight.tlog"
    rrd.parent.mkdir()
    proc = limited("fly", SQUARE, "--speedup", "20", "--json", "--tlog", str(tlog), "--rrd", str(rrd), cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr[-2000:]
    (report,) = [json.loads(line) for line in proc.stdout.splitlines()]  # exactly one object: the report
    assert report["completed"] and report["all_reached"]
    assert "rrd" not in report["files"] and report["files"]["tlog"] == str(tlog)
    assert report["output_errors"] == [f"{rrd}: cannot write: File too large"]
    assert proc.stderr.strip().splitlines()[-1] == f"gcs: error: {rrd}: cannot write: File too large"
    assert tlog.stat().st_size > 1000 and list(rrd.parent.iterdir()) == []


def whole_records(tlog: Path) -> int:
    """Records in a tlog, asserting it ends at a record boundary (every record's packet is a whole MAVLink 2
    frame: the STX, its length and the signature flag give its size)."""
    data, at, count = tlog.read_bytes(), 0, 0
    while at < len(data):
        stx, length, incompat = data[at + 8], data[at + 9], data[at + 10]
        assert stx == 0xFD, f"record {count} at byte {at} is not a MAVLink 2 frame"
        at += 8 + 12 + length + (13 if incompat & 0x01 else 0)
        count += 1
    assert at == len(data), f"{tlog} ends inside a record"
    return count


@pytest.mark.slow
def test_a_flight_whose_tlog_fills_the_disk_flies_on_and_reports_the_whole_flight(tmp_path, warm_caches):
    tlog = tmp_path / "flight.tlog"
    limit = 40_000  # a few seconds of telemetry: the disk is full long before the flight ends
    proc = limited("fly", SQUARE, "--speedup", "20", "--json", "--tlog", str(tlog), cwd=tmp_path, limit_bytes=limit)
    assert proc.returncode == 1, proc.stderr[-2000:]
    (report,) = [json.loads(line) for line in proc.stdout.splitlines()]
    assert report["completed"] and report["all_reached"]  # read from what was kept in memory, not the cut file
    assert report["output_errors"] == [f"{tlog}: cannot write: File too large"]
    assert proc.stderr.strip().splitlines()[-1] == f"gcs: error: {tlog}: cannot write: File too large"
    assert "Traceback" not in proc.stderr
    assert limit - 300 < tlog.stat().st_size <= limit and whole_records(tlog) > 100


@pytest.mark.slow
def test_a_teach_session_on_a_full_disk_flies_and_names_every_output_it_could_not_write(tmp_path, warm_caches):
    out = tmp_path / "out"
    out.mkdir()
    demo, tlog, rrd = out / "demo.csv", out / "teach.tlog", out / "teach.rrd"
    args = ("--out", str(demo), "--tlog", str(tlog), "--rrd", str(rrd))
    proc = limited(
        "teach", "--demo", SQUARE, "--speedup", "20", "--yes", "--json", *args, cwd=tmp_path, limit_bytes=60_000
    )
    assert proc.returncode == 1, proc.stderr[-2000:]
    (report,) = [json.loads(line) for line in proc.stdout.splitlines()]
    assert report["completed"] and report["all_reached"]
    poses = out / "demo.poses.csv"
    assert report["output_errors"] == [f"{p}: cannot write: File too large" for p in (poses, tlog, rrd)]
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["demo.csv", "demo.poses.csv", "teach.tlog"]  # no part file
    assert poses.read_text().endswith("\n") and whole_records(tlog) > 100
    lines = poses.read_text().splitlines()
    assert len({len(line.split(",")) for line in lines}) == 1  # every line whole


def test_json_failures_print_one_object_with_the_error(tmp_path, capsys):
    for argv, status in (
        (["learn", str(tmp_path / "missing.csv"), "--json"], 2),
        (["fly", str(tmp_path / "missing.csv"), "--json"], 2),
        (["learn", SQUARE, "--json", "--sweeps", "0"], 2),
    ):
        assert main(argv) == status
        out, err = capsys.readouterr()
        obj = json.loads(out)
        assert obj["exit_status"] == status and obj["error"] in err and err.count("\n") == 1


@pytest.mark.slow
def test_a_flight_refused_before_take_off_leaves_no_tlog_behind(tmp_path):
    proc = subprocess.run(
        [*GCS, "fly", SQUARE, "--speedup", "20", "--takeoff-alt", "50", "--json"],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert "mission rejected" in json.loads(proc.stdout)["error"]
    assert list(tmp_path.iterdir()) == []  # the default tlog (square-<time>.tlog here) is gone


def frame(msg, seq: int = 0) -> bytes:
    packer = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    packer.seq = seq
    return bytes(msg.pack(packer))


FRAMES = [
    frame(mavlink.MAVLink_heartbeat_message(2, 3, 81, 4, 4, 3)),
    frame(mavlink.MAVLink_local_position_ned_message(1000, 0.0, 1.0, -2.0, 0.1, 0.2, 0.0)),
    frame(mavlink.MAVLink_attitude_message(1000, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)),
    frame(mavlink.MAVLink_mission_current_message(2, 5, 0, 0)),
    frame(mavlink.MAVLink_statustext_message(6, b"hello", 0, 0)),
]
stamps = st.one_of(
    st.integers(0, 2**64 - 1).map(lambda v: struct.pack(">Q", v)),
    st.integers(1_600_000_000_000_000, 1_900_000_000_000_000).map(lambda v: struct.pack("<Q", v)),  # little-endian
    st.just(b"\xff" * 8),
    st.just(b"\x00" * 8),
)
records = st.lists(
    st.one_of(
        st.tuples(stamps, st.sampled_from(FRAMES)).map(lambda r: r[0] + r[1]),
        st.binary(max_size=40),  # garbage between records
        st.sampled_from(FRAMES).map(lambda f: f[: len(f) // 2]),  # a truncated frame
    ),
    max_size=25,
)


@settings(max_examples=25, deadline=None)
@given(records=records)
def test_the_tlog_review_holds_any_bytes(records, tmp_path_factory):
    """Whatever a file holds: a clean recording (exit 0) or one line and exit 2, never a traceback."""
    tmp = tmp_path_factory.mktemp("odd")
    log, rrd = tmp / "odd.tlog", tmp / "odd.rrd"
    log.write_bytes(b"".join(records))
    argv = ["review", str(log), "--rrd", str(rrd), "--frame", "planar"]
    read, write = os.pipe()
    saved = os.dup(2)
    os.dup2(write, 2)  # the SDK and the command write to fd 2; keep them out of the test's output
    try:
        status = main(argv)
    finally:
        os.dup2(saved, 2)
        os.close(write)
        os.close(saved)
        os.close(read)
    assert status in (0, 2)
    assert (status == 0) == rrd.exists()


def test_a_file_without_mavlink_is_refused_with_one_line(tmp_path, capsys):
    for name, data in (("empty.tlog", b""), ("text.tlog", b"not a telemetry log\n" * 50)):
        path = tmp_path / name
        path.write_bytes(data)
        assert main(["review", str(path), "--rrd", str(tmp_path / "r.rrd")]) == 2
        _, err = capsys.readouterr()
        assert err.strip() == f"gcs: error: {path}: no MAVLink messages in this file: not a telemetry log"
    assert not (tmp_path / "r.rrd").exists()


def test_a_recording_the_disk_cannot_take_is_one_line_naming_the_file_that_keeps_it(sitl_factory, tmp_path):
    sitl = sitl_factory("--carry", SQUARE, speedup="10")
    out = tmp_path / "recorded.csv"
    proc = limited("record", "--connect", sitl.url, "--out", str(out), cwd=tmp_path, limit_bytes=20_000)
    assert proc.returncode == 1, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    part = tmp_path / "recorded.csv.part"
    assert last == f"gcs: error: {part}: cannot write: File too large (what was recorded before is kept in it)"
    assert "Traceback" not in proc.stderr and not out.exists()
    kept = part.read_text().splitlines()  # every whole line written before the disk filled is there
    assert kept[0].startswith("t,y,z,theta") and len(kept) > 100
