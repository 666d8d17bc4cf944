import csv

import numpy as np
import pytest
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.logger import configure

from sb3_slamirl.envs.gridworld import FeatureGridWorld
from sb3_slamirl.irl import IRLCallback, LinearRewardWrapper, feature_expectations
from sb3_slamirl.policies import TabularQ

GAMMA = 0.9
# an expert that walks the safe shortest path: down to the gap in the trap row, then right
EXPERT_PLAN = (1, 1, 1, 1, 3, 3, 3, 3)


def expert_mu() -> np.ndarray:
    gammas = GAMMA ** np.arange(len(EXPERT_PLAN))
    return np.array([gammas[-1], 0.0, 0.0, gammas.sum()])


def make_env() -> LinearRewardWrapper:
    return LinearRewardWrapper(FeatureGridWorld(max_steps=20), np.zeros(4))


def read_csv(folder) -> list[dict[str, str]]:
    with open(folder / "progress.csv") as f:
        return list(csv.DictReader(f))


def test_callback_drives_tabular_q_and_logs_weights(tmp_path):
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, learning_rate=0.5, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = IRLCallback(expert_mu(), FeatureGridWorld(max_steps=20), update_every=500, n_episodes=5, epsilon=1e-9)
    model.learn(2000, callback=callback)
    # the initial solve and one per 500 steps, unless online Q-learning matched the expert first
    assert len(callback.history) >= 3
    assert len(callback.mus) == len(callback.history)
    assert callback.stop_reason in (None, "expert_matched")
    assert np.linalg.norm(callback.weights) == pytest.approx(1.0)
    np.testing.assert_allclose(model.get_env().get_attr("weights")[0], callback.weights)
    rows = read_csv(tmp_path)
    logged = [row for row in rows if row.get("irl/margin")]
    assert len(logged) == sum(record["weights"] is not None for record in callback.history)
    assert float(logged[-1]["irl/w_goal"]) == pytest.approx(callback.weights[0], rel=1e-5)


@pytest.fixture
def one_torch_thread():
    # the test machine's cores are shared: torch's thread pool makes tiny networks several times slower
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_callback_drives_dqn_and_relabels_its_replay_buffer(one_torch_thread):
    model = DQN(
        "MlpPolicy",
        make_env(),
        gamma=GAMMA,
        learning_starts=50,
        buffer_size=5000,
        train_freq=4,
        policy_kwargs={"net_arch": [16]},
        seed=0,
    )
    callback = IRLCallback(expert_mu(), FeatureGridWorld(max_steps=20), update_every=150, n_episodes=3, epsilon=1e-9)
    model.learn(400, callback=callback)
    assert len(callback.history) >= 3
    buffer = model.replay_buffer
    size = buffer.pos
    # every stored reward is w·φ for the latest weights, including transitions collected under older ones
    expected = callback._features[:size] @ callback.weights
    np.testing.assert_allclose(buffer.rewards[:size], expected, rtol=1e-5, atol=1e-6)


def test_callback_stops_training_when_converged():
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, seed=0)
    # a large ε: the first update after the random policy already counts as converged
    callback = IRLCallback(expert_mu(), FeatureGridWorld(max_steps=20), update_every=100, n_episodes=3, epsilon=100.0)
    model.learn(5000, callback=callback)
    assert callback.converged and callback.stop_reason == "margin"
    assert len(callback.history) == 2
    assert model.num_timesteps < 5000


def test_callback_needs_the_reward_wrapper():
    model = TabularQ("TabularPolicy", FeatureGridWorld(), gamma=GAMMA, seed=0)
    with pytest.raises(ValueError, match="LinearRewardWrapper"):
        model.learn(10, callback=IRLCallback(expert_mu(), FeatureGridWorld(), update_every=5))


def test_expert_mu_from_the_plan_matches_feature_expectations():
    class Plan:
        def __init__(self):
            self.t = 0

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            self.t = 0 if episode_start[0] else self.t + 1
            return np.array(EXPERT_PLAN[self.t]), None

    np.testing.assert_allclose(feature_expectations(FeatureGridWorld(), Plan(), 2, GAMMA).mu, expert_mu())
