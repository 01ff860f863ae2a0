"""``gcs signing-key PASSPHRASE --out KEYFILE``: write the MAVLink 2 signing key of a passphrase to a key file
(permissions 0600) for ``--signing-key @KEYFILE``, so the passphrase need not appear on later command lines."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from groundstation.cli.common import EXIT_OK, RuntimeFailure, UsageError
from groundstation.mavlink.signing import SigningKeyError, key_from_passphrase, write_key_file


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs signing-key``."""
    p.add_argument("passphrase", metavar="PASSPHRASE", help="the passphrase (the key is its SHA-256, as MAVProxy's)")
    p.add_argument("--out", type=Path, metavar="KEYFILE", required=True, help="key file to write (mode 0600)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``gcs signing-key``."""
    try:
        key = key_from_passphrase(args.passphrase)
    except SigningKeyError as exc:
        raise UsageError(str(exc)) from None
    try:
        write_key_file(args.out, key)
    except OSError as exc:
        raise RuntimeFailure(f"{args.out}: cannot write key file: {exc.strerror or exc}") from None
    if args.json:
        print(json.dumps({"path": str(args.out), "bytes": len(key)}))
    else:
        print(f"signing key written to {args.out} (mode 0600); use --signing-key @{args.out}")
    return EXIT_OK
