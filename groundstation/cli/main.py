"""``gcs``: the ground station's command line.

Every command that produces a result accepts ``--json`` and then prints exactly one JSON object on stdout;
progress goes to stderr. Exit status: 0 success, 1 runtime failure, 2 bad usage or input, 130 interrupted.
Errors are one line on stderr.

Each command lives in its own module of this package (``learn``, ``fly``, ``mission`` for upload and download,
``review``, ``record``, ``bench``, ``signing_key``) with ``configure(name, parser)``; this dispatcher imports
only the module of the command being run, so ``gcs --help`` starts without loading numpy, CasADi or pymavlink.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

from groundstation.atomic_file import OutputError
from groundstation.cli.common import EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_USAGE, Parser, RuntimeFailure, UsageError
from groundstation.interrupts import interrupt_behind

COMMANDS: dict[str, tuple[str, str]] = {
    "learn": ("groundstation.cli.learn", "learn subgoals from a demonstration file"),
    "fly": ("groundstation.cli.fly", "learn (from a demonstration) or read a mission, upload, fly, land, report"),
    "upload": ("groundstation.cli.mission", "upload a mission file to a vehicle and verify it"),
    "download": ("groundstation.cli.mission", "download the vehicle's mission to a file"),
    "review": ("groundstation.cli.review", "turn a telemetry log (ours or another GCS's) into a Rerun recording"),
    "record": ("groundstation.cli.record", "record a demonstration from a vehicle's pose stream to CSV"),
    "teach": ("groundstation.cli.teach", "learn live from a carried demonstration, then fly what it was shown"),
    "bench": ("groundstation.cli.bench", "benchmarks of the method: `gcs bench gridworld --help` (the paper's Fig. 3)"),
    "signing-key": ("groundstation.cli.signing_key", "write the MAVLink 2 signing key of a passphrase to a key file"),
}
"""Command name -> (module, one-line help)."""


def _command_in(argv: Sequence[str]) -> str | None:
    """The command named on the command line (the first word that is not an option), if any."""
    return next((word for word in argv if not word.startswith("-")), None)


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The ``gcs`` parser; only the command named in ``argv`` gets its arguments (its module is imported)."""
    parser = Parser(prog="gcs", description="Learn subgoals from a demonstration and fly them over MAVLink.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    chosen = _command_in(argv)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            importlib.import_module(module).configure(name, p)
    return parser


def _failed(argv: Sequence[str], message: str, status: int) -> int:
    """The one-line error on stderr and, under ``--json``, the one JSON object on stdout that says it."""
    print(f"gcs: error: {message}", file=sys.stderr)
    if "--json" in argv:
        import json

        print(json.dumps({"error": message, "exit_status": status}), flush=True)
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gcs`` console script. A failure is one line on stderr (and, with ``--json``, one
    object ``{"error", "exit_status"}`` on stdout, unless the command already printed its report)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser(argv).parse_args(argv)
        viewer = getattr(args, "spawn", False) or getattr(args, "web", False)
        if viewer and getattr(args, "rrd", None) is None and args.command != "teach":  # teach's view is live
            raise UsageError(f"gcs {args.command}: --spawn and --web need --rrd FILE")
        func: Callable[[argparse.Namespace], int] = args.func
        return func(args)
    except UsageError as exc:
        return _failed(argv if not getattr(exc, "reported", False) else (), str(exc), EXIT_USAGE)
    except (RuntimeFailure, OutputError) as exc:
        return _failed(argv if not getattr(exc, "reported", False) else (), str(exc), EXIT_FAILURE)
    except KeyboardInterrupt as exc:  # also flight.fly.Interrupted, raised by SIGINT / SIGTERM during a flight
        return _interrupted(exc)
    except SystemError as exc:  # a signal that arrived while compiled (numba) code called back into Python
        interrupt = interrupt_behind(exc)
        if interrupt is None:
            raise
        return _interrupted(interrupt)


def _interrupted(exc: KeyboardInterrupt) -> int:
    name = getattr(exc, "signal_name", "SIGINT")
    print(f"gcs: interrupted ({name})", file=sys.stderr)
    return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
