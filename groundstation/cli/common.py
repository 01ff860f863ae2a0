"""Conventions shared by every ``gcs`` command: exit statuses, the two error kinds, argument types, progress
lines and the Rerun viewer options. Standard library only, so that ``gcs --help`` imports nothing heavy."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import NoReturn

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
"""128 + SIGINT, what a shell reports for a program stopped by Ctrl-C (also used for SIGTERM)."""


class UsageError(Exception):
    """Bad usage or bad input: exit status 2."""


class RuntimeFailure(Exception):
    """The command could not complete (link timeout, vehicle refused...): exit status 1. ``reported``: the command
    already printed its result (a flight's report), so ``--json`` prints no second object."""

    def __init__(self, message: str, *, reported: bool = False) -> None:
        super().__init__(message)
        self.reported = reported


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = float(text)
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


class Progress:
    """Progress lines on stderr, shown only once an operation has run for ``after_s`` seconds."""

    def __init__(self, enabled: bool = True, after_s: float = 1.0) -> None:
        self.enabled = enabled
        self.after_s = after_s
        self.t0 = time.perf_counter()

    def __call__(self, text: str) -> None:
        if self.enabled and time.perf_counter() - self.t0 >= self.after_s:
            print(text, file=sys.stderr, flush=True)


def writable_outputs(*paths: Path | None) -> None:
    """Every output path given can be written (:func:`groundstation.atomic_file.check_writable`), checked before
    any work; UsageError (exit 2) naming the first that cannot."""
    from groundstation.atomic_file import OutputError, check_writable

    for path in paths:
        if path is not None:
            try:
                check_writable(path)
            except OutputError as exc:
                raise UsageError(str(exc)) from None


def add_viewer_options(p: argparse.ArgumentParser) -> None:
    """--spawn / --web: open the written recording in the Rerun viewer."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--spawn", action="store_true", help="open the recording in the Rerun viewer")
    g.add_argument("--web", action="store_true", help="serve the recording to the Rerun web viewer (Ctrl-C stops)")


def maybe_view(args: argparse.Namespace, rrd: Path | None) -> None:
    """Open ``rrd`` in the viewer if --spawn or --web was given."""
    if not (getattr(args, "spawn", False) or getattr(args, "web", False)) or rrd is None:
        return
    from groundstation.review.rerun_log import open_viewer

    sys.stdout.flush()
    open_viewer(rrd, web=args.web)
