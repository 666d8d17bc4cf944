"""The learner protocol of the IRL loop: train a fresh policy for the reward ``w · φ``.

Three learners cover the paper and its options:

- :class:`OfflineTabularLearner`: ``TabularQ.learn_offline`` over logged transitions (the paper's
  section 4.1: fast, no env in the loop);
- :class:`OfflineDQNLearner`: SB3's DQN trained offline on the same logged transitions;
- :class:`OnlineLearner`: any SB3 algorithm (DQN, ``TabularQ.learn``) trained online on the env
  wrapped in :class:`~sb3_slamirl.irl.LinearRewardWrapper`.

Anything with the same ``learn(weights, seed)`` method works with the loop. Every learner here
computes its rewards with :func:`~sb3_slamirl.irl.reward.linear_reward` and declares its failure
model in ``absorbing_features`` (None: failure ends the return), which the loop checks against
its own (:attr:`~sb3_slamirl.irl.IRLConfig.absorbing_features`), so that the policies learn the
objective their μ measures.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_slamirl.irl.reward import LinearRewardWrapper, linear_reward


class TrainedPolicy(Protocol):
    """What a learner returns: SB3's ``predict`` and ``save``."""

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[Any, Any]: ...

    def save(self, path: Any) -> None: ...


class Learner(Protocol):
    """Trains a new policy for the reward ``weights · φ``; must be deterministic given ``seed``."""

    def learn(self, weights: np.ndarray, seed: int) -> TrainedPolicy: ...


def _absorbing(absorbing_features: Any) -> tuple[float, ...] | None:
    """φ_abs as a tuple of floats (None stays None), checked to be a finite vector."""
    if absorbing_features is None:
        return None
    phi = np.asarray(absorbing_features, dtype=np.float64)
    if phi.ndim != 1 or phi.size == 0 or not np.all(np.isfinite(phi)):
        raise ValueError(f"absorbing_features must be a finite, non-empty vector, got {absorbing_features!r}")
    return tuple(float(x) for x in phi)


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

    The per-transition reward ``w · φ`` is computed here (:func:`linear_reward`) and handed to
    ``learn_offline`` with the failure model, so any number of features works (the gridworld has
    4, ActiveSlam 5).

    :param env: the env the policy will act in (gives the spaces and, on ActiveSlam, the Table 1
        discretiser).
    :param dataset: logged transitions with ``features`` (e.g. ``sb3_slamirl.data.TransitionDataset``
        or :func:`collect_random_transitions`).
    :param gamma: discount factor of the Q-learning.
    :param exploration_rate: ε of the learnt policy's ``predict`` (0.05: 95 % exploitation).
    :param learn_kwargs: further keyword arguments of ``learn_offline`` (``n_sweeps``, ``min_visits``, ...).
    :param absorbing_features: φ_abs of an absorbing failure state: a terminated transition leads
        to a state paying ``w · φ_abs`` at every step. None: failure ends the return.
    :param discretizer: the table's states and actions; None uses the env's (Table 1 on ActiveSlam).
    """

    def __init__(
        self,
        env: gym.Env,
        dataset: Any,
        gamma: float = 0.9,
        exploration_rate: float = 0.05,
        learn_kwargs: dict[str, Any] | None = None,
        absorbing_features: Any = None,
        discretizer: Any = None,
    ) -> None:
        self.env, self.dataset, self.discretizer = env, dataset, discretizer
        self.gamma, self.exploration_rate = gamma, exploration_rate
        self.learn_kwargs = dict(learn_kwargs or {})
        for reserved in ("rewards", "absorbing_reward"):
            if reserved in self.learn_kwargs:
                raise ValueError(f"learn_kwargs may not set {reserved!r}: the learner derives it from the weights")
        self.absorbing_features = _absorbing(absorbing_features)
        self.features = np.asarray(_field(dataset, "features"), dtype=np.float64)
        if self.features.ndim != 2 or not np.all(np.isfinite(self.features)):
            raise ValueError(f"dataset features must be a finite (N, k) array, got shape {self.features.shape}")

    def learn(self, weights: np.ndarray, seed: int) -> TrainedPolicy:
        """Fit a fresh ``TabularQ`` to the logged transitions with reward ``features @ weights``.

        :param weights: reward weights, one per feature.
        :param seed: seed of the model (its ε-greedy exploration).
        """
        from sb3_slamirl.policies import TabularQ  # the learner is optional; import it only when used

        rewards = linear_reward(self.features, weights)
        absorbing = None if self.absorbing_features is None else float(linear_reward(self.absorbing_features, weights))
        model = TabularQ(
            "TabularPolicy",
            self.env,
            gamma=self.gamma,
            exploration_rate=self.exploration_rate,
            seed=seed,
            discretizer=self.discretizer,
        )
        model.learn_offline(self.dataset, rewards=rewards, absorbing_reward=absorbing, **self.learn_kwargs)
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
    :param absorbing_features: φ_abs of an absorbing failure state. A failing transition then
        stores ``w · φ + γ/(1 − γ) · w · φ_abs`` and stays done: its TD target is exactly the
        absorbing state's ``r + γ · w · φ_abs / (1 − γ)``. None: failure ends the return.
    """

    def __init__(
        self,
        env: gym.Env,
        dataset: Any,
        gamma: float = 0.9,
        gradient_steps: int = 10_000,
        exploration_rate: float = 0.05,
        dqn_kwargs: dict[str, Any] | None = None,
        absorbing_features: Any = None,
    ) -> None:
        if absorbing_features is not None and not 0.0 <= gamma < 1.0:
            raise ValueError(f"an absorbing failure state needs gamma in [0, 1), got {gamma}")
        self.absorbing_features = _absorbing(absorbing_features)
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
        f = self.fields
        rewards = linear_reward(f["features"], weights)
        if self.absorbing_features is not None:
            tail = self.gamma / (1.0 - self.gamma) * float(linear_reward(self.absorbing_features, weights))
            rewards = rewards + np.where(f["terminations"].astype(bool), tail, 0.0)
        return offline_dqn(
            self.env, f, rewards, self.gamma, self.gradient_steps, self.exploration_rate, seed, self.dqn_kwargs
        )


