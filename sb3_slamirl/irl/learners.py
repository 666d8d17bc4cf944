"""The learner protocol of the IRL loop: train a fresh policy for the reward ``w · φ``.

Two learners cover the paper and its option:

- :class:`OfflineTabularLearner`: ``TabularQ.learn_offline`` over logged transitions (the paper's
  section 4.1: fast, no env in the loop);
- :class:`OfflineDQNLearner`: SB3's DQN trained offline on the same logged transitions;
- :class:`OnlineLearner`: any SB3 algorithm (DQN, ``TabularQ.learn``) trained online on the env
  wrapped in :class:`~sb3_slamirl.irl.LinearRewardWrapper`.

Anything with the same ``learn(weights, seed)`` method works with the loop.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_slamirl.irl.reward import LinearRewardWrapper, check_weights


class TrainedPolicy(Protocol):
    """What a learner returns: SB3's ``predict`` and ``save``."""

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[Any, Any]: ...

    def save(self, path: Any) -> None: ...


class Learner(Protocol):
    """Trains a new policy for the reward ``weights · φ``; must be deterministic given ``seed``."""

    def learn(self, weights: np.ndarray, seed: int) -> TrainedPolicy: ...


def collect_random_transitions(env: gym.Env, n_transitions: int, seed: int) -> dict[str, np.ndarray]:
    """Log uniform-random transitions of any env that puts ``features`` in info.

    The result has the fields ``TabularQ.learn_offline`` reads (``observations``, ``actions``,
    ``next_observations``, ``terminations``, ``features``) plus ``truncations``. It stands in for
    ``slamirl collect`` on envs other than ActiveSlam, e.g. the feature gridworld.

    :param env: the env; it is reset with ``seed``.
    :param n_transitions: number of steps to log.
    :param seed: seeds the env and the action sampling.
    :return: a dict of arrays with ``n_transitions`` rows.
    """
    if n_transitions < 1:
        raise ValueError(f"n_transitions must be at least 1, got {n_transitions}")
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    rows: dict[str, list[Any]] = {
        k: [] for k in ("observations", "actions", "next_observations", "terminations", "truncations", "features")
    }
    for _ in range(n_transitions):
        action = env.action_space.sample()
        next_obs, _, terminated, truncated, info = env.step(action)
        for key, value in zip(
            rows, (obs, action, next_obs, terminated, truncated, np.asarray(info["features"], dtype=np.float64))
        ):
            rows[key].append(value)
        obs = env.reset()[0] if terminated or truncated else next_obs
    return {key: np.asarray(values) for key, values in rows.items()}


def _field(dataset: Any, name: str) -> Any:
    value = dataset.get(name) if isinstance(dataset, Mapping) else getattr(dataset, name, None)
    if value is None:
        raise ValueError(f"dataset has no {name!r} field; offline IRL needs per-transition features")
    return value


