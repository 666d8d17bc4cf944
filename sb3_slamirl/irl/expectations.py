"""Feature expectations μ(π) (paper, eq. 4): discounted feature sums averaged over episodes.

How an episode that ends in SLAM failure counts
------------------------------------------------
We use a **variable horizon**: an episode's sum runs from the first step after ``reset`` to the
step that ends it, the failing step included (so its ``slam_failure`` feature is 1, once), and
nothing is added afterwards. Equivalently, failure leads to an absorbing state whose features are
all zero.

Why: with this choice ``w · μ(π)`` is exactly the discounted return that an SB3 learner (or
``TabularQ``) maximises for the reward ``w · φ``, since both stop bootstrapping at ``terminated``.
The max-margin constraints then compare the same quantity the RL step optimises. The alternative,
an absorbing failure state that keeps emitting ``slam_failure = 1`` forever, would add
``γ^T / (1 - γ)`` to that one feature and make the learner's objective and μ disagree.

The bias this brings, to keep in mind when reading μ: every feature is summed only while the robot
survives, so a policy that fails early has small entries everywhere, not only a large
``slam_failure``. The per-step features ``forward`` and ``backward`` sum to ``(1 - γ^T) / (1 - γ)``
and thus encode the episode length ``T``. Episodes cut by a time limit (``truncated``) are summed
the same way, which under-counts their tail by at most ``γ^T / (1 - γ)`` per feature; keep
``max_steps`` well above ``1 / (1 - γ)``. Per-episode lengths and whether each episode ended in
failure (``terminated``) are returned alongside μ, since evaluation needs them.

An absorbing failure model
--------------------------
A learner can instead be told that failure leads to an absorbing state that keeps emitting
``φ_abs`` (``TabularQ.learn_offline(absorbing_reward=w·φ_abs)``, the expert's default on
ActiveSlam). Then μ must count that state too, or ``w · μ`` and the learner's objective disagree:
:meth:`FeatureExpectations.with_absorbing_failure` adds ``γ^T / (1 − γ) · φ_abs`` to every episode
that ended in failure after ``T`` steps (:func:`absorbing_tail`), and ``feature_expectations(...,
absorbing_features=φ_abs)`` does so directly. Whichever model is used, every μ compared in one
IRL run (the expert's, the random policy's, each learnt policy's) must be estimated with it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from stable_baselines3.common.utils import is_vectorized_observation
from stable_baselines3.common.vec_env import VecEnv

from sb3_slamirl.episodes import EpisodePool, cached_env, cached_model


class Predictor(Protocol):
    """Anything with SB3's ``predict`` (all SB3 algorithms and policies, ``TabularQ``)."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[Any, Any]: ...


class RandomPolicy:
    """Uniformly random actions behind SB3's ``predict``: Algorithm 1's initial policy π_1.

    :param observation_space: the env's observation space, to tell a batch from one observation.
    :param action_space: the env's action space; it is seeded with ``seed``.
    :param seed: seed of the action sampling.
    """

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, seed: int | None = None) -> None:
        self.observation_space, self.action_space = observation_space, action_space
        self.action_space.seed(seed)

    def set_random_seed(self, seed: int | None = None) -> None:
        """Reseed the action sampling, as SB3 algorithms do."""
        self.action_space.seed(seed)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, None]:
        """A random action, or one per observation for a batch (SB3's convention)."""
        if not is_vectorized_observation(observation, self.observation_space):
            return np.asarray(self.action_space.sample()), None
        n = len(observation) if not isinstance(observation, dict) else len(next(iter(observation.values())))
        return np.array([self.action_space.sample() for _ in range(n)]), None


