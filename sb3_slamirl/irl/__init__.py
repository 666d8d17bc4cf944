"""Max-margin inverse RL (the paper's Algorithm 1) for any SB3 learner on any env with ``info["features"]``.

- :func:`linear_reward` and :func:`check_weights`: the one reward path ``R = w · φ``;
  :class:`LinearRewardWrapper`: that reward on an env, weights settable at run time.
- :func:`feature_expectations`: μ(π) of a model by Monte Carlo (eq. 4); :func:`pool_expectations`:
  the same, one seeded episode per job, over an :class:`~sb3_slamirl.episodes.EpisodePool`;
  :func:`demonstration_feature_expectations`: μ_E from recorded trajectories or a dataset.
- :func:`max_margin_step` (the paper's QP, cvxpy) and :func:`projection_step` (Abbeel and Ng): new weights.
- :class:`MaxMarginIRL`: the loop of Algorithm 1 over a :class:`Learner` (:class:`OfflineTabularLearner`,
  :class:`OnlineLearner`), with checkpoints and resume.
- :class:`IRLCallback`: the same alternation inside one ``model.learn`` of any SB3 algorithm.
"""

from sb3_slamirl.irl.callback import IRLCallback
from sb3_slamirl.irl.expectations import (
    FeatureExpectations,
    RandomPolicy,
    absorbing_tail,
    demonstration_feature_expectations,
    discounted_feature_sum,
    episode_expectations,
    feature_expectations,
    pool_expectations,
)
from sb3_slamirl.irl.learners import (
    Learner,
    OfflineDQNLearner,
    OfflineTabularLearner,
    OnlineLearner,
    collect_random_transitions,
)
from sb3_slamirl.irl.loop import SELECTION_CRITERIA, IRLConfig, IRLResult, IterationRecord, MaxMarginIRL
from sb3_slamirl.irl.reward import LinearRewardWrapper, check_weights, linear_reward
from sb3_slamirl.irl.solvers import (
    METHODS,
    ExpertMatchedError,
    MarginStep,
    ProjectionStep,
    max_margin_step,
    projection_step,
    solve_weights,
)

__all__ = [
    "METHODS",
    "SELECTION_CRITERIA",
    "ExpertMatchedError",
    "FeatureExpectations",
    "IRLCallback",
    "IRLConfig",
    "IRLResult",
    "IterationRecord",
    "Learner",
    "LinearRewardWrapper",
    "MarginStep",
    "MaxMarginIRL",
    "OfflineDQNLearner",
    "OfflineTabularLearner",
    "OnlineLearner",
    "ProjectionStep",
    "RandomPolicy",
    "absorbing_tail",
    "check_weights",
    "collect_random_transitions",
    "demonstration_feature_expectations",
    "discounted_feature_sum",
    "episode_expectations",
    "feature_expectations",
    "linear_reward",
    "max_margin_step",
    "pool_expectations",
    "projection_step",
    "solve_weights",
]
