"""The one reward path of IRL: ``R = w · φ`` (:func:`linear_reward`), its weights checked by :func:`check_weights`.

Everything that turns features into rewards goes through these two functions: the wrapper below,
the IRL learners (:mod:`sb3_slamirl.irl.learners`) and :class:`~sb3_slamirl.irl.IRLCallback`'s
replay-buffer relabelling.

As in imitation's ``RewardVecEnvWrapper``, the env is left untouched and any SB3 learner can train
on the wrapped env; the IRL loop and :class:`~sb3_slamirl.irl.IRLCallback` change ``w`` between
(or during) learning runs through :meth:`LinearRewardWrapper.set_weights`, which a ``VecEnv``
reaches with ``vec_env.env_method("set_weights", w)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np


def check_weights(
    weights: Any, feature_names: Sequence[str] | None = None, n_features: int | None = None
) -> np.ndarray:
    """Validate a reward weight vector and return it as a float64 copy.

    :param weights: array-like of shape (k,).
    :param feature_names: the features the weights multiply; when given, ``k`` must match.
    :param n_features: the number of features, when their names are unknown; ``k`` must match.
    :return: the weights, shape (k,), float64.
    :raises ValueError: for a wrong shape, a length that does not match ``feature_names`` or
        ``n_features``, or NaN/inf entries.
    """
    w = np.array(weights, dtype=np.float64)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"reward weights must be a non-empty 1-D vector, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"reward weights must be finite, got {w.tolist()}")
    if feature_names is not None and w.size != len(feature_names):
        raise ValueError(
            f"{w.size} reward weights for {len(feature_names)} features {tuple(feature_names)}; "
            "give one weight per feature, in that order"
        )
    if n_features is not None and w.size != n_features:
        raise ValueError(f"{w.size} reward weights for {n_features} features; give one weight per feature")
    return w


def linear_reward(features: Any, weights: Any) -> np.ndarray:
    """The reward ``w · φ`` of one step or of many: φ of shape ``(..., k)`` gives shape ``(...)``.

    :param features: per-step features, last axis ``k``.
    :param weights: reward weights, shape (k,); checked by :func:`check_weights`.
    :return: float64 rewards.
    :raises ValueError: the features' last axis is not ``k``, or they hold NaN or inf.
    """
    phi = np.asarray(features, dtype=np.float64)
    w = check_weights(weights, n_features=phi.shape[-1] if phi.ndim else None)
    if phi.ndim == 0:
        raise ValueError(f"features must have a last axis of {w.size} (one entry per weight), got a scalar")
    if not np.all(np.isfinite(phi)):
        raise ValueError("features contain NaN or inf; no reward can be computed from them")
    return phi @ w


class LinearRewardWrapper(gym.Wrapper):
    """Replace the env's reward by ``w · info["features"]``.

    The env's own reward is kept in ``info["env_reward"]`` so that it can still be logged.
    Weights are checked against ``env.unwrapped.feature_names`` when the env declares them, and
    otherwise against the length of ``info["features"]`` at the first step.

    :param env: an env whose ``step`` puts a feature vector in ``info["features"]``.
    :param weights: reward weights, one per feature.
    """

    def __init__(self, env: gym.Env, weights: Any) -> None:
        super().__init__(env)
        names = getattr(env.unwrapped, "feature_names", None)
        self._feature_names: tuple[str, ...] | None = tuple(names) if names is not None else None
        self._weights = check_weights(weights, self._feature_names)

    @property
    def weights(self) -> np.ndarray:
        """A copy of the current reward weights."""
        return self._weights.copy()

    @property
    def feature_names(self) -> tuple[str, ...] | None:
        """The env's declared feature names, or None when it declares none."""
        return self._feature_names

    def set_weights(self, weights: Any) -> None:
        """Use new reward weights from the next step on.

        :param weights: one weight per feature; checked like the constructor's.
        """
        self._weights = check_weights(weights, self._feature_names)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        if "features" not in info:
            raise KeyError(f"{type(self.env.unwrapped).__name__}.step() put no 'features' in info; got {sorted(info)}")
        features = np.asarray(info["features"], dtype=np.float64)
        if features.shape != self._weights.shape:
            raise ValueError(
                f"info['features'] has shape {features.shape} but there are {self._weights.size} reward weights"
            )
        info["env_reward"] = env_reward
        return obs, float(linear_reward(features, self._weights)), terminated, truncated, info
