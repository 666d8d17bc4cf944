"""IRL inside one ``model.learn(...)``: an SB3 callback that re-solves the reward weights as the policy improves.

The training env must be wrapped in :class:`~sb3_slamirl.irl.LinearRewardWrapper` (below the
``VecEnv``). Every ``update_every`` steps the callback estimates μ of the current policy on a
separate ``eval_env``, adds it to the policies' set, solves for new weights (max-margin or
projection) and pushes them into the training env with ``env_method("set_weights", w)``.

Off-policy learners (DQN) keep old transitions in their replay buffer, with rewards computed by
the old weights. The callback records each transition's features as it is collected and, with
``relabel_buffer=True`` (the default), rewrites the buffer's rewards with the new weights before
the next gradient step, so the Q-network always learns the current reward. Rows it did not see
collected (a buffer pre-filled with logged data) keep their rewards. Do not combine this with
reward normalisation, e.g. ``VecNormalize(norm_reward=True)``: the relabelled rewards are raw.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_slamirl.irl.expectations import RandomPolicy, feature_expectations
from sb3_slamirl.irl.solvers import METHODS, ExpertMatchedError, solve_weights


class IRLCallback(BaseCallback):
    """Alternate learning and weight solving during a single ``learn`` call of any SB3 algorithm.

    :param expert_mu: μ_E, shape (k,).
    :param eval_env: env (or ``VecEnv``) on which μ of the current policy is estimated; not the
        training env, so that estimation does not disturb training episodes.
    :param update_every: env steps (summed over training envs) between weight updates.
    :param n_episodes: episodes per μ estimate (the paper: 20).
    :param gamma: discount factor of μ; None uses the model's.
    :param method: ``"max_margin"`` or ``"projection"``.
    :param epsilon: ε of Algorithm 1's margin test: training stops when ``w·(μ_E − μ_latest) ≤ ε``,
        or when the found policies match μ_E.
    :param weight_tol: also stop when the squared weight change is ``≤ weight_tol`` (Algorithm 1's
        second test). Off by default: mid-training, a μ that already satisfies the current
        constraints leaves the QP's w unchanged although the policy is still learning.
    :param initial_mus: μ of policies already known; None starts from a random policy's μ, as
        Algorithm 1 does.
    :param seed: seeds ``eval_env`` and the random policy, once, at training start.
    :param relabel_buffer: rewrite an off-policy learner's replay buffer rewards with each new w.
    :param deterministic: estimate μ greedily instead of with the model's exploration.
    :param verbose: 1 prints a line per update.
    """

    def __init__(
        self,
        expert_mu: Any,
        eval_env: gym.Env | VecEnv,
        update_every: int,
        n_episodes: int = 20,
        gamma: float | None = None,
        method: str = "max_margin",
        epsilon: float = 0.05,
        weight_tol: float | None = None,
        initial_mus: Any = None,
        seed: int | None = 0,
        relabel_buffer: bool = True,
        deterministic: bool = False,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if method not in METHODS:
            raise ValueError(f"unknown IRL method {method!r}; choose from {METHODS}")
        if update_every < 1:
            raise ValueError(f"update_every must be at least 1, got {update_every}")
        self.expert_mu = np.array(expert_mu, dtype=np.float64)
        if self.expert_mu.ndim != 1 or not np.all(np.isfinite(self.expert_mu)):
            raise ValueError(f"expert_mu must be a finite vector, got {self.expert_mu}")
        self.eval_env, self.update_every, self.n_episodes = eval_env, update_every, n_episodes
        self.gamma, self.method, self.epsilon, self.weight_tol = gamma, method, epsilon, weight_tol
        self.seed, self.relabel_buffer, self.deterministic = seed, relabel_buffer, deterministic
        self.mus: list[np.ndarray] = [] if initial_mus is None else [np.asarray(m, float) for m in initial_mus]
        self.weights: np.ndarray | None = None
        self.history: list[dict[str, Any]] = []
        self.converged = False
        self.stop_reason: str | None = None
        self.feature_names: tuple[str, ...] = ()
        self._next_update = update_every
        self._features: np.ndarray | None = None
        self._seen = np.zeros(0, dtype=bool)
        self._relabel_pending = False

    def _on_training_start(self) -> None:
        if not self.training_env.has_attr("set_weights"):
            raise ValueError("IRLCallback needs the training env wrapped in LinearRewardWrapper (no set_weights found)")
        if self.gamma is None:
            self.gamma = float(self.model.gamma)
        names = self.training_env.get_attr("feature_names")[0]
        self.feature_names = tuple(names) if names is not None else tuple(str(i) for i in range(self.expert_mu.size))
        if isinstance(self.eval_env, VecEnv):
            self.eval_env.seed(self.seed)
        else:
            self.eval_env.reset(seed=self.seed)
        if not self.mus:
            random_policy = RandomPolicy(self.eval_env.observation_space, self.eval_env.action_space, seed=self.seed)
            self.mus.append(self._estimate(random_policy))
        self._next_update = self.num_timesteps + self.update_every
        self._update(mu=None)

    def _estimate(self, model: Any) -> np.ndarray:
        estimate = feature_expectations(
            self.eval_env, model, self.n_episodes, self.gamma, seed=None, deterministic=self.deterministic
        )
        return estimate.mu

    def _on_step(self) -> bool:
        if self.converged:  # already at training start: the initial policies matched the expert
            return False
        buffer = getattr(self.model, "replay_buffer", None)
        if self.relabel_buffer and isinstance(buffer, ReplayBuffer):
            # on_step runs before the transition is stored, at index buffer.pos
            if self._features is None:
                self._features = np.zeros((buffer.buffer_size, buffer.n_envs, self.expert_mu.size), dtype=np.float32)
                self._seen = np.zeros(buffer.buffer_size, dtype=bool)
            self._features[buffer.pos] = np.stack([info["features"] for info in self.locals["infos"]])
            self._seen[buffer.pos] = True
        if self.num_timesteps < self._next_update:
            return True
        self._next_update += self.update_every
        return self._update(mu=self._estimate(self.model))

    def _on_rollout_end(self) -> None:
        buffer = getattr(self.model, "replay_buffer", None)
        if self._relabel_pending and isinstance(buffer, ReplayBuffer) and self._features is not None:
            # only transitions this callback saw collected: rows put there otherwise keep their rewards
            seen = self._seen.copy()
            seen[buffer.buffer_size if buffer.full else buffer.pos :] = False
            buffer.rewards[seen] = (self._features[seen] @ self.weights).astype(buffer.rewards.dtype)
        self._relabel_pending = False

    def _update(self, mu: np.ndarray | None) -> bool:
        """Add ``mu`` (None at training start), solve, push the weights; False when converged."""
        if mu is not None:
            self.mus.append(mu)
        record: dict[str, Any] = {"timesteps": self.num_timesteps, "mu": None if mu is None else mu.tolist()}
        try:
            step = solve_weights(self.method, self.expert_mu, np.array(self.mus))
        except ExpertMatchedError:
            self.history.append({**record, "weights": None, "margin": None})
            return self._stop("expert_matched")
        change = None if self.weights is None else float(np.sum((step.w - self.weights) ** 2))
        self.weights = step.w
        self.training_env.env_method("set_weights", self.weights)
        self._relabel_pending = True
        self.history.append(
            {**record, "weights": self.weights.tolist(), "margin": float(step.margin), "weight_change": change}
        )
        self.logger.record("irl/margin", float(step.margin))
        self.logger.record("irl/updates", len(self.history))
        for name, value in zip(self.feature_names, self.weights):
            self.logger.record(f"irl/w_{name}", float(value))
        if change is not None:
            self.logger.record("irl/weight_change", change)
        self.logger.dump(self.num_timesteps)
        if self.verbose >= 1:
            print(f"IRL update {len(self.history)} at {self.num_timesteps} steps: margin {step.margin:.4f}")
        if mu is not None and step.gaps[-1] <= self.epsilon:
            return self._stop("margin")
        if change is not None and self.weight_tol is not None and change <= self.weight_tol:
            return self._stop("weights_converged")
        return True

    def _stop(self, reason: str) -> bool:
        self.converged, self.stop_reason = True, reason
        if self.verbose >= 1:
            print(f"IRL converged ({reason}) after {self.num_timesteps} steps")
        return False