class OfflineTabularLearner:
    """``TabularQ`` learnt offline from logged transitions for each new reward (the paper's inner loop).

    The per-transition reward ``features @ w`` is computed here and handed to ``learn_offline`` as
    ``rewards``, so any number of features works (the gridworld has 4, ActiveSlam 5).

    :param env: the env the policy will act in (gives the spaces and, on ActiveSlam, the Table 1
        discretiser).
    :param dataset: logged transitions with ``features`` (e.g. ``sb3_slamirl.data.TransitionDataset``
        or :func:`collect_random_transitions`).
    :param gamma: discount factor of the Q-learning.
    :param exploration_rate: ε of the learnt policy's ``predict`` (0.05: 95 % exploitation).
    :param learn_kwargs: further keyword arguments of ``learn_offline`` (``n_sweeps``, ``min_visits``, ...).
    """

    def __init__(
        self,
        env: gym.Env,
        dataset: Any,
        gamma: float = 0.9,
        exploration_rate: float = 0.05,
        learn_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.env, self.dataset = env, dataset
        self.gamma, self.exploration_rate = gamma, exploration_rate
        self.learn_kwargs = dict(learn_kwargs or {})
        self.features = np.asarray(_field(dataset, "features"), dtype=np.float64)
        if self.features.ndim != 2 or not np.all(np.isfinite(self.features)):
            raise ValueError(f"dataset features must be a finite (N, k) array, got shape {self.features.shape}")

    def learn(self, weights: np.ndarray, seed: int) -> TrainedPolicy:
        """Fit a fresh ``TabularQ`` to the logged transitions with reward ``features @ weights``.

        :param weights: reward weights, one per feature.
        :param seed: seed of the model (its ε-greedy exploration).
        """
        from sb3_slamirl.policies import TabularQ  # the learner is optional; import it only when used

        w = check_weights(weights)
        if w.size != self.features.shape[1]:
            raise ValueError(f"{w.size} weights for a dataset with {self.features.shape[1]} features")
        model = TabularQ("TabularPolicy", self.env, gamma=self.gamma, exploration_rate=self.exploration_rate, seed=seed)
        model.learn_offline(self.dataset, rewards=self.features @ w, **self.learn_kwargs)
        return model


class OfflineDQNLearner:
    """SB3's DQN learnt offline from logged transitions with rewards ``features @ w`` (the DQN option).

    The replay buffer is filled with every logged transition and the network takes
    ``gradient_steps`` steps on it; the env is used for its spaces only, no step is taken.

    :param env: the env the policy will act in.
    :param dataset: logged transitions with ``observations``, ``next_observations``, ``actions``,
        ``terminations``, ``truncations`` and ``features`` (e.g. ``sb3_slamirl.data.TransitionDataset``).
    :param gamma: discount factor.
    :param gradient_steps: offline gradient steps per IRL iteration.
    :param exploration_rate: ε of the learnt policy's ``predict`` (0.05: 95 % exploitation).
    :param dqn_kwargs: further keyword arguments of ``DQN`` (``learning_rate``, ``policy_kwargs``, ...).
    """

    def __init__(
        self,
        env: gym.Env,
        dataset: Any,
        gamma: float = 0.9,
        gradient_steps: int = 10_000,
        exploration_rate: float = 0.05,
        dqn_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.env, self.dataset, self.gamma = env, dataset, gamma
        self.gradient_steps, self.exploration_rate = gradient_steps, exploration_rate
        self.dqn_kwargs = dict(dqn_kwargs or {})
        self.fields = {
            name: np.asarray(_field(dataset, name))
            for name in ("observations", "next_observations", "actions", "terminations", "truncations", "features")
        }

    def learn(self, weights: np.ndarray, seed: int) -> TrainedPolicy:
        """Fill a fresh DQN's replay buffer with the transitions rewarded by ``weights``, then train it.

        :param weights: reward weights, one per feature.
        :param seed: seed of the model.
        """
        from stable_baselines3 import DQN
        from stable_baselines3.common.logger import configure
        from stable_baselines3.common.utils import polyak_update

        f = self.fields
        n = len(f["actions"])
        model = DQN(
            "MlpPolicy",
            self.env,
            gamma=self.gamma,
            buffer_size=n + 1,
            learning_starts=0,
            exploration_final_eps=self.exploration_rate,
            seed=seed,
            device="cpu",
            **self.dqn_kwargs,
        )
        rewards = f["features"].astype(np.float64) @ check_weights(weights)
        terminations, truncations = f["terminations"].astype(bool), f["truncations"].astype(bool)
        for i in range(n):
            model.replay_buffer.add(
                f["observations"][i : i + 1],
                f["next_observations"][i : i + 1],
                f["actions"][i : i + 1],
                rewards[i : i + 1],
                np.array([terminations[i] or truncations[i]]),
                [{"TimeLimit.truncated": bool(truncations[i] and not terminations[i])}],
            )
        model.set_logger(configure(folder=None, format_strings=[]))
        # DQN.train does not refresh the target network (collect_rollouts does): do it between chunks.
        interval = max(1, model.target_update_interval // 4)
        for done in range(0, self.gradient_steps, interval):
            model.train(gradient_steps=min(interval, self.gradient_steps - done), batch_size=model.batch_size)
            polyak_update(model.q_net.parameters(), model.q_net_target.parameters(), model.tau)
            polyak_update(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)
        model.exploration_rate = self.exploration_rate
        return model


class OnlineLearner:
    """Any SB3 algorithm trained online on ``LinearRewardWrapper(make_env(), w)``.

    :param make_env: builds a fresh training env.
    :param make_model: ``make_model(env, seed)`` builds the untrained algorithm, e.g.
        ``lambda env, seed: DQN("MlpPolicy", env, seed=seed)``.
    :param total_timesteps: env steps per IRL iteration.
    """

    def __init__(
        self,
        make_env: Callable[[], gym.Env],
        make_model: Callable[[gym.Env, int], BaseAlgorithm],
        total_timesteps: int,
    ) -> None:
        self.make_env, self.make_model, self.total_timesteps = make_env, make_model, total_timesteps

    def learn(self, weights: np.ndarray, seed: int) -> TrainedPolicy:
        """Train a fresh model for the reward ``weights · φ``.

        :param weights: reward weights, one per feature.
        :param seed: seed of the env and the model.
        """
        env = LinearRewardWrapper(self.make_env(), weights)
        env.reset(seed=seed)
        model = self.make_model(env, seed)
        return model.learn(total_timesteps=self.total_timesteps)