@dataclass(frozen=True)
class FeatureExpectations:
    """μ and the per-episode figures it was averaged from.

    :param mu: mean discounted feature sum, shape (k,).
    :param episode_mus: discounted feature sum of each episode, shape (n, k).
    :param lengths: steps in each episode (steps to failure when ``terminated``), shape (n,).
    :param terminated: whether each episode ended by termination (SLAM failure on ActiveSlam)
        rather than by a time limit, shape (n,).
    :param absorbing_features: φ_abs of the absorbing failure state whose tail the sums include
        (:meth:`with_absorbing_failure`); None for the variable horizon (failure ends the sum).

    ``np.asarray(estimate)`` is μ, so array code can take an estimate directly.
    """

    mu: np.ndarray
    episode_mus: np.ndarray
    lengths: np.ndarray
    terminated: np.ndarray
    absorbing_features: tuple[float, ...] | None = None

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        return np.array(self.mu, dtype=dtype, copy=True if copy is None else copy)

    @classmethod
    def concatenate(cls, parts: Sequence[FeatureExpectations]) -> FeatureExpectations:
        """The estimate over all episodes of ``parts``, in their order; all under one failure model."""
        if not parts:
            raise ValueError("no feature expectations to concatenate")
        models = {p.absorbing_features for p in parts}
        if len(models) > 1:
            raise ValueError(f"cannot concatenate estimates made under different failure models: {models}")
        episode_mus = np.concatenate([p.episode_mus for p in parts])
        return cls(
            mu=episode_mus.mean(axis=0),
            episode_mus=episode_mus,
            lengths=np.concatenate([p.lengths for p in parts]),
            terminated=np.concatenate([p.terminated for p in parts]),
            absorbing_features=parts[0].absorbing_features,
        )

    def with_absorbing_failure(self, absorbing_features: Any, gamma: float) -> FeatureExpectations:
        """The same episodes counted with an absorbing failure state: each failed episode gains its tail.

        :param absorbing_features: φ_abs, shape (k,), emitted at every step after a failure.
        :param gamma: the discount factor the sums were made with (< 1).
        :return: a new estimate whose ``absorbing_features`` records φ_abs.
        :raises ValueError: the estimate already includes a tail, or φ_abs has the wrong shape.
        """
        if self.absorbing_features is not None:
            raise ValueError(f"this estimate already counts an absorbing failure state {self.absorbing_features}")
        tail = absorbing_tail(self.lengths, self.terminated, gamma, absorbing_features)
        if tail.shape != self.episode_mus.shape:
            raise ValueError(
                f"absorbing_features of length {tail.shape[1]} for feature sums of shape {self.episode_mus.shape}"
            )
        episode_mus = self.episode_mus + tail
        phi_abs = tuple(float(x) for x in np.asarray(absorbing_features, dtype=np.float64))
        return FeatureExpectations(episode_mus.mean(axis=0), episode_mus, self.lengths, self.terminated, phi_abs)

    @property
    def n_episodes(self) -> int:
        """Number of episodes averaged."""
        return len(self.lengths)

    @property
    def stderr(self) -> np.ndarray:
        """Standard error of each entry of μ over episodes (zeros for a single episode)."""
        if self.n_episodes < 2:
            return np.zeros_like(self.mu)
        return self.episode_mus.std(axis=0, ddof=1) / np.sqrt(self.n_episodes)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        return {
            "mu": self.mu.tolist(),
            "mu_stderr": self.stderr.tolist(),
            "lengths": self.lengths.tolist(),
            "terminated": self.terminated.tolist(),
            "mean_length": float(self.lengths.mean()),
            "median_length": float(np.median(self.lengths)),
            "absorbing_features": None if self.absorbing_features is None else list(self.absorbing_features),
        }


def absorbing_tail(lengths: Any, terminated: Any, gamma: float, absorbing_features: Any) -> np.ndarray:
    """What an absorbing failure state adds to each episode's discounted feature sum.

    An episode that failed after ``T`` steps (steps ``0 … T−1``, the failing one included) then
    stays in the absorbing state, emitting φ_abs at steps ``T, T+1, …``: ``γ^T / (1 − γ) · φ_abs``.
    Episodes cut by a time limit add nothing.

    :param lengths: steps of each episode, shape (n,).
    :param terminated: whether each episode ended in failure, shape (n,).
    :param gamma: discount factor in [0, 1).
    :param absorbing_features: φ_abs, shape (k,).
    :return: shape (n, k).
    """
    gamma = _check_gamma(gamma)
    if gamma >= 1.0:
        raise ValueError("an absorbing failure state needs gamma < 1 (its discounted sum is infinite otherwise)")
    phi_abs = np.asarray(absorbing_features, dtype=np.float64)
    if phi_abs.ndim != 1 or phi_abs.size == 0 or not np.all(np.isfinite(phi_abs)):
        raise ValueError(f"absorbing_features must be a finite, non-empty vector, got {absorbing_features!r}")
    lengths, terminated = np.asarray(lengths), np.asarray(terminated, dtype=bool)
    if lengths.shape != terminated.shape or lengths.ndim != 1:
        raise ValueError(f"lengths {lengths.shape} and terminated {terminated.shape} must be equal 1-D shapes")
    weight = np.where(terminated, gamma ** lengths.astype(np.float64), 0.0) / (1.0 - gamma)
    return weight[:, None] * phi_abs[None, :]


