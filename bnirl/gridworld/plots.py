"""Figures of the Grid World reproduction: Fig. 3 (time and loss vs states) and Fig. 1 (RTDP growth).

Both are drawn from plain data (Fig. 3 from the benchmark's JSON result
objects, so runs of separate invocations can be merged and re-plotted) and
written atomically as PNG (a temporary file in the target directory, renamed).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from bnirl.gridworld.figure1 import Figure1Data
from bnirl.gridworld.files import write_atomic

STYLES: dict[str, tuple[str, str]] = {
    "bnirl-vi": ("o", "-"),
    "abbeel-vi": ("s", "-"),
    "bnirl-rtdp": ("^", "--"),
    "abbeel-rtdp": ("v", "--"),
    "bnirl-rtdp-parallel": ("D", ":"),
    "bnirl-rtdp-zero-outside": ("<", "--"),
    "bnirl-rtdp-farfield": ("P", "-."),
    "abbeel-rtdp-farfield": ("X", "-."),
}
"""Marker and line style per method."""
LOSS_FLOOR = 1e-3
"""Losses are drawn on a log axis; zero is drawn at this floor."""


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_atomic(fig: Any, path: str) -> None:
    """Write a matplotlib figure to ``path`` as PNG via a temporary file and a rename."""
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=120), suffix=".png")


def _errors(y: np.ndarray, ci: list, floor: float) -> np.ndarray:
    """(2, n) asymmetric error bars from CIs (none where a CI is missing), above ``floor``."""
    lo = np.array([c[0] if c else v for c, v in zip(ci, y, strict=True)])
    hi = np.array([c[1] if c else v for c, v in zip(ci, y, strict=True)])
    yf = np.maximum(y, floor)
    return np.stack([yf - np.maximum(lo, floor), np.maximum(hi, floor) - yf])


def write_fig3(results: Sequence[dict[str, Any]], labels: dict[str, str], path: str, title: str) -> None:
    """Fig. 3a (seconds incl. set-up), 3b (the paper's 0-1 loss, exact Q*) and the planner-fidelity
    loss (greedy in the planner's own Q) vs states, means with 95 % CIs."""
    plt = _pyplot()
    fig, (ax_t, ax_l, ax_p) = plt.subplots(1, 3, figsize=(17, 4.8))
    for method, label in labels.items():
        pts = sorted((r for r in results if r["method"] == method and not r.get("skipped")), key=lambda r: r["states"])
        if not pts:
            continue
        marker, line = STYLES.get(method, ("o", "-"))
        x = np.array([r["states"] for r in pts], dtype=float)
        kw = dict(marker=marker, linestyle=line, markersize=6, capsize=3, label=label)
        t = np.array([r["seconds"] for r in pts])
        line_t = ax_t.errorbar(x, t, yerr=_errors(t, [r["seconds_ci95"] for r in pts], 0.0), **kw)
        if any(r["setup_seconds"] > 0 for r in pts):  # the same runs without the one-off set-up
            ax_t.plot(
                x,
                [r["run_seconds"] for r in pts],
                marker=marker,
                linestyle=":",
                linewidth=0.8,
                markerfacecolor="none",
                color=line_t.lines[0].get_color(),
            )
        for ax, key in ((ax_l, "policy_loss"), (ax_p, "planner_loss")):
            loss = np.array([r[key] for r in pts])
            ax.errorbar(
                x, np.maximum(loss, LOSS_FLOOR), yerr=_errors(loss, [r[f"{key}_ci95"] for r in pts], LOSS_FLOOR), **kw
            )
    floor = f"loss fraction (mean; 0 drawn at {LOSS_FLOOR:g})"
    for ax, sub, ylab in (
        (ax_t, "(a) time per demonstration, set-up included (hollow: without)", "seconds (mean)"),
        (ax_l, "(b) 0-1 policy loss: the learned reward's optimal actions", floor),
        (ax_p, "planner fidelity: greedy in the planner's own Q", floor),
    ):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("number of states")
        ax.set_ylabel(ylab)
        ax.set_title(sub, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    try:
        save_atomic(fig, path)
    finally:
        plt.close(fig)


def write_figure1(data: Figure1Data, path: str) -> None:
    """Fig. 1: the sample set and its values at three rounds, and the set's size per round."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.3), gridspec_kw={"width_ratios": [1, 1, 1, 1.1]})
    world = data.world
    vmax = max(float(v.max()) for _, _, v in data.snapshots)
    xs, ys = world.coords(data.demo.states)
    gx, gy = world.coords(data.goal)
    image = None
    for ax in axes[len(data.snapshots) : 3]:
        ax.axis("off")  # fewer than three distinct rounds
    for ax, (rnd, states, values) in zip(axes[:3], data.snapshots, strict=False):
        grid = np.full(world.n_states, np.nan)
        grid[states] = values
        image = ax.imshow(
            grid.reshape(world.height, world.width),
            origin="upper",
            cmap="viridis",
            vmin=0.0,
            vmax=vmax,
            interpolation="nearest",
        )
        ax.plot(xs, ys, color="white", linewidth=0.8)
        ax.plot([gx], [gy], marker="*", color="red", markersize=12)
        ax.set_title(f"round {rnd + 1}: {states.size} states")
        ax.set_xticks([])
        ax.set_yticks([])
    if image is not None:
        fig.colorbar(image, ax=list(axes[:3]), shrink=0.8, label=f"value on the sample set ({data.boundary} boundary)")
    rounds = np.arange(1, data.result.sizes.size + 1)
    axes[3].step(rounds, data.result.sizes, where="post")
    axes[3].axhline(data.result.states.size, color="grey", linestyle=":", linewidth=0.8)
    axes[3].set_xlabel("round")
    axes[3].set_ylabel("sample-set size")
    axes[3].set_title(f"growth ({data.result.rounds} rounds)")
    axes[3].grid(True, alpha=0.3)
    fig.suptitle(
        f"Paper RTDP ({data.boundary}) on a {world.width} x {world.height} demonstration "
        f"({data.demo.n_observations} steps, seed {data.seed}), candidate = its final state"
    )
    try:
        save_atomic(fig, path)
    finally:
        plt.close(fig)
