"""TabularQ against SB3's contracts on a small deterministic MDP whose optimal Q is known."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import sb3_slamirl
from sb3_slamirl.policies import TabularPolicy, TabularQ

GAMMA = 0.9


class Chain(gym.Env):
    """States 0..3 in a row; action 1 moves right, 0 left. Reaching 3 pays 1 and ends the episode."""

    observation_space = spaces.Discrete(4)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        self.s = min(self.s + 1, 3) if action == 1 else max(self.s - 1, 0)
        done = self.s == 3
        return self.s, float(done), done, False, {"features": np.array([float(done), 0, 0, 0, 0])}


def make_env():
    return gym.wrappers.TimeLimit(Chain(), max_episode_steps=20)


def optimal_q():
    q = np.zeros((4, 2))
    v = {3: 0.0}
    for s in (2, 1, 0):
        q[s, 1] = 1.0 if s == 2 else GAMMA * v[s + 1]
        v[s] = q[s, 1]
    for s in (0, 1, 2):
        q[s, 0] = GAMMA * v[max(s - 1, 0)]
    return q


def chain_transitions(repeats):
    """Every (state, action) of states 0..2, ``repeats[s, a]`` times."""
    obs, acts, nxt, done = [], [], [], []
    for s in range(3):
        for a in range(2):
            s2 = min(s + 1, 3) if a == 1 else max(s - 1, 0)
            for _ in range(repeats[s, a]):
                obs.append(s), acts.append(a), nxt.append(s2), done.append(s2 == 3)
    feats = np.zeros((len(obs), 5))
    feats[:, 0] = done
    return {
        "observations": np.array(obs),
        "actions": np.array(acts),
        "next_observations": np.array(nxt),
        "terminations": np.array(done),
        "features": feats,
    }


def goal_rewards(data):
    """The chain's reward: 1 on the step that reaches state 3."""
    return data["features"][:, 0]


def test_online_q_learning_reaches_optimal_q():
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, learning_rate=0.5, exploration_rate=0.5, seed=0)
    model.learn(6000)
    np.testing.assert_allclose(model.q_table, optimal_q(), atol=1e-3)
    assert isinstance(model.policy, TabularPolicy)
    assert sb3_slamirl.TabularQ is TabularQ


def test_offline_q_learning_reaches_optimal_q():
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, seed=0)
    data = chain_transitions(np.full((3, 2), 2))
    report = model.learn_offline(data, rewards=goal_rewards(data), min_visits=1)
    # Row 3 (terminal) has no transitions: the SGD fill sets it, and nothing else.
    np.testing.assert_allclose(model.q_table[:3], optimal_q()[:3], atol=1e-8)
    assert report.n_transitions == 12 and report.filled_entries == [(3, 0), (3, 1)]


def test_offline_accepts_rewards_and_objects():
    data = chain_transitions(np.ones((3, 2), dtype=int))
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, seed=0)
    obj = type("Transitions", (), {k: v for k, v in data.items() if k != "features"})
    model.learn_offline(obj, rewards=goal_rewards(data), min_visits=1, fill=False)
    np.testing.assert_allclose(model.q_table, optimal_q(), atol=1e-8)


def test_offline_absorbing_failure_bootstraps_from_the_absorbing_value():
    data = chain_transitions(np.ones((3, 2), dtype=int))
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, seed=0)
    # reaching 3 pays 1, then -1 at every step forever: 1 - γ/(1-γ) = -8, so staying left (0) is optimal
    model.learn_offline(data, rewards=goal_rewards(data), absorbing_reward=-1.0, min_visits=1, fill=False)
    expected = np.zeros((4, 2))
    expected[2, 1] = 1.0 - GAMMA / (1.0 - GAMMA)
    np.testing.assert_allclose(model.q_table, expected, atol=1e-8)


def test_sgd_fill_touches_only_rarely_visited_entries():
    repeats = np.array([[3, 3], [1, 3], [3, 0]])
    data = chain_transitions(repeats)
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, seed=0)
    model.learn_offline(data, rewards=goal_rewards(data), min_visits=2, fill=False)
    unfilled = model.q_table.copy()
    report = model.learn_offline(data, rewards=goal_rewards(data), min_visits=2)
    expected = np.vstack([repeats < 2, [[True, True]]])  # the terminal row 3 is never visited
    np.testing.assert_array_equal(report.filled, expected)
    np.testing.assert_array_equal(model.q_table[~expected], unfilled[~expected])
    assert np.all(np.isfinite(model.q_table)) and set(report.filled_entries) == {(1, 0), (2, 1), (3, 0), (3, 1)}