def discounted_feature_sum(features: Any, gamma: float) -> np.ndarray:
    """Σ_t γ^t φ_t over one episode (eq. 4 for a single trajectory).

    :param features: per-step features, shape (T, k) with T ≥ 1.
    :param gamma: discount factor in [0, 1].
    :return: shape (k,).
    """
    phi = np.asarray(features, dtype=np.float64)
    if phi.ndim != 2 or phi.shape[0] == 0:
        raise ValueError(f"an episode's features must have shape (T >= 1, k), got {phi.shape}")
    if not np.all(np.isfinite(phi)):
        raise ValueError("an episode's features contain NaN or inf")
    return (gamma ** np.arange(len(phi))) @ phi


def _check_gamma(gamma: float) -> float:
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    return float(gamma)


def _features(info: dict[str, Any]) -> np.ndarray:
    if "features" not in info:
        raise KeyError(f"the env put no 'features' in info (keys: {sorted(info)}); feature expectations need them")
    return np.asarray(info["features"], dtype=np.float64)


def _collect(episode_mus: list[np.ndarray], lengths: list[int], terminated: list[bool]) -> FeatureExpectations:
    mus = np.stack(episode_mus)
    return FeatureExpectations(
        mu=mus.mean(axis=0),
        episode_mus=mus,
        lengths=np.asarray(lengths, dtype=np.int64),
        terminated=np.asarray(terminated, dtype=bool),
    )


