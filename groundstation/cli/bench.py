"""``gcs bench gridworld ...``: benchmarks of the method (the paper's Fig. 3)."""

from __future__ import annotations

import argparse

from bnirl.gridworld import fig3


def configure(name: str, p: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs bench``."""
    p.add_argument("suite", choices=("gridworld",))
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options of the suite")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``gcs bench``."""
    return fig3.main(list(args.rest))
