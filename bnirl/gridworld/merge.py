"""Fig. 3 results of several benchmark invocations put back together (``bench_gridworld.py --merge``).

A long sweep runs size by size, and a long cell (a method at a size) can run
in parts, each part a range of its demonstrations (``--first-repeat K
--repeats n``). Per method and size the parts' cells are taken in the order of
the files given: a cell whose demonstrations overlap an earlier one's is a
re-run and replaces every earlier cell of that method and size (listed under
``replaced``); a cell with other demonstrations is *pooled* with the earlier
ones (listed under ``pooled``), and its statistics are computed again from
every run (``per_run``). Pooled ranges must join up into one range
(demonstrations K ... K+n-1). A part's note that it was stopped early is kept
(prefixed with its demonstrations) unless the pooled cell has the sweep's
repeats.

Pooling needs each run's figures (``per_run``, :func:`bnirl.gridworld.cells.runs_from_result`);
a part written by an earlier version without the paper's loss per run is a
one-line error. The set-up of a pooled cell is the parts' set-up weighted by
their repeats. Agreement figures across cells (``vi_agreement``,
``identical_to_serial``) are recomputed on the merged cells
(:func:`bnirl.gridworld.agreement.annotate`).
"""

from __future__ import annotations

from dataclasses import dataclass

from bnirl.gridworld.agreement import annotate
from bnirl.gridworld.cells import Cell, RunRecord, runs_from_result
from bnirl.gridworld.methods import METHODS

_CELL_EXTRAS = ("workers", "engine")
"""Figures of a cell that describe how it ran, kept from its first part."""


@dataclass(frozen=True)
class _Segment:
    part: int
    result: dict

    @property
    def first(self) -> int:
        return int(self.result.get("first_repeat", 0))

    @property
    def stop(self) -> int:
        return self.first + int(self.result.get("repeats", 0))


def merge_parts(parts: list[dict]) -> dict:
    """One result object from the JSON outputs of several invocations (module docstring)."""
    order = list(METHODS)
    segments: dict[tuple[str, int], list[_Segment]] = {}
    replaced = []
    for i, part in enumerate(parts):
        for r in part["results"]:
            key = (r["method"], r["states"])
            new = _Segment(i, r)
            held = segments.setdefault(key, [])
            if held and (_skipped(r) or any(_skipped(s.result) or _overlap(s, new) for s in held)):
                replaced.append({"method": key[0], "states": key[1], "by_part": i})
                held.clear()
            held.append(new)
    cells: dict[tuple[str, int], dict] = {}
    pooled: list[dict] = []
    for key, held in segments.items():
        if len(held) == 1:
            cells[key] = held[0].result
            continue
        cells[key] = pool_results(held)
        pooled.append(
            {
                "method": key[0],
                "states": key[1],
                "parts": [{"part": s.part, "first_repeat": s.first, "repeats": s.stop - s.first} for s in held],
            }
        )
    results = sorted(cells.values(), key=lambda r: (r["states"], order.index(r["method"])))
    annotate(results)
    configs = [p["config"] for p in parts]
    config = dict(configs[0])
    config["sizes"] = sorted({n for c in configs for n in c["sizes"]})
    config["methods"] = [m for m in METHODS if any(m in c["methods"] for c in configs)]
    config["repeats"] = max(c["repeats"] for c in configs)
    for entry in pooled:  # a part's "stopped after n of N repeats" is moot once the parts hold all N
        cell = cells[(entry["method"], entry["states"])]
        if cell.get("repeats", 0) >= config["repeats"]:
            cell.pop("note", None)
    config.pop("first_repeat", None)  # per cell now (each result's first_repeat)
    config["wall_seconds"] = sum(c["wall_seconds"] for c in configs)
    codes = sorted({str(c.get("code")) for c in configs})
    config["code"] = codes[0] if len(codes) == 1 else codes  # a list: the parts ran different code
    config["complete"] = all(c.get("complete", True) for c in configs)
    flat = [c for p in parts for c in p.get("parts", [p["config"]])]  # a merged part lists its own parts
    return {"results": results, "config": config, "parts": flat, "replaced": replaced, "pooled": pooled}


def _skipped(result: dict) -> bool:
    return bool(result.get("skipped")) or not result.get("repeats")


def _overlap(a: _Segment, b: _Segment) -> bool:
    return a.first < b.stop and b.first < a.stop


def pool_results(segments: list[_Segment]) -> dict:
    """One cell's result from its parts' results (disjoint demonstrations that join up)."""
    held = sorted(segments, key=lambda s: s.first)
    head = held[0].result
    name = f"{head['method']} at {head['states']} states"
    for a, b in zip(held, held[1:], strict=False):
        if b.first != a.stop:
            raise ValueError(
                f"cannot pool {name}: parts {a.part} and {b.part} hold demonstrations "
                f"{a.first}-{a.stop - 1} and {b.first}-{b.stop - 1}, with a gap"
            )
    method = METHODS[head["method"]]
    runs: list[RunRecord] = []
    for s in held:
        runs.extend(runs_from_result(s.result, name))
    setup_s = sum(s.result["setup_seconds"] * (s.stop - s.first) for s in held) / len(runs)
    notes = [f"demonstrations {s.first}-{s.stop - 1}: {s.result['note']}" for s in held if s.result.get("note")]
    cell = Cell(
        method,
        head["states"],
        head["grid"],
        first_repeat=held[0].first,
        setup_seconds=setup_s,
        runs=runs,
        extra={k: head[k] for k in _CELL_EXTRAS if k in head},
        skipped="; ".join(notes) if notes else None,
    )
    return cell.as_json()
