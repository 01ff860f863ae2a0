"""Demonstration CSVs, any frame: the file as text, the header and rows checked, the columns as numbers.

A header row names the columns (any order, any case); blank lines and lines starting with ``#`` are ignored, so
are other columns, quotes around fields (``"t","y"`` as spreadsheets write them) and trailing commas. Every
problem is a :class:`~groundstation.ingest.errors.DemoFormatError` naming the file and line: a file that cannot
be read, is empty, binary or not UTF-8; a missing, duplicated or half-given column group; a row with too many or
too few fields, a value that is not a finite number; fewer than ``MIN_SAMPLES`` rows; time that does not
increase. What the columns mean is the frame reader's (:mod:`~groundstation.ingest.planar`,
:mod:`~groundstation.ingest.csv3d`).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groundstation.ingest.errors import MIN_SAMPLES, DemoFormatError


@dataclass(frozen=True)
class Columns:
    """The columns a CSV format reads: ``required`` ones, and optional ``groups`` given all together or not."""

    required: tuple[str, ...]
    groups: tuple[tuple[str, ...], ...]
    needs: str
    """The end of the missing-column message, e.g. ``header must name t,y,z,theta``."""

    @property
    def known(self) -> tuple[str, ...]:
        """Every column read."""
        return self.required + tuple(c for g in self.groups for c in g)


@dataclass(frozen=True)
class Table:
    """The columns read, as numbers, and where each row came from."""

    columns: dict[str, np.ndarray]
    lines: list[int]
    """File line of each row."""
    header_line: int


def read_text(path: str | Path) -> str:
    """A demonstration file's text; DemoFormatError when it cannot be read, is empty, binary or not UTF-8."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DemoFormatError(path, None, f"cannot read file: {exc.strerror or exc}") from exc
    if not data.strip():
        raise DemoFormatError(path, None, "file is empty")
    if b"\x00" in data[:65536]:
        raise DemoFormatError(path, None, "binary file, not a CSV demonstration")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise DemoFormatError(path, line, "not UTF-8 text (binary file?)") from exc


def split_fields(line: str) -> list[str]:
    """The comma-separated fields of a line, quotes removed ("t","y" as spreadsheets write it), without the
    empty fields of trailing commas."""
    if '"' in line:
        fields = [f.strip() for f in next(csv.reader([line], skipinitialspace=True))]
    else:
        fields = [f.strip() for f in line.split(",")]
    while fields and not fields[-1]:
        fields.pop()
    return fields


def _check_header(header: list[str], columns: Columns, source: str, line: int) -> None:
    missing = [c for c in columns.required if c not in header]
    if missing:
        raise DemoFormatError(source, line, f"missing column(s) {', '.join(missing)}; {columns.needs}")
    for group in columns.groups:
        present = [c for c in group if c in header]
        if present and len(present) != len(group):
            raise DemoFormatError(source, line, f"columns {','.join(group)} must be given together (or not at all)")
    dupes = sorted({c for c in header if header.count(c) > 1})
    if dupes:
        raise DemoFormatError(source, line, f"duplicate column(s) {', '.join(dupes)}")


def _to_floats(rows: list[list[str]], line_numbers: list[int], names: list[str], source: str) -> np.ndarray:
    try:
        values = np.array(rows, dtype=np.float64)
    except ValueError:
        for r, fields in enumerate(rows):
            for c, value in enumerate(fields):
                try:
                    float(value)
                except ValueError:
                    raise DemoFormatError(
                        source, line_numbers[r], f"non-numeric value {value!r} in column {names[c]!r}"
                    ) from None
        raise AssertionError("unreachable: numpy rejected values that Python accepts") from None
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise DemoFormatError(source, line_numbers[r], f"non-finite value {rows[r][c]!r} in column {names[c]!r}")
    return values


def parse_table(text: str, source: str, columns: Columns) -> Table:
    """The checked columns of CSV text (module docstring); ``source`` names it in error messages."""
    header: list[str] | None = None
    header_line = 0
    rows: list[list[str]] = []
    line_numbers: list[int] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = split_fields(line)
        if header is None:
            header, header_line = [f.lower() for f in fields], number
            _check_header(header, columns, source, number)
            continue
        if len(fields) != len(header):
            raise DemoFormatError(source, number, f"expected {len(header)} fields, found {len(fields)}")
        rows.append(fields)
        line_numbers.append(number)
    if header is None:
        raise DemoFormatError(source, None, "file is empty")
    used = [c for c, name in enumerate(header) if name in columns.known]
    if len(used) < len(header):  # other columns (labels, extra sensors) are not read
        rows = [[fields[c] for c in used] for fields in rows]
    names = [header[c] for c in used]
    values = _to_floats(rows, line_numbers, names, source).reshape(len(rows), len(names))
    if len(rows) < MIN_SAMPLES:
        raise DemoFormatError(source, header_line, f"only {len(rows)} samples; at least {MIN_SAMPLES} are needed")
    col = {name: values[:, k] for k, name in enumerate(names)}
    t = col["t"]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        r = int(back[0]) + 1
        raise DemoFormatError(source, line_numbers[r], f"time does not increase ({t[r - 1]:g} s then {t[r]:g} s)")
    return Table(col, line_numbers, header_line)
