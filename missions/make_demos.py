"""Make the sample hand-held demonstrations (square, cluttered, flip) as motion-capture CSV.

The demonstrations are synthesised by :mod:`groundstation.testing.synthetic` (see its
docstring for the model of the hand and the capture system). The true stations
are written next to each CSV as ``<name>.truth.json``.

Usage: ``python missions/make_demos.py [--seed 7] [--out missions]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from groundstation.testing.synthetic import MAKERS, RATE_HZ


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent)
    args = parser.parse_args()
    for k, (name, make) in enumerate(MAKERS.items()):
        rng = np.random.default_rng([args.seed, k])
        data, stations, order = make(rng)
        lines = [
            f"# {name}: hand-held demonstration, {RATE_HZ:g} Hz motion capture, made by missions/make_demos.py "
            f"--seed {args.seed}",
            "# columns: t [s], y [m east], z [m up], theta [rad roll, unwrapped]",
            "t,y,z,theta",
        ]
        lines += [f"{r[0]:.4f},{r[1]:.5f},{r[2]:.5f},{r[3]:.5f}" for r in data]
        write_atomic(args.out / f"{name}.csv", "\n".join(lines) + "\n")
        truth = {
            "stations": [{"y": y, "z": z, "theta": math.remainder(th, 2 * math.pi)} for y, z, th in stations],
            "visit_order": order,
        }
        write_atomic(args.out / f"{name}.truth.json", json.dumps(truth, indent=2) + "\n")
        print(f"{name}: {data.shape[0]} samples, {data[-1, 0]:.1f} s")


if __name__ == "__main__":
    main()
