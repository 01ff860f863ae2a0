"""Closed-loop controllers a_CL(s, g) for BNIRL action comparison (ICRA 2013 eq. 9-10): what they have in common.

A controller is a CasADi function of a pose ``s``, the demonstrated action ``a`` at it, a candidate subgoal ``g``
(all in one frame's columns) and a parameter vector ``p``, returning the normalised squared error between ``a``
and the action ``a_CL`` the controller would take from ``s`` toward ``g``; the error is built into the same
function so the batch evaluation over all N x G pairs returns ``(N, G)`` numbers and nothing larger
(:class:`~groundstation.learning.casadi_batch.PairEvaluator`, compiled C or the CasADi VM).

The :class:`Controller` protocol is what the learner needs of one; the implementations are the planar
proportional law (eq. 10) and planar LQR (:mod:`~groundstation.learning.controller_planar`) and the same two
in 3-D (:mod:`~groundstation.learning.controller3d`). Their parameter vectors are laid out by name
(:class:`ParameterVector`), so the CasADi expressions read ``p["speed"]``, not ``p[2]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

if TYPE_CHECKING:
    import casadi as ca

    from groundstation.frames import Frame

CONTROLLERS = ("proportional", "lqr")
"""Controller names, the same in both frames (``--controller``)."""


class ParameterVector:
    """Names of the entries of a CasADi parameter vector, in order: symbols by name, values by name."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.index = {name: k for k, name in enumerate(names)}

    def __len__(self) -> int:
        return len(self.names)

    def symbols(self) -> tuple[ca.SX, dict[str, ca.SX]]:
        """A fresh symbolic vector ``p`` and its entries by name."""
        import casadi as ca

        p = ca.SX.sym("p", len(self.names))
        return p, {name: p[k] for k, name in enumerate(self.names)}

    def values(self, named: Mapping[str, float]) -> np.ndarray:
        """The numeric vector of ``named`` values (every name exactly once)."""
        if set(named) != set(self.names):
            raise ValueError(f"parameters {sorted(set(named) ^ set(self.names))} missing or unknown")
        return np.array([float(named[name]) for name in self.names])


class Controller(Protocol):
    """What the learner needs of a closed-loop controller (frozen, hashable, picklable)."""

    name: ClassVar[str]
    """``proportional`` or ``lqr``."""
    frame: ClassVar[Frame]
    default_alpha: ClassVar[float]
    """The likelihood's confidence tuned for this controller (used when none is given)."""
    default_outlier_nats: ClassVar[float]
    """The likelihood's outlier floor tuned for this controller (:func:`bnirl.likelihood.with_outliers`; 0:
    none)."""

    if TYPE_CHECKING:  # frozen dataclasses: hashable (the lru_cache on _evaluator), fields() and replace() apply
        __dataclass_fields__: ClassVar[dict[str, Any]]

        def __hash__(self) -> int: ...

    def action_scales(self, vel: np.ndarray) -> Any:
        """The demonstration's speed scales (normalisation and saturation) from its actions ``(N, D)``."""
        ...

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """CasADi ``(action(s, v, g, p) -> a_CL, pair(s, a, g, p) -> d2)``."""
        ...

    def parameters(self, scales: Any) -> np.ndarray:
        """The numeric parameter vector ``p`` for these scales."""
        ...


@lru_cache(maxsize=8)
def _evaluator(controller: Controller, backend: str):
    from groundstation.learning.casadi_batch import PairEvaluator

    return PairEvaluator(controller.functions()[1], backend=backend)


def action_sq_distances(
    controller: Controller,
    poses: np.ndarray,
    actions: np.ndarray,
    candidates: np.ndarray,
    scales: Any,
    backend: str = "auto",
    chunk_rows: int = 4096,
) -> np.ndarray:
    """``d2[i, k]`` = normalised ``||a_i - a_CL(s_i, g_k)||^2`` for all pairs, shape ``(N, G)``."""
    evaluator = _evaluator(controller, backend)
    p = controller.parameters(scales)
    n = poses.shape[0]
    out = np.empty((n, candidates.shape[0]))
    for start in range(0, n, chunk_rows):
        stop = min(n, start + chunk_rows)
        out[start:stop] = evaluator(poses[start:stop], actions[start:stop], candidates, p)
    return out


def controller_action(
    controller: Controller, pose: np.ndarray, vel: np.ndarray, goal: np.ndarray, scales: Any
) -> np.ndarray:
    """``a_CL(s, g)`` from pose ``s`` moving at ``vel``, as a numpy array (tests, plots)."""
    action = controller.functions()[0]
    return np.asarray(action(pose, vel, goal, controller.parameters(scales))).ravel()


def controller_for(frame: Frame, name: str = "proportional") -> Controller:
    """The default-tuned controller called ``name`` for ``frame``."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    if frame.name == "planar":
        from groundstation.learning import controller_planar as cp

        return cp.PlanarProportional() if name == "proportional" else cp.PlanarLqr()
    from groundstation.learning import controller3d as c3

    return c3.Proportional3D() if name == "proportional" else c3.Lqr3D()
