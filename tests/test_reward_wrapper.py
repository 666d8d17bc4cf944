import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_slamirl.envs.gridworld import FeatureGridWorld
from sb3_slamirl.irl import LinearRewardWrapper, check_weights, linear_reward


class _NoNames(gym.Wrapper):
    """The gridworld seen through an unwrapped env that declares no feature names."""

    def __init__(self, width: int) -> None:
        super().__init__(FeatureGridWorld())
        self.width = width

    @property
    def unwrapped(self) -> gym.Env:
        return self

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["features"] = info["features"][: self.width]
        return obs, reward, terminated, truncated, info


def test_reward_is_weights_dot_features_and_env_reward_is_kept():
    weights = np.array([2.0, -3.0, 0.5, -0.25])
    env = LinearRewardWrapper(FeatureGridWorld(), weights)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(2)  # left from the start: a bump
    assert reward == pytest.approx(info["features"] @ weights)
    assert reward == pytest.approx(0.5 - 0.25)
    assert info["env_reward"] == pytest.approx(info["features"] @ FeatureGridWorld.TRUE_WEIGHTS)


def test_set_weights_at_run_time_also_through_vec_env():
    vec = DummyVecEnv([lambda: LinearRewardWrapper(FeatureGridWorld(), np.zeros(4))] * 2)
    vec.reset()
    vec.env_method("set_weights", [0.0, 0.0, 0.0, 1.0])
    _, rewards, _, _ = vec.step(np.array([1, 3]))
    np.testing.assert_allclose(rewards, [1.0, 1.0])
    np.testing.assert_allclose(vec.get_attr("weights")[1], [0.0, 0.0, 0.0, 1.0])


@pytest.mark.parametrize(
    ("weights", "message"),
    [([1.0, 2.0], "2 reward weights for 4 features"), ([1.0, np.nan, 0.0, 0.0], "finite"), ([[1.0]], "1-D")],
)
def test_bad_weights_are_rejected_against_feature_names(weights, message):
    with pytest.raises(ValueError, match=message):
        LinearRewardWrapper(FeatureGridWorld(), weights)
    env = LinearRewardWrapper(FeatureGridWorld(), np.zeros(4))
    with pytest.raises(ValueError, match=message):
        env.set_weights(weights)


def test_without_feature_names_the_first_step_checks_the_length():
    env = LinearRewardWrapper(_NoNames(width=3), np.zeros(4))
    assert env.feature_names is None
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\) but there are 4 reward weights"):
        env.step(0)


def test_missing_features_is_a_clear_error():
    env = LinearRewardWrapper(gym.make("CartPole-v1"), [1.0])
    env.reset(seed=0)
    with pytest.raises(KeyError, match="no 'features' in info"):
        env.step(0)


def test_linear_reward_is_the_one_reward_path():
    phi = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 1.0, 1.0]])
    w = FeatureGridWorld.TRUE_WEIGHTS
    np.testing.assert_allclose(linear_reward(phi, w), [0.95, -1.25])
    assert float(linear_reward(phi[0], w)) == pytest.approx(0.95)
    with pytest.raises(ValueError, match="3 reward weights for 4 features"):
        linear_reward(phi, w[:3])
    with pytest.raises(ValueError, match="NaN or inf"):
        linear_reward(np.full(4, np.nan), w)
    with pytest.raises(ValueError, match="2 reward weights for 4 features"):
        check_weights([1.0, 2.0], n_features=4)
