"""Bayesian nonparametric inverse reinforcement learning (Michini & How 2012, 2013).

Domain-agnostic: observations come in as a log-likelihood matrix ``loglik[N, G]``
over a finite set of candidate subgoals; nothing here knows about MAVLink or
vehicles.
"""

from bnirl.sampler import Posterior, gibbs_sample, log_joint

__all__ = ["Posterior", "gibbs_sample", "log_joint"]
