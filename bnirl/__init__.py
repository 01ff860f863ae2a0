"""Bayesian nonparametric inverse reinforcement learning (Michini & How 2012, 2013).

Domain-agnostic: observations come in as a log-likelihood matrix ``loglik[N, G]``
over a finite set of candidate subgoals; nothing here knows about MAVLink or
vehicles. The names below are loaded on first use, so ``import bnirl.likelihood``
does not pay for numba.
"""

from __future__ import annotations

__all__ = ["Posterior", "SamplerSettings", "gibbs_sample", "log_joint", "sample_chains"]


def __getattr__(name: str):
    if name in __all__:
        from bnirl import sampler

        return getattr(sampler, name)
    raise AttributeError(f"module 'bnirl' has no attribute {name!r}")