def feature_expectations(
    env: gym.Env | VecEnv,
    model: Predictor,
    n_episodes: int = 20,
    gamma: float | None = None,
    seed: int | None = None,
    deterministic: bool = False,
    absorbing_features: Any = None,
) -> FeatureExpectations:
    """Estimate μ(π) of ``model`` on ``env`` by Monte Carlo, with the failure model of the module docstring.

    The paper runs the learnt policy ε-greedy with 95 % exploitation: that is ``model.predict``
    with ``deterministic=False`` for ``TabularQ`` (its ε) and SB3's DQN (its exploration rate).

    :param env: a gymnasium env or an SB3 ``VecEnv`` whose ``step`` puts ``features`` in info.
        On a ``VecEnv`` each sub-env runs a fixed share of the episodes, as in SB3's
        ``evaluate_policy``, so short episodes are not over-represented.
    :param model: anything with SB3's ``predict``.
    :param n_episodes: episodes to average (the paper uses 20).
    :param gamma: discount factor; None uses ``model.gamma``.
    :param seed: when given, episode ``e`` of a gymnasium env is reset with ``seed + e`` (a
        ``VecEnv`` is seeded once with ``seed``), and ``model.set_random_seed(seed)`` is called
        when the model has it, so that its exploration is reproducible too.
    :param deterministic: passed to ``predict``; False keeps the model's exploration.
    :param absorbing_features: φ_abs of an absorbing failure state whose tail each failed
        episode's sum includes; None (the default) ends the sum at failure.
    :return: μ with per-episode sums, lengths and terminations.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}")
    if gamma is None:
        if not hasattr(model, "gamma"):
            raise ValueError(f"{type(model).__name__} has no gamma attribute; pass gamma explicitly")
        gamma = model.gamma
    gamma = _check_gamma(gamma)
    estimate = _monte_carlo(env, model, n_episodes, gamma, seed, deterministic)
    return estimate if absorbing_features is None else estimate.with_absorbing_failure(absorbing_features, gamma)


def _monte_carlo(
    env: gym.Env | VecEnv, model: Predictor, n_episodes: int, gamma: float, seed: int | None, deterministic: bool
) -> FeatureExpectations:
    if seed is not None and hasattr(model, "set_random_seed"):
        model.set_random_seed(seed)
    if isinstance(env, VecEnv):
        return _vec_feature_expectations(env, model, n_episodes, gamma, seed, deterministic)

    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    episode_mus, lengths, terminated = [], [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=None if seed is None else seed + episode)
        state, episode_start = None, np.ones((1,), dtype=bool)
        total, t = None, 0
        while True:
            action, state = model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
            if discrete:
                action = int(np.asarray(action).reshape(-1)[0])
            obs, _, term, trunc, info = env.step(action)
            phi = _features(info)
            total = gamma**t * phi if total is None else total + gamma**t * phi
            t += 1
            episode_start = np.zeros((1,), dtype=bool)
            if term or trunc:
                break
        if not np.all(np.isfinite(total)):
            raise ValueError(f"episode {episode} gave non-finite features")
        episode_mus.append(total)
        lengths.append(t)
        terminated.append(bool(term))
    return _collect(episode_mus, lengths, terminated)


def _vec_feature_expectations(
    env: VecEnv, model: Predictor, n_episodes: int, gamma: float, seed: int | None, deterministic: bool
) -> FeatureExpectations:
    n_envs = env.num_envs
    targets = np.array([(n_episodes + i) // n_envs for i in range(n_envs)])
    counts = np.zeros(n_envs, dtype=int)
    if seed is not None:
        env.seed(seed)
    obs = env.reset()
    sums: list[np.ndarray | None] = [None] * n_envs
    steps = np.zeros(n_envs, dtype=int)
    state, episode_start = None, np.ones(n_envs, dtype=bool)
    episode_mus, lengths, terminated = [], [], []
    while (counts < targets).any():
        actions, state = model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        obs, _, dones, infos = env.step(actions)
        for i in range(n_envs):
            if counts[i] < targets[i]:
                phi = gamma ** steps[i] * _features(infos[i])
                sums[i] = phi if sums[i] is None else sums[i] + phi
                steps[i] += 1
                if dones[i]:
                    episode_mus.append(sums[i])
                    lengths.append(int(steps[i]))
                    terminated.append(not infos[i].get("TimeLimit.truncated", False))
                    counts[i] += 1
            if dones[i]:
                sums[i], steps[i] = None, 0
        episode_start = dones
    return _collect(episode_mus, lengths, terminated)


def demonstration_feature_expectations(demonstrations: Iterable[Any], gamma: float) -> FeatureExpectations:
    """μ_E from recorded episodes, e.g. human teleoperation logs instead of the RL expert.

    Each item may be

    - an imitation-style trajectory: any object with ``obs``, ``acts``, ``infos`` and ``terminal``
      (imitation's ``Trajectory``, duck-typed), whose ``infos[t]["features"]`` is φ of step ``t``;
    - a Minari ``EpisodeData`` (what iterating the collected dataset yields): ``infos`` is a dict of
      arrays with a ``"features"`` entry, of length T or T + 1 (a leading reset entry is dropped),
      and ``terminations`` marks failure;
    - a plain (T, k) array of per-step features (counted as ending in termination).

    A dataset can be passed whole: a Minari dataset (its ``iterate_episodes()`` is used), or flat
    transitions with ``features``, ``episode`` (episode index per row) and ``terminations``
    arrays, as ``sb3_slamirl.data.TransitionDataset`` has.

    :param demonstrations: the episodes, or a dataset.
    :param gamma: discount factor; use the learner's, so that μ_E and every μ_j agree.
    :return: μ_E with per-episode sums, lengths and terminations.
    """
    gamma = _check_gamma(gamma)
    if hasattr(demonstrations, "iterate_episodes"):
        demonstrations = demonstrations.iterate_episodes()
    elif all(hasattr(demonstrations, name) for name in ("features", "episode", "terminations")):
        demonstrations = _split_flat(demonstrations)
    episode_mus, lengths, terminated = [], [], []
    for index, demo in enumerate(demonstrations):
        phi, term = _demonstration_features(demo, index)
        episode_mus.append(discounted_feature_sum(phi, gamma))
        lengths.append(len(phi))
        terminated.append(term)
    if not episode_mus:
        raise ValueError("no demonstrations given")
    widths = {m.shape for m in episode_mus}
    if len(widths) > 1:
        raise ValueError(f"demonstrations have features of different lengths: {sorted(widths)}")
    return _collect(episode_mus, lengths, terminated)


def _split_flat(dataset: Any) -> list[Any]:
    features = np.asarray(dataset.features, dtype=np.float64)
    episode = np.asarray(dataset.episode)
    terminations = np.asarray(dataset.terminations, dtype=bool)
    if not len(features) == len(episode) == len(terminations):
        raise ValueError(
            f"dataset fields disagree in length: {len(features)} features, {len(episode)} episode indices, "
            f"{len(terminations)} terminations"
        )
    # rows of one episode are contiguous; split where the episode index changes
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    ends = np.r_[starts[1:], len(episode)]
    return [
        _FlatEpisode(infos={"features": features[a:b]}, terminations=terminations[a:b]) for a, b in zip(starts, ends)
    ]


@dataclass(frozen=True)
class _FlatEpisode:
    infos: dict[str, np.ndarray]
    terminations: np.ndarray


def _demonstration_features(demo: Any, index: int) -> tuple[np.ndarray, bool]:
    if all(hasattr(demo, name) for name in ("obs", "acts", "infos", "terminal")):
        if demo.infos is None:
            raise ValueError(f"trajectory {index} has no infos; its infos[t]['features'] are needed")
        if len(demo.infos) != len(demo.acts):
            raise ValueError(f"trajectory {index} has {len(demo.infos)} infos for {len(demo.acts)} actions")
        return np.stack([_features(info) for info in demo.infos]), bool(demo.terminal)
    if hasattr(demo, "infos") and hasattr(demo, "terminations"):
        if "features" not in demo.infos:
            raise KeyError(f"episode {index} has no 'features' in its infos (keys: {sorted(demo.infos)})")
        phi = np.asarray(demo.infos["features"], dtype=np.float64)
        n_steps = len(demo.terminations)
        if len(phi) == n_steps + 1:
            phi = phi[1:]
        if len(phi) != n_steps:
            raise ValueError(f"episode {index} has {len(phi)} feature rows for {n_steps} steps")
        return phi, bool(np.asarray(demo.terminations)[-1])
    if isinstance(demo, np.ndarray | list):
        return np.asarray(demo, dtype=np.float64), True
    raise TypeError(
        f"demonstration {index} is a {type(demo).__name__}: expected a trajectory (obs, acts, infos, terminal), "
        "a Minari EpisodeData or a (T, k) feature array"
    )


def episode_expectations(
    ref: tuple[str, Any, Any],
    config: dict[str, Any],
    map_name: str,
    seed: int,
    gamma: float,
    deterministic: bool,
    env_factory: Any,
) -> FeatureExpectations:
    """μ of one episode of the referenced model on ``map_name``, reset with ``seed`` (an :class:`EpisodePool` job).

    :param ref: the model, as :meth:`sb3_slamirl.episodes.EpisodePool.shared` gives it.
    :param config: env settings passed to ``env_factory``.
    :param map_name: the map (or any env name the factory knows).
    :param seed: the episode's reset seed.
    :param gamma: discount factor.
    :param deterministic: greedy actions instead of the model's own exploration.
    :param env_factory: builds the env from ``(map_name, config)``.
    """
    env = cached_env(config, map_name, env_factory)
    return feature_expectations(env, cached_model(ref), 1, gamma, seed=seed, deterministic=deterministic)


def pool_expectations(
    pool: EpisodePool,
    model: Any,
    config: dict[str, Any],
    episodes: Sequence[tuple[str, int]],
    gamma: float,
    deterministic: bool = False,
    on_result: Any = None,
) -> list[FeatureExpectations]:
    """μ of each single episode ``(map, seed)`` of ``model``, run by ``pool`` on its env factory's envs, in order.

    :param pool: the :class:`~sb3_slamirl.episodes.EpisodePool`; its ``env_factory`` builds the envs.
    :param model: anything with SB3's ``predict``; an SB3 algorithm travels to workers as its zip.
    :param config: env settings, e.g. the collection's ``config.json``.
    :param episodes: ``(map name, reset seed)`` of each episode.
    :param gamma: discount factor of μ.
    :param deterministic: greedy actions instead of the model's own exploration.
    :param on_result: called with ``(index, FeatureExpectations)`` as each episode finishes.
    """
    if pool.env_factory is None:
        raise ValueError("pool_expectations needs an EpisodePool with an env_factory")
    with pool.shared(model) as ref:
        jobs = [(ref, config, map_name, seed, gamma, deterministic, pool.env_factory) for map_name, seed in episodes]
        return pool.map(episode_expectations, jobs, on_result)
