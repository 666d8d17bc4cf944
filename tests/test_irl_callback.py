import csv

import numpy as np
import pytest
import torch
from gridworlds import GAMMA, grid_setting
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure

from sb3_slamirl.envs.gridworld import FeatureGridWorld
from sb3_slamirl.irl import IRLCallback, LinearRewardWrapper, feature_expectations
from sb3_slamirl.policies import TabularQ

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


@pytest.fixture(scope="module", params=["default", "second"])
def setting(request):
    return grid_setting(request.param)


@pytest.mark.parametrize("method", ["max_margin", "projection"])
def test_callback_ends_learn_holding_its_best_policy(setting, method, tmp_path):
    train_env = LinearRewardWrapper(setting.make_env(), np.zeros(4))
    model = TabularQ("TabularPolicy", train_env, learning_rate=0.5, gamma=GAMMA, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    # mu_tol=None: no early stop on μ, so the policy keeps drifting with the weights to the end
    callback = IRLCallback(
        setting.mu_expert, setting.make_env(), update_every=5000, n_episodes=20, method=method, mu_tol=None
    )
    model.learn(60_000, callback=callback)
    assert setting.gap_closed(model) >= 0.85
    best = [i for i, record in enumerate(callback.history) if record["best"]]
    assert best == [callback.best_index]
    assert callback.best["mu_distance"] == min(r["mu_distance"] for r in callback.history if r["mu"] is not None)
    logged = [float(row["irl/mu_distance"]) for row in read_csv(tmp_path) if row.get("irl/mu_distance")]
    assert logged == pytest.approx([r["mu_distance"] for r in callback.history if r["mu"] is not None])


def test_callback_stops_when_mu_is_within_tolerance_of_the_expert():
    setting = grid_setting("default")
    train_env = LinearRewardWrapper(setting.make_env(), np.zeros(4))
    model = TabularQ("TabularPolicy", train_env, learning_rate=0.5, gamma=GAMMA, seed=0)
    callback = IRLCallback(setting.mu_expert, setting.make_env(), update_every=5000, n_episodes=20, epsilon=0.0)
    assert callback.mu_tol == 0.05  # the documented default
    model.learn(200_000, callback=callback)
    assert callback.stop_reason == "mu_distance" and model.num_timesteps < 200_000
    assert callback.history[-1]["mu_distance"] <= 0.05 * np.linalg.norm(setting.mu_expert.mu)
    assert callback.best_index == len(callback.history) - 1


def test_callback_drives_tabular_q_and_logs_weights(tmp_path):
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, learning_rate=0.5, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = IRLCallback(
        expert_mu(), FeatureGridWorld(max_steps=20), update_every=500, n_episodes=5, epsilon=1e-9, mu_tol=None
    )
    model.learn(2000, callback=callback)
    # the initial solve, one per 500 steps and the final policy, unless online Q-learning matched the expert first
    assert len(callback.history) >= 3
    assert len(callback.mus) == len(callback.history)
    assert callback.stop_reason in (None, "expert_matched")
    assert np.linalg.norm(callback.weights) == pytest.approx(1.0)
    np.testing.assert_allclose(model.get_env().get_attr("weights")[0], callback.weights)
    rows = read_csv(tmp_path)
    logged = [row for row in rows if row.get("irl/margin")]
    assert len(logged) == sum(record.get("weights") is not None for record in callback.history)
    assert float(logged[-1]["irl/w_goal"]) == pytest.approx(callback.weights[0], rel=1e-5)


@pytest.fixture
def one_torch_thread():
    # the test machine's cores are shared: torch's thread pool makes tiny networks several times slower
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def dqn() -> DQN:
    return DQN(
        "MlpPolicy",
        make_env(),
        gamma=GAMMA,
        learning_starts=50,
        buffer_size=5000,
        train_freq=4,
        policy_kwargs={"net_arch": [16]},
        seed=0,
    )


def test_callback_drives_dqn_and_relabels_its_replay_buffer(one_torch_thread):
    model = dqn()
    callback = IRLCallback(
        expert_mu(), FeatureGridWorld(max_steps=20), update_every=150, n_episodes=3, epsilon=1e-9, mu_tol=None
    )
    model.learn(400, callback=callback)
    assert len(callback.history) >= 3
    buffer = model.replay_buffer
    size = buffer.pos
    # every stored reward is w·φ for the latest weights, including transitions collected under older ones
    expected = callback._features[:size] @ callback.weights
    np.testing.assert_allclose(buffer.rewards[:size], expected, rtol=1e-5, atol=1e-6)


class FinalParameters(BaseCallback):
    """Keeps the model's parameters as training ends, before the callbacks after it run."""

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.parameters = {k: v.clone() for k, v in self.model.policy.state_dict().items()}


def test_dqn_best_policy_is_saved_and_restored(one_torch_thread, tmp_path):
    model = dqn()
    irl = IRLCallback(
        expert_mu(),
        FeatureGridWorld(max_steps=20),
        update_every=100,
        n_episodes=3,
        epsilon=1e-9,
        mu_tol=None,
        best_model_save_path=tmp_path / "best",
    )
    final = FinalParameters()
    model.learn(600, callback=CallbackList([final, irl]))
    saved = DQN.load(tmp_path / "best" / "best_model.zip", device="cpu").policy.state_dict()
    held = model.policy.state_dict()
    assert saved.keys() == held.keys()
    for key in held:
        torch.testing.assert_close(held[key], saved[key], rtol=0, atol=0)
    measured = [r for r in irl.history if r["mu"] is not None]
    assert len(measured) >= 3 and sum(r["best"] for r in irl.history) == 1
    assert measured[-1]["timesteps"] == model.num_timesteps  # the final policy was measured too
    # the restored policy is the best one, not the last: where they differ, so must the parameters
    changed = any(not torch.equal(final.parameters[k], held[k]) for k in held)
    assert changed == (irl.best_index != len(irl.history) - 1)


def test_restore_best_false_keeps_the_final_policy(one_torch_thread):
    model = dqn()
    irl = IRLCallback(
        expert_mu(), FeatureGridWorld(max_steps=20), update_every=100, n_episodes=3, mu_tol=None, restore_best=False
    )
    final = FinalParameters()
    model.learn(600, callback=CallbackList([final, irl]))
    for key, value in model.policy.state_dict().items():
        assert torch.equal(final.parameters[key], value)


def test_callback_stops_training_when_converged():
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, seed=0)
    # a large ε: the first update after the random policy already counts as converged
    callback = IRLCallback(
        expert_mu(), FeatureGridWorld(max_steps=20), update_every=100, n_episodes=3, epsilon=100.0, mu_tol=None
    )
    model.learn(5000, callback=callback)
    assert callback.converged and callback.stop_reason == "margin"
    assert len(callback.history) == 2
    assert model.num_timesteps < 5000


def test_callback_needs_the_reward_wrapper_and_good_settings():
    model = TabularQ("TabularPolicy", FeatureGridWorld(), gamma=GAMMA, seed=0)
    with pytest.raises(ValueError, match="LinearRewardWrapper"):
        model.learn(10, callback=IRLCallback(expert_mu(), FeatureGridWorld(), update_every=5))
    with pytest.raises(ValueError, match="select_by='nope'"):
        IRLCallback(expert_mu(), FeatureGridWorld(), update_every=5, select_by="nope")
    with pytest.raises(ValueError, match="mu_tol"):
        IRLCallback(expert_mu(), FeatureGridWorld(), update_every=5, mu_tol=-1.0)


def test_expert_mu_from_the_plan_matches_feature_expectations():
    class Plan:
        def __init__(self):
            self.t = 0

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            self.t = 0 if episode_start[0] else self.t + 1
            return np.array(EXPERT_PLAN[self.t]), None

    estimate = feature_expectations(FeatureGridWorld(), Plan(), 2, GAMMA)
    np.testing.assert_allclose(estimate.mu, expert_mu())
    np.testing.assert_allclose(np.asarray(estimate), expert_mu())  # __array__ is μ
