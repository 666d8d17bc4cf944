"""SB3-compatible learners: tabular Q-learning (algorithm module + policies module, as in sb3-contrib)."""

from sb3_slamirl.policies.discretized import DiscretizedEnv
from sb3_slamirl.policies.offline import OfflineReport
from sb3_slamirl.policies.policies import TabularPolicy
from sb3_slamirl.policies.tabular_q import TabularQ

__all__ = ["DiscretizedEnv", "OfflineReport", "TabularPolicy", "TabularQ"]
