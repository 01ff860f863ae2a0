"""Atomic outputs: whole or absent, the one-line error, and the permissions a plainly written file gets."""

from __future__ import annotations

import os

import pytest

from groundstation.atomic_file import OutputError, atomic_write_bytes, atomic_write_text


def test_a_new_file_gets_the_umask_permissions_not_the_temporary_files(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write_bytes(tmp_path / "a.rrd", b"\x00\x01")
    finally:
        os.umask(old)
    assert (tmp_path / "a.rrd").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "a.rrd").read_bytes() == b"\x00\x01"


def test_a_replaced_file_keeps_its_permissions_and_an_explicit_mode_wins(tmp_path):
    target = tmp_path / "m.plan"
    target.write_text("old")
    target.chmod(0o604)
    atomic_write_text(target, "new\n")
    assert target.stat().st_mode & 0o777 == 0o604 and target.read_text() == "new\n"
    atomic_write_text(tmp_path / "key", "secret", mode=0o600)
    assert (tmp_path / "key").stat().st_mode & 0o777 == 0o600


def test_an_unwritable_target_is_one_line_and_leaves_nothing(tmp_path):
    (tmp_path / "dir").mkdir()
    with pytest.raises(OutputError, match=r"dir: cannot write: it is a directory$"):
        atomic_write_bytes(tmp_path / "dir", b"x")
    with pytest.raises(OutputError, match=r"cannot write: No such file or directory$"):
        atomic_write_bytes(tmp_path / "missing" / "f", b"x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir"]
