"""``gcs signing-key PASSPHRASE --out KEYFILE``: write the MAVLink 2 signing key of a passphrase to a key file
(permissions 0600) for ``--signing-key @KEYFILE``, so the passphrase need not appear on later command lines."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from groundstation.atomic_file import atomic_write_text
from groundstation.cli.common import EXIT_OK, RuntimeFailure, UsageError, writable_outputs
from vehicle_sim.protocol.signing import KEY_BYTES, SigningKeyError, key_from_passphrase


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs signing-key``."""
    p.add_argument("passphrase", metavar="PASSPHRASE", help="the passphrase (the key is its SHA-256, as MAVProxy's)")
    p.add_argument("--out", type=Path, metavar="KEYFILE", required=True, help="key file to write (mode 0600)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def write_key_file(path: Path, key: bytes) -> None:
    """Write a key file atomically with permissions 0600: the key as 64 hex digits and a newline (what
    :func:`vehicle_sim.protocol.signing.read_key_file` reads)."""
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"a signing key has {KEY_BYTES} bytes, not {len(key)}")
    atomic_write_text(path, key.hex() + "\n", mode=0o600, encoding="ascii")


def run(args: argparse.Namespace) -> int:
    """``gcs signing-key``."""
    try:
        key = key_from_passphrase(args.passphrase)
    except SigningKeyError as exc:
        raise UsageError(str(exc)) from None
    writable_outputs(args.out)
    try:
        write_key_file(args.out, key)
    except OSError as exc:
        raise RuntimeFailure(str(exc)) from None
    if args.json:
        print(json.dumps({"path": str(args.out), "bytes": len(key)}))
    else:
        print(f"signing key written to {args.out} (mode 0600); use --signing-key @{args.out}")
    return EXIT_OK
