"""Learners: tabular Q-learning as an SB3 algorithm (algorithm module + policies module, as in sb3-contrib),
a Q over state-action cells learnt offline (:class:`CellQ`) and a failure model beside it (:class:`FailureModel`)."""

from sb3_slamirl.policies.cell_q import CellQ, CellReport
from sb3_slamirl.policies.discretized import DiscretizedEnv
from sb3_slamirl.policies.failure import FailureModel, NextTracked
from sb3_slamirl.policies.offline import OfflineReport
from sb3_slamirl.policies.policies import TabularPolicy
from sb3_slamirl.policies.tabular_q import TabularQ

__all__ = [
    "CellQ",
    "CellReport",
    "DiscretizedEnv",
    "FailureModel",
    "NextTracked",
    "OfflineReport",
    "TabularPolicy",
    "TabularQ",
]