def offline_dqn(
    env: gym.Env,
    fields: Mapping[str, np.ndarray],
    rewards: np.ndarray,
    gamma: float,
    gradient_steps: int,
    exploration_rate: float,
    seed: int,
    dqn_kwargs: dict[str, Any] | None = None,
    spare_buffer: int = 0,
) -> Any:
    """SB3's DQN with every logged transition in its replay buffer, trained ``gradient_steps`` steps on them.

    :param env: the env the policy will act in (its spaces; no step is taken).
    :param fields: ``observations``, ``next_observations``, ``actions``, ``terminations`` and
        ``truncations`` arrays of the transitions.
    :param rewards: the reward of each transition.
    :param gamma: discount factor.
    :param gradient_steps: offline gradient steps.
    :param exploration_rate: ε of the returned model (its ``predict`` and any later ``learn``).
    :param seed: seed of the model.
    :param dqn_kwargs: further keyword arguments of ``DQN``.
    :param spare_buffer: replay-buffer room beyond the logged transitions, for online steps afterwards.
    """
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.utils import polyak_update

    n = len(fields["actions"])
    model = DQN(
        "MlpPolicy",
        env,
        gamma=gamma,
        buffer_size=n + spare_buffer + 1,
        learning_starts=0,
        exploration_final_eps=exploration_rate,
        seed=seed,
        device="cpu",
        **(dqn_kwargs or {}),
    )
    terminations = np.asarray(fields["terminations"]).astype(bool)
    truncations = np.asarray(fields["truncations"]).astype(bool)
    for i in range(n):
        model.replay_buffer.add(
            fields["observations"][i : i + 1],
            fields["next_observations"][i : i + 1],
            fields["actions"][i : i + 1],
            rewards[i : i + 1],
            np.array([terminations[i] or truncations[i]]),
            [{"TimeLimit.truncated": bool(truncations[i] and not terminations[i])}],
        )
    model.set_logger(Logger(folder=None, output_formats=[]))  # configure() would make a temp folder per call
    # DQN.train does not refresh the target network (collect_rollouts does): do it between chunks.
    interval = max(1, model.target_update_interval // 4)
    for done in range(0, gradient_steps, interval):
        model.train(gradient_steps=min(interval, gradient_steps - done), batch_size=model.batch_size)
        polyak_update(model.q_net.parameters(), model.q_net_target.parameters(), model.tau)
        polyak_update(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)
    model.exploration_rate = exploration_rate
    return model


class OnlineLearner:
    """Any SB3 algorithm trained online on ``LinearRewardWrapper(make_env(), w)``.

    :param make_env: builds a fresh training env.
    :param make_model: ``make_model(env, seed)`` builds the untrained algorithm, e.g.
        ``lambda env, seed: DQN("MlpPolicy", env, seed=seed)``.
    :param total_timesteps: env steps per IRL iteration.

    The model trains on the env's own episode ends, so failure ends the return
    (``absorbing_features`` is None): use it with a loop whose failure model is terminal.
    """

    absorbing_features: tuple[float, ...] | None = None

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
