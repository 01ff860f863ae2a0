"""Outputs a reader never sees half of, and the one-line error when an output cannot be written.

* :func:`atomic_write_bytes` and :func:`atomic_write_text`: a temporary file beside the target, fsync, rename:
  a reader sees the old file or the
  whole new one, whatever happens to the writer (kill -9 included).
* :func:`check_writable`: before any work, whether a file can be created at a path (not a directory, its folder
  exists and takes a new file: a read-only or pseudo file system such as ``/proc`` does not), by creating and
  removing a temporary file there; so a command refuses an unusable output up front instead of after a flight.
* :class:`RecordFile`: a log appended one record at a time straight to the file (a crash loses nothing handed
  over); a record the disk refuses cuts the file back to its last whole record and ends the writing.
* :class:`OutputError`: ``PATH: cannot write: REASON``, what every writer raises.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path
from typing import cast


class OutputError(OSError):
    """An output that cannot be written; the message is one line naming the path and the reason."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        super().__init__(f"{path}: cannot write: {reason}")
        self.path = str(path)
        self.reason = reason


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        return exc.strerror or errno.errorcode.get(exc.errno or 0, "") or str(exc)
    return str(exc)


def check_writable(path: str | os.PathLike[str]) -> None:
    """OutputError unless a file can be created at ``path`` (module docstring); nothing is left behind."""
    target = Path(path)
    if target.is_dir():
        raise OutputError(target, "it is a directory")
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise OutputError(target, f"no such directory {directory}")
    if target.exists() and not os.access(target, os.W_OK):
        raise OutputError(target, "permission denied")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=directory)
    except OSError as exc:
        raise OutputError(target, _reason(exc)) from None
    os.close(fd)
    os.unlink(probe)


def _new_file_mode(target: Path) -> int:
    """The permissions a plainly written file would get: the replaced file's, else 0o666 less the umask (a
    temporary file is created 0o600)."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0o022)
        os.umask(umask)
        return 0o666 & ~umask


def atomic_write_text(
    path: str | os.PathLike[str], text: str, *, mode: int | None = None, encoding: str = "utf-8"
) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_write_bytes`), lines ending in ``\\n``."""
    atomic_write_bytes(path, text.encode(encoding), mode=mode)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, mode: int | None = None) -> None:
    """Write ``data`` to ``path`` atomically; ``mode`` sets the permissions before any byte is written (e.g.
    0o600 for a secret; by default those of a plainly written file). The temporary file is removed if anything fails; OutputError names path and reason."""
    target = Path(path)
    if target.is_dir():
        raise OutputError(target, "it is a directory")
    directory = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise OutputError(target, _reason(exc)) from None
    try:
        os.fchmod(fd, _new_file_mode(target) if mode is None else mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp_name, target)
    except BaseException as exc:
        try:
            os.unlink(tmp_name)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise OutputError(target, _reason(exc)) from None
        raise


class RecordFile:
    """A file appended one record at a time, unbuffered (module docstring). :meth:`write` never raises: when the
    disk refuses a record the file is cut back to the records before it, closed, and :attr:`error` says why;
    later records are refused. Not thread-safe: a writer shared by threads holds its own lock."""

    def __init__(self, path: str | os.PathLike[str], append: bool = False) -> None:
        self.path = Path(path)
        self._file = open(self.path, "ab" if append else "wb", buffering=0)  # noqa: SIM115 - closed in close()
        self._whole_bytes = self._file.seek(0, os.SEEK_END)
        self.error: OutputError | None = None

    def write(self, record: bytes) -> bool:
        """Hand ``record`` to the file whole; False when it is not written (refused now or before, or closed)."""
        if self.error is not None or self._file.closed:
            return False
        view = memoryview(record)
        try:
            while view:
                view = view[self._file.write(view) :]
        except OSError as exc:
            self._fail(exc)
            return False
        self._whole_bytes += len(cast(bytes, view.obj))  # the view's own bytes (typeshed: any Buffer)
        return True

    def _fail(self, exc: OSError) -> None:
        self.error = OutputError(self.path, exc.strerror or str(exc))
        with contextlib.suppress(OSError):
            os.ftruncate(self._file.fileno(), self._whole_bytes)
        with contextlib.suppress(OSError):
            self._file.close()

    def close(self) -> None:
        """Sync and close (further records are refused); a sync that fails is kept in :attr:`error`."""
        if self._file.closed:
            return
        try:
            os.fsync(self._file.fileno())
        except OSError as exc:
            self._fail(exc)
            return
        self._file.close()
