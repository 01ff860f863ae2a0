"""Markdown tables of Fig. 3 results (``docs/gridworld.md``, the README).

:func:`detail_table` has one row per method and size with every protocol figure
(mean seconds with its 95 % CI and the set-up part, the 0-1 loss as a count and
as a fraction with CIs, RTDP's rounds and sample-set size, peak memory);
:func:`grid_table` is the compact method x size grid of mean seconds / mean loss.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from bnirl.gridworld.methods import METHODS


def _num(x: float) -> str:
    """Three significant figures, plain notation where it is short."""
    if x == 0:
        return "0"
    return f"{x:.3g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.2e}"


def _ci(r: dict[str, Any], key: str) -> str:
    ci = r.get(f"{key}_ci95")
    return f"{_num(r[key])} ({_num(ci[0])}-{_num(ci[1])})" if ci else _num(r[key])


def _states(n: int) -> str:
    exp = len(str(n)) - 1
    return f"10^{exp}" if n == 10**exp else str(n)


def _ordered(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    order = list(METHODS)
    return sorted(results, key=lambda r: (r["states"], order.index(r["method"])))


def _opt(r: dict[str, Any], key: str, fmt: str = "{:.3f}") -> str:
    return fmt.format(r[key]) if key in r else "-"


def _paired(r: dict[str, Any]) -> str:
    """Mean paired loss difference to BNIRL-VI with its CI and the number of pairs, or "-"."""
    if "loss_minus_vi" not in r:
        return "-"
    ci = r.get("loss_minus_vi_ci95")
    span = f" ({ci[0]:+.3f} to {ci[1]:+.3f})" if ci else ""
    return f"{r['loss_minus_vi']:+.4f}{span}, n={r['loss_minus_vi_compared']}"


def _serial(r: dict[str, Any]) -> str:
    """Whether a parallel method learned exactly the serial subgoals (and on how many runs), or "-"."""
    if "identical_to_serial" not in r:
        return "-"
    return f"{'yes' if r['identical_to_serial'] else 'NO'} ({r['identical_compared']})"


def detail_table(results: Sequence[dict[str, Any]]) -> str:
    """One Markdown row per (size, method) with the protocol's figures (module docstring)."""
    head = (
        "| states | method | n | seconds (95 % CI) | of which set-up | paper loss (95 % CI) "
        "| paper loss count | loss - BNIRL-VI (paired) | planner loss (95 % CI) | eval s | subgoal = target "
        "| = BNIRL-VI | = serial | partitions | rounds | sample set | peak MB |"
    )
    lines = [head, "|" + "---|" * 17]
    for r in _ordered(results):
        label = METHODS[r["method"]].name
        if r.get("skipped"):
            lines.append(f"| {_states(r['states'])} | `{label}` | 0 | skipped: {r['reason']} |" + " |" * 13)
            continue
        sample = f"{r['sample_states_mean']:.0f}" if "sample_states_mean" in r else "-"
        lines.append(
            f"| {_states(r['states'])} | `{label}` | {r['repeats']} | {_ci(r, 'seconds')} "
            f"| {_num(r['setup_seconds'])} | {_ci(r, 'policy_loss')} | {_num(r['policy_loss_count'])} "
            f"| {_paired(r)} | {_ci(r, 'planner_loss')} | {_num(r['eval_seconds'])} "
            f"| {_opt(r, 'target_agreement')} | {_opt(r, 'vi_agreement')} | {_serial(r)} "
            f"| {_opt(r, 'partitions_mean', '{:.2f}')} "
            f"| {_opt(r, 'rounds_mean', '{:.3g}')} | {sample} | {r['peak_mb']:.0f} |"
        )
    return "\n".join(lines)


def grid_table(results: Sequence[dict[str, Any]]) -> str:
    """Method x size grid: ``seconds / paper loss (planner loss)`` (means; ``n=`` where fewer repeats)."""
    sizes = sorted({r["states"] for r in results})
    most = max((r.get("repeats", 0) for r in results), default=0)
    cell = {(r["method"], r["states"]): r for r in results}
    lines = ["| method | " + " | ".join(_states(n) for n in sizes) + " |", "|---|" + "---|" * len(sizes)]
    for name, method in METHODS.items():
        if not any((name, n) in cell for n in sizes):
            continue
        row = []
        for n in sizes:
            r = cell.get((name, n))
            if r is None or r.get("skipped"):
                row.append("-")
                continue
            few = f" (n={r['repeats']})" if r["repeats"] < most else ""
            row.append(f"{_num(r['seconds'])} s / {r['policy_loss']:.3f} ({r['planner_loss']:.3f}){few}")
        lines.append(f"| {method.label} | " + " | ".join(row) + " |")
    return "\n".join(lines)