def test_save_load_round_trips_exactly(tmp_path):
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, exploration_rate=0.2, seed=1)
    data = chain_transitions(np.full((3, 2), 2))
    model.learn_offline(data, rewards=goal_rewards(data), min_visits=1)
    model.q_table[3] = [0.123456789012345, -1e-300]
    model.save(tmp_path / "model")
    loaded = TabularQ.load(tmp_path / "model", env=make_env())
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    assert (loaded.gamma, loaded.exploration_rate) == (GAMMA, 0.2)
    np.testing.assert_array_equal(loaded.predict(np.arange(4), deterministic=True)[0], [1, 1, 1, 0])


def test_evaluate_policy_and_predict_contract():
    model = TabularQ("TabularPolicy", make_env(), gamma=GAMMA, seed=0)
    data = chain_transitions(np.ones((3, 2), dtype=int))
    model.learn_offline(data, rewards=goal_rewards(data), min_visits=1)
    mean, std = evaluate_policy(model, Monitor(make_env()), n_eval_episodes=3)
    assert (mean, std) == (1.0, 0.0)
    action, state = model.predict(0, deterministic=True)
    assert action.shape == () and int(action) == 1 and state is None
    np.testing.assert_array_equal(model.q_values(2), model.q_table[2])
    greedy = np.mean([model.predict(0)[0] == 1 for _ in range(2000)])
    assert 0.95 < greedy < 0.995  # 95 % exploitation, plus half of the 5 % random picks


def test_callbacks_fire_and_false_stops():
    class StopAt(BaseCallback):
        def __init__(self):
            super().__init__()
            self.events = []

        def _on_training_start(self):
            self.events.append("start")

        def _on_step(self):
            return self.n_calls < 7

        def _on_training_end(self):
            self.events.append("end")

    callback = StopAt()
    model = TabularQ("TabularPolicy", make_env(), seed=0)
    model.learn(1000, callback=callback, log_interval=1)
    assert callback.n_calls == 7 and model.num_timesteps == 7 and callback.events == ["start", "end"]


def test_bad_inputs_raise_clear_errors(tmp_path):
    model = TabularQ("TabularPolicy", make_env(), seed=0)
    data = chain_transitions(np.ones((3, 2), dtype=int))
    with pytest.raises(ValueError, match=r"expected 6 rewards, one per transition, got shape \(2,\)"):
        model.learn_offline(data, rewards=[1.0, 0.0])
    with pytest.raises(ValueError, match="NaN or inf"):
        model.learn_offline(data, rewards=np.r_[np.nan, np.zeros(5)])
    with pytest.raises(ValueError, match="absorbing_reward must be finite"):
        model.learn_offline(data, rewards=goal_rewards(data), absorbing_reward=np.inf)
    with pytest.raises(ValueError, match="gamma < 1"):
        TabularQ("TabularPolicy", make_env(), gamma=1.0).learn_offline(data, goal_rewards(data), absorbing_reward=-1.0)
    with pytest.raises(ValueError, match="no 'terminations' field"):
        model.learn_offline({k: v for k, v in data.items() if k != "terminations"}, rewards=goal_rewards(data))
    with pytest.raises(ValueError, match="outside the observation space"):
        model.predict(7)
    with pytest.raises(ValueError, match="outside the observation space"):
        model.q_values(1.5)
    with pytest.raises(FileNotFoundError, match="not found"):
        TabularQ.load(tmp_path / "missing.zip")
    (tmp_path / "corrupt.zip").write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="corrupt"):
        TabularQ.load(tmp_path / "corrupt.zip")
    with pytest.raises(ValueError, match="Discrete observation space"):
        TabularQ("TabularPolicy", gym.make("CartPole-v1"))


def test_episode_statistics_reach_the_sb3_logger(tmp_path):
    from stable_baselines3.common.logger import configure

    model = TabularQ("TabularPolicy", make_env(), exploration_rate=0.3, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, log_interval=1)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"rollout/ep_rew_mean", "rollout/ep_len_mean", "time/fps", "time/episodes"} <= set(header)
