"""Planners for the per-candidate Q-values: exact value iteration and RTDP (ICRA 2013, III-A)."""

from bnirl.gridworld.planners.rewards import SparseRewards, linear_indicator_reward, subgoal_rewards

__all__ = ["SparseRewards", "linear_indicator_reward", "subgoal_rewards"]
