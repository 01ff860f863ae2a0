"""What each method learned, compared across results: with BNIRL-VI's subgoals, and parallel with serial.

Works on result objects (:meth:`bnirl.gridworld.cells.Cell.as_json`, possibly
from several files put together by :mod:`bnirl.gridworld.merge`), pairing runs
by demonstration index (``first_repeat`` + position), since demonstrations are
seeded by size and index:

* ``vi_agreement``: per run, the fraction of observations whose learned subgoal
  equals BNIRL-VI's on the same demonstration (``bnirl-vi`` is the reference:
  exact Q-values, so its subgoals are what BNIRL learns without planner error);
  mean, CI and ``vi_agreement_compared`` (runs paired).
* ``loss_minus_vi``: per paired run, this method's paper loss (``policy_loss``)
  minus BNIRL-VI's on the same demonstration; mean, CI, the largest, and
  ``loss_minus_vi_compared`` (the issue's "within 0.01 of BNIRL-VI" on paired runs).
* ``identical_to_serial`` of a parallel method: every paired run learned
  exactly the serial ``bnirl-rtdp``'s subgoals (by digest); ``identical_compared``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bnirl.gridworld.cells import ci_list, rle_decode
from bnirl.gridworld.methods import METHODS
from bnirl.gridworld.stats import summarize

REFERENCE = "bnirl-vi"
SERIAL = "bnirl-rtdp"


def by_demonstration(result: dict, column: str) -> dict[int, Any]:
    """A ``per_run`` column keyed by demonstration index (empty where the result has none)."""
    first = int(result.get("first_repeat", 0))
    values = result.get("per_run", {}).get(column, [])
    return {first + i: v for i, v in enumerate(values) if v is not None}


def annotate(results: list[dict]) -> None:
    """Add ``vi_agreement`` and ``identical_to_serial`` (module docstring) to ``results`` in place."""
    cells = {(r["method"], r["states"]): r for r in results if not r.get("skipped")}
    for (name, states), r in cells.items():
        ref = cells.get((REFERENCE, states))
        if ref is not None and name != REFERENCE:
            _vi_agreement(r, ref)
        serial = cells.get((SERIAL, states))
        if METHODS[name].parallel and serial is not None:
            a, b = (by_demonstration(c, "subgoals_sha1") for c in (serial, r))
            both = [k for k in a if k in b]
            if both:
                r["identical_to_serial"] = all(a[k] == b[k] for k in both)
                r["identical_compared"] = len(both)


def _vi_agreement(result: dict, ref: dict) -> None:
    _loss_minus_vi(result, ref)
    mine, theirs = (by_demonstration(c, "subgoals_rle") for c in (result, ref))
    both = sorted(k for k in mine if k in theirs)
    if not both:
        return
    frac = [float(np.mean(rle_decode(mine[k]) == rle_decode(theirs[k]))) for k in both]
    s = summarize(frac, lower=0.0, upper=1.0)
    result.update(
        {
            "vi_agreement": s.mean,
            "vi_agreement_ci95": ci_list(s.ci95),
            "vi_agreement_min": s.min,
            "vi_agreement_compared": len(both),
        }
    )


def _loss_minus_vi(result: dict, ref: dict) -> None:
    mine, theirs = (by_demonstration(c, "policy_loss") for c in (result, ref))
    both = sorted(k for k in mine if k in theirs)
    if not both:
        return
    diff = [float(mine[k]) - float(theirs[k]) for k in both]
    s = summarize(diff)
    result.update(
        {
            "loss_minus_vi": s.mean,
            "loss_minus_vi_ci95": ci_list(s.ci95),
            "loss_minus_vi_max": s.max,
            "loss_minus_vi_compared": len(both),
        }
    )
