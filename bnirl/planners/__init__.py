from bnirl.planners.rewards import SparseRewards, subgoal_rewards, linear_indicator_reward
