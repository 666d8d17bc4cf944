"""IRL inside one ``model.learn(...)``: an SB3 callback that re-solves the reward weights as the policy improves.

The training env must be wrapped in :class:`~sb3_slamirl.irl.LinearRewardWrapper` (below the
``VecEnv``). Every ``update_every`` steps the callback estimates μ of the current policy on a
separate ``eval_env``, adds it to the policies' set, solves for new weights (max-margin or
projection) and pushes them into the training env with ``env_method("set_weights", w)``.

The policy a learner holds keeps changing after each new ``w``, and the last one is not in general
the best one found. Like SB3's ``EvalCallback``, the callback therefore keeps the best policy
measured (by default the one whose μ is nearest μ_E; ``select_by``), saves it to
``best_model_save_path`` when given, and with ``restore_best=True`` loads it back into the model
when training ends. The policy at the end of training is measured too, so it competes.

Off-policy learners (DQN) keep old transitions in their replay buffer, with rewards computed by
the old weights. The callback records each transition's features as it is collected and, with
``relabel_buffer=True`` (the default), rewrites the buffer's rewards with the new weights
(:func:`~sb3_slamirl.irl.reward.linear_reward`) before the next gradient step, so the Q-network
always learns the current reward. Rows it did not see collected (a buffer pre-filled with logged
data) keep their rewards. Do not combine this with reward normalisation, e.g.
``VecNormalize(norm_reward=True)``: the relabelled rewards are raw.

The learner trains on the env's own episode ends, so failure ends the return; μ is estimated
the same way (variable horizon) for the random policy and every policy measured.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_slamirl.irl.expectations import FeatureExpectations, RandomPolicy, feature_expectations
from sb3_slamirl.irl.loop import SELECTION_CRITERIA
from sb3_slamirl.irl.reward import linear_reward
from sb3_slamirl.irl.solvers import METHODS, ExpertMatchedError, solve_weights


class IRLCallback(BaseCallback):
    """Alternate learning and weight solving during a single ``learn`` call of any SB3 algorithm.

    :param expert_mu: μ_E, shape (k,), or the :class:`FeatureExpectations` it came from.
    :param eval_env: env (or ``VecEnv``) on which μ of the current policy is estimated; not the
        training env, so that estimation does not disturb training episodes.
    :param update_every: env steps (summed over training envs) between weight updates.
    :param n_episodes: episodes per μ estimate (the paper: 20).
    :param gamma: discount factor of μ; None uses the model's.
    :param method: ``"max_margin"`` or ``"projection"``.
    :param epsilon: ε of Algorithm 1's margin test: training stops when ``w·(μ_E − μ_latest) ≤ ε``,
        or when the found policies match μ_E.
    :param mu_tol: also stop when a measured policy's μ is within ``mu_tol · ‖μ_E‖`` of μ_E
        (default 0.05: 5 %); None turns the test off.
    :param weight_tol: also stop when the squared weight change is ``≤ weight_tol`` (Algorithm 1's
        second test). Off by default: mid-training, a μ that already satisfies the current
        constraints leaves the QP's w unchanged although the policy is still learning.
    :param select_by: which measured policy is the best: ``"mu_distance"`` (the default, μ nearest
        μ_E, Abbeel and Ng's task-agnostic choice) or ``"mean_length"`` (most steps per μ episode:
        steps to SLAM failure on ActiveSlam). Ties go to the earlier policy.
    :param best_model_save_path: folder where the best policy is saved as ``best_model.zip``
        (``model.save``, as SB3's ``EvalCallback`` does) each time a better one is measured.
    :param restore_best: load the best policy's parameters back into the model when training ends.
    :param initial_mus: μ of policies already known; None starts from a random policy's μ, as
        Algorithm 1 does.
    :param seed: seeds ``eval_env`` and the random policy, once, at training start.
    :param relabel_buffer: rewrite an off-policy learner's replay buffer rewards with each new w.
    :param deterministic: estimate μ greedily instead of with the model's exploration.
    :param verbose: 1 prints a line per update.

    After training, ``history`` holds one record per measurement: ``timesteps``, ``mu`` (None for
    the initial solve on the random policy), ``mu_distance`` and ``mean_length`` of that μ, the
    solve's ``weights``, ``margin`` and ``weight_change`` (None where no solve followed: at a
    stop, or for the ``final`` policy measured at training end), and ``best`` (True on the record of
    the best policy, ``best_index``).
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
        mu_tol: float | None = 0.05,
        weight_tol: float | None = None,
        select_by: str = "mu_distance",
        best_model_save_path: str | Path | None = None,
        restore_best: bool = True,
        initial_mus: Any = None,
        seed: int | None = 0,
        relabel_buffer: bool = True,
        deterministic: bool = False,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if method not in METHODS:
            raise ValueError(f"unknown IRL method {method!r}; choose from {METHODS}")
        if select_by not in SELECTION_CRITERIA:
            raise ValueError(f"unknown selection criterion select_by={select_by!r}; choose from {SELECTION_CRITERIA}")
        if update_every < 1:
            raise ValueError(f"update_every must be at least 1, got {update_every}")
        if mu_tol is not None and mu_tol < 0:
            raise ValueError(f"mu_tol must be ≥ 0 (a fraction of ‖μ_E‖) or None, got {mu_tol}")
        self.expert_mu = np.array(expert_mu, dtype=np.float64)
        if self.expert_mu.ndim != 1 or not np.all(np.isfinite(self.expert_mu)):
            raise ValueError(f"expert_mu must be a finite vector, got {self.expert_mu}")
        self.eval_env, self.update_every, self.n_episodes = eval_env, update_every, n_episodes
        self.gamma, self.method, self.epsilon, self.weight_tol = gamma, method, epsilon, weight_tol
        self.mu_tol, self.select_by, self.restore_best = mu_tol, select_by, restore_best
        self.best_model_save_path = None if best_model_save_path is None else Path(best_model_save_path)
        self.seed, self.relabel_buffer, self.deterministic = seed, relabel_buffer, deterministic
        self.mus: list[np.ndarray] = [] if initial_mus is None else [np.asarray(m, float) for m in initial_mus]
        self.weights: np.ndarray | None = None
        self.history: list[dict[str, Any]] = []
        self.converged = False
        self.stop_reason: str | None = None
        self.feature_names: tuple[str, ...] = ()
        self.best_index: int | None = None
        self._best_score = -np.inf
        self._best_parameters: dict[str, Any] | None = None
        self._measured_at = -1
        self._next_update = update_every
        self._features: np.ndarray | None = None
        self._seen = np.zeros(0, dtype=bool)
        self._relabel_pending = False

    @property
    def best_model_path(self) -> Path | None:
        """``best_model_save_path/best_model.zip``, or None when the best policy is kept in memory only."""
        return None if self.best_model_save_path is None else self.best_model_save_path / "best_model.zip"

    @property
    def best(self) -> dict[str, Any] | None:
        """The history record of the best policy measured, or None before any was."""
        return None if self.best_index is None else self.history[self.best_index]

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
            self.mus.append(self._estimate(random_policy).mu)
        self._next_update = self.num_timesteps + self.update_every
        self._update(estimate=None)

    def _estimate(self, model: Any) -> FeatureExpectations:
        return feature_expectations(
            self.eval_env, model, self.n_episodes, self.gamma, seed=None, deterministic=self.deterministic
        )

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
        return self._update(estimate=self._estimate(self.model))

    def _on_rollout_end(self) -> None:
        buffer = getattr(self.model, "replay_buffer", None)
        if self._relabel_pending and isinstance(buffer, ReplayBuffer) and self._features is not None:
            # only transitions this callback saw collected: rows put there otherwise keep their rewards
            seen = self._seen.copy()
            seen[buffer.buffer_size if buffer.full else buffer.pos :] = False
            buffer.rewards[seen] = linear_reward(self._features[seen], self.weights).astype(buffer.rewards.dtype)
        self._relabel_pending = False

    def _on_training_end(self) -> None:
        if self._measured_at < self.num_timesteps:
            # the policy learnt since the last measurement competes too
            self._measure(self._estimate(self.model), {"weights": None, "margin": None, "final": True})
            self.logger.dump(self.num_timesteps)
        if self.restore_best and self._best_parameters is not None:
            self.model.set_parameters(self._best_parameters, exact_match=True, device=self.model.device)
            if self.verbose >= 1:
                print(f"IRL: restored the best policy, measured at {self.best['timesteps']} steps")

    def _measure(self, estimate: FeatureExpectations, fields: dict[str, Any]) -> dict[str, Any]:
        """Record a measurement of the current policy, log it, and keep the policy if it is the best."""
        distance = float(np.linalg.norm(estimate.mu - self.expert_mu))
        mean_length = float(estimate.lengths.mean())
        record = {
            "timesteps": self.num_timesteps,
            "mu": estimate.mu.tolist(),
            "mu_distance": distance,
            "mean_length": mean_length,
            "best": False,
            **fields,
        }
        self.history.append(record)
        self._measured_at = self.num_timesteps
        self.logger.record("irl/mu_distance", distance)
        score = -distance if self.select_by == "mu_distance" else mean_length
        if score > self._best_score:
            if self.best is not None:
                self.best["best"] = False
            record["best"], self.best_index, self._best_score = True, len(self.history) - 1, score
            # a deep copy: the learner goes on changing the tensors that get_parameters returns
            self._best_parameters = copy.deepcopy(self.model.get_parameters())
            if self.best_model_path is not None:
                self.best_model_path.parent.mkdir(parents=True, exist_ok=True)
                self.model.save(self.best_model_path)
        self.logger.record("irl/best_update", self.best_index)
        return record

    def _update(self, estimate: FeatureExpectations | None) -> bool:
        """Add the current policy's μ (None at training start), solve, push the weights; False when converged."""
        if estimate is None:
            record: dict[str, Any] = {"timesteps": self.num_timesteps, "mu": None, "best": False}
            self.history.append(record)
        else:
            self.mus.append(estimate.mu)
            record = self._measure(estimate, {})
            if self.mu_tol is not None and record["mu_distance"] <= self.mu_tol * np.linalg.norm(self.expert_mu):
                record.update(weights=None, margin=None)
                self.logger.dump(self.num_timesteps)
                return self._stop("mu_distance")
        try:
            step = solve_weights(self.method, self.expert_mu, np.array(self.mus))
        except ExpertMatchedError:
            record.update(weights=None, margin=None)
            self.logger.dump(self.num_timesteps)
            return self._stop("expert_matched")
        change = None if self.weights is None else float(np.sum((step.w - self.weights) ** 2))
        self.weights = step.w
        self.training_env.env_method("set_weights", self.weights)
        self._relabel_pending = True
        record.update(weights=self.weights.tolist(), margin=float(step.margin), weight_change=change)
        self.logger.record("irl/margin", float(step.margin))
        self.logger.record("irl/updates", len(self.history))
        for name, value in zip(self.feature_names, self.weights):
            self.logger.record(f"irl/w_{name}", float(value))
        if change is not None:
            self.logger.record("irl/weight_change", change)
        self.logger.dump(self.num_timesteps)
        if self.verbose >= 1:
            print(f"IRL update {len(self.history)} at {self.num_timesteps} steps: margin {step.margin:.4f}")
        if estimate is not None and step.gaps[-1] <= self.epsilon:
            return self._stop("margin")
        if change is not None and self.weight_tol is not None and change <= self.weight_tol:
            return self._stop("weights_converged")
        return True

    def _stop(self, reason: str) -> bool:
        self.converged, self.stop_reason = True, reason
        if self.verbose >= 1:
            print(f"IRL converged ({reason}) after {self.num_timesteps} steps")
        return False
