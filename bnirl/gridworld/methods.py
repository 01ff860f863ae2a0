"""The curves of Fig. 3: which learner with which planner (and the paper RTDP's boundary)."""

from __future__ import annotations

from dataclasses import dataclass

from bnirl.gridworld.planners.rtdp import BOUNDARIES


@dataclass(frozen=True)
class Method:
    """One curve of Fig. 3: a learner with a planner, serial or parallel."""

    name: str
    label: str
    learner: str
    """``"bnirl"`` or ``"abbeel"``."""
    planner: str
    """``"vi"``, ``"rtdp"`` (the paper's) or ``"rtdp-farfield"`` (ours)."""
    parallel: bool = False
    boundary: str = BOUNDARIES[0]
    """The paper RTDP's sample-set boundary (:mod:`bnirl.gridworld.planners.rtdp`)."""

    @property
    def uses_rtdp(self) -> bool:
        """True for the RTDP planners (they report rounds and sample-set sizes)."""
        return self.planner != "vi"


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("bnirl-vi", "BNIRL, value iteration", "bnirl", "vi"),
        Method("abbeel-vi", "Abbeel IRL, value iteration", "abbeel", "vi"),
        Method("bnirl-rtdp", "BNIRL, RTDP (paper)", "bnirl", "rtdp"),
        Method("abbeel-rtdp", "Abbeel IRL, RTDP (paper)", "abbeel", "rtdp"),
        Method("bnirl-rtdp-parallel", "BNIRL, parallel RTDP (paper)", "bnirl", "rtdp", parallel=True),
        Method(
            "bnirl-rtdp-zero-outside", "BNIRL, RTDP (paper), zero outside", "bnirl", "rtdp", boundary="zero-outside"
        ),
        Method("bnirl-rtdp-farfield", "BNIRL, far-field RTDP (ours)", "bnirl", "rtdp-farfield"),
        Method("abbeel-rtdp-farfield", "Abbeel IRL, far-field RTDP (ours)", "abbeel", "rtdp-farfield"),
    )
}
"""Every method, in the order of the tables; ``bnirl-rtdp*`` and ``abbeel-rtdp`` use the paper's
RTDP with Barto's per-trial updates and the default boundary unless their name says otherwise."""
