"""Evidence for the 3-D learner's design (docs/learning3d.md): each choice switched off in turn, on the same
generated ArduCopter mission flights, and two figures of one flight.

Variants, from the planar controller's rule carried over to 3-D to the default, each adding one choice (all with
the one learner's sampler: chains, merge-split moves, polish):

1. ``planar rule``: eq. 10 with the speed saturated in norm at the horizontal speed scale, every observed pose
   a candidate, no locality term, no outlier floor, no arrival fading;
2. ``per-axis scales``: horizontal, climb and descent limits saturate separately (direction kept), at the
   demonstration's scales;
3. ``per-axis observed``: the limits are the demonstrated speeds along each axis;
4. ``+ turning points``: candidates only where the motion changes;
5. ``+ locality``: a subgoal's pull decays with distance;
6. ``+ outlier floor``: an action no subgoal explains costs the same under all (bnirl.likelihood.with_outliers);
7. ``default``: + arrival fading, the horizontal and heading errors fade within 9 m of a subgoal;
8. ``+ split unreached``: + visits that turn away before their subgoal get one where they turned (not default).

Usage: ``python benchmarks/evidence_learn3d.py [--missions 8] [--figures docs/figures]``; prints one JSON object
(also written to ``benchmarks/results/learn3d_evidence.json`` with ``--write``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_learn3d import accuracy  # noqa: E402

from groundstation.frames import FRAME_3D  # noqa: E402
from groundstation.learning.controller3d import Proportional3D  # noqa: E402
from groundstation.learning.pipeline import LearnSettings  # noqa: E402


def variants() -> dict[str, LearnSettings]:
    """The design choices, added one at a time."""
    base = LearnSettings.for_frame(FRAME_3D)
    split = dataclasses.replace(base.subgoals, reach=(15.0, 5.0, float("inf")))
    gains = base.controller.gains

    def spec(**kw) -> Proportional3D:
        return Proportional3D(gains=dataclasses.replace(gains, arrival_m=0.0, **kw))

    plain = dict(turning_candidates=False, locality_per_m=0.0, outlier_nats=0.0)
    return {
        "planar rule": dataclasses.replace(base, controller=spec(limits="scale", saturation="norm"), **plain),
        "per-axis scales": dataclasses.replace(base, controller=spec(limits="scale"), **plain),
        "per-axis observed": dataclasses.replace(base, controller=spec(), **plain),
        "+ turning points": dataclasses.replace(base, controller=spec(), locality_per_m=0.0, outlier_nats=0.0),
        "+ locality": dataclasses.replace(base, controller=spec(), outlier_nats=0.0),
        "+ outlier floor": dataclasses.replace(base, controller=spec()),
        "default": base,
        "+ split unreached": dataclasses.replace(base, subgoals=split),
    }


def figure(out_dir: Path, settings: LearnSettings, name: str, seed: int = 1) -> str:
    """Top view and height over time of one generated flight: track coloured by subgoal, waypoints, subgoals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from groundstation.learning.pipeline import learn_file
    from groundstation.testing import synthetic3d as s3
    from groundstation.testing import synthetic3d_files as f3

    rng = np.random.default_rng(seed)
    wps = s3.random_mission(rng)
    rows = s3.simulate_log(s3.FlightPlan(waypoints=wps, laps=2, flights=1), rng)
    with tempfile.TemporaryDirectory() as tmp:
        (result,) = learn_file(f3.write_tlog(rows, Path(tmp) / "f.tlog"), settings)
    demo, label = result.demo, result.observation_subgoal
    sg = np.array([[s.north_m, s.east_m, s.up_m] for s in result.subgoals])
    cmap = plt.get_cmap("tab20")
    colours = [cmap(k % 20) if k >= 0 else (0.7, 0.7, 0.7, 1.0) for k in label]
    fig, (top, side) = plt.subplots(1, 2, figsize=(13, 5.5))
    top.scatter(demo.pose[:, 1], demo.pose[:, 0], c=colours, s=2)
    top.plot(wps[:, 1], wps[:, 0], "k*", ms=13, label="waypoints (truth)")
    top.scatter(sg[:, 1], sg[:, 0], s=120, facecolors="none", edgecolors="k", linewidths=1.5, label="learned")
    top.set(xlabel="east (m)", ylabel="north (m)", aspect="equal", title=f"{name}: {len(sg)} subgoals")
    top.legend(loc="lower left", fontsize=8)
    side.scatter(demo.t_s, demo.pose[:, 2], c=colours, s=2)
    for k, s in enumerate(result.subgoals):
        side.axhline(s.up_m, color=cmap(k % 20), lw=0.6)
    side.set(xlabel="time (s)", ylabel="up (m)", title="height; lines: learned subgoals' heights")
    fig.tight_layout()
    path = out_dir / f"learning3d_{name.replace(' ', '_').replace('+', 'plus')}.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return str(path)


def main() -> None:
    """Evaluate every variant (and draw the figures) and print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=8)
    parser.add_argument("--figures", type=Path, default=None, help="directory for the two figures")
    parser.add_argument("--write", action="store_true", help="also write benchmarks/results/learn3d_evidence.json")
    args = parser.parse_args()
    out: dict = {"description": __doc__.splitlines()[0], "missions": args.missions, "variants": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, settings in variants().items():
            print(f"evidence_learn3d: {name}...", file=sys.stderr, flush=True)
            out["variants"][name] = accuracy(Path(tmp), args.missions, settings)
    if args.figures:
        args.figures.mkdir(parents=True, exist_ok=True)
        v = variants()
        out["figures"] = [
            figure(args.figures, v["planar rule"], "planar rule"),
            figure(args.figures, v["default"], "default"),
        ]
    text = json.dumps(out, indent=1)
    if args.write:
        (HERE / "results" / "learn3d_evidence.json").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
