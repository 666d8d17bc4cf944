"""The two feature gridworlds the IRL tests run on, their experts, and the gap-closed measure.

``default`` is the project's :class:`FeatureGridWorld` with its ``TRUE_WEIGHTS``; ``second`` is a
6 × 6 grid with two trap rows (a zig-zag safe path) and another true reward, where bumping costs
ten times the step cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sb3_slamirl.envs.gridworld import FeatureGridWorld
from sb3_slamirl.irl import (
    FeatureExpectations,
    OfflineTabularLearner,
    RandomPolicy,
    collect_random_transitions,
    feature_expectations,
)

GAMMA = 0.9
WORLDS: dict[str, dict[str, Any]] = {
    "default": {},
    "second": {
        "size": 6,
        "traps": [(2, c) for c in range(1, 5)] + [(4, c) for c in range(1, 5)],
        "true_weights": [0.5, -1.0, -0.5, -0.02],
    },
}
RETURN_EPISODES, RETURN_SEED = 100, 123
"""Episodes and first seed of every true-return estimate: the same for every policy compared."""


@dataclass
class GridSetting:
    """A gridworld, logged random transitions, an expert learnt for its true reward, and μ_E."""

    name: str
    learner: OfflineTabularLearner
    expert: Any
    mu_expert: FeatureExpectations
    random_return: float
    expert_return: float

    def make_env(self, **overrides: Any) -> FeatureGridWorld:
        return FeatureGridWorld(**{**WORLDS[self.name], **overrides})

    def true_return(self, model: Any) -> float:
        """Discounted true return ``w* · μ`` over fixed seeds (the env's reward is ``w* · φ``)."""
        env = self.make_env()
        return float(env.true_weights @ feature_expectations(env, model, RETURN_EPISODES, GAMMA, seed=RETURN_SEED).mu)

    def gap_closed(self, model: Any) -> float:
        """Share of the random-to-expert gap in true return that ``model`` closes."""
        return (self.true_return(model) - self.random_return) / (self.expert_return - self.random_return)


def grid_setting(name: str) -> GridSetting:
    """Build :class:`GridSetting` ``name`` (one of :data:`WORLDS`)."""
    env = FeatureGridWorld(**WORLDS[name])
    learner = OfflineTabularLearner(env, collect_random_transitions(FeatureGridWorld(**WORLDS[name]), 3000, 0), GAMMA)
    expert = learner.learn(env.true_weights, seed=0)
    mu_expert = feature_expectations(FeatureGridWorld(**WORLDS[name]), expert, n_episodes=20, gamma=GAMMA, seed=5)
    setting = GridSetting(name, learner, expert, mu_expert, 0.0, 0.0)
    setting.random_return = setting.true_return(RandomPolicy(env.observation_space, env.action_space, seed=0))
    setting.expert_return = setting.true_return(expert)
    assert setting.expert_return > setting.random_return + 0.1, "the expert must beat the random policy clearly"
    return setting
