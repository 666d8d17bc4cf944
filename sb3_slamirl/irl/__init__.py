"""Max-margin inverse RL (the paper's Algorithm 1) for any SB3 learner on any env with ``info["features"]``.

- :class:`LinearRewardWrapper`: reward ``w · info["features"]``, weights settable at run time.
- :func:`feature_expectations`: μ(π) of a model by Monte Carlo (eq. 4);
  :func:`demonstration_feature_expectations`: μ_E from recorded trajectories or a dataset.
"""

from sb3_slamirl.irl.expectations import (
    FeatureExpectations,
    RandomPolicy,
    demonstration_feature_expectations,
    discounted_feature_sum,
    feature_expectations,
)
from sb3_slamirl.irl.reward import LinearRewardWrapper, check_weights

__all__ = [
    "FeatureExpectations",
    "LinearRewardWrapper",
    "RandomPolicy",
    "check_weights",
    "demonstration_feature_expectations",
    "discounted_feature_sum",
    "feature_expectations",
]
