"""Tabular views of an env: the :class:`Discretizer` contract and :class:`DiscretizedEnv`, the wrapper
that gives a raw env a discretiser's ``Discrete`` cells (ActiveSlam's Table 1 is one such discretiser)."""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv


class Discretizer(Protocol):
    """What TabularQ needs from a discretiser (``sb3_slamirl.envs.tabular.TableOneDiscretizer`` is one)."""

    def state(self, obs: np.ndarray) -> int:
        """Table row of an env observation."""

    def action(self, env_action: int) -> int:
        """Table column of an env action."""

    def env_actions(self, tabular_action: int) -> Any:
        """The env actions a table column stands for (e.g. a left and a right turn of one size)."""


def find_discretizer(env: GymEnv) -> Discretizer | None:
    """The env's ``tabular_discretizer`` (ActiveSlam's Table 1), or None."""
    if isinstance(env, VecEnv):
        found = env.get_attr("tabular_discretizer") if env.has_attr("tabular_discretizer") else [None]
        return found[0]
    return getattr(env.unwrapped, "tabular_discretizer", None)


def raw_spaces(env: GymEnv) -> tuple[spaces.Space | None, spaces.Space | None]:
    """The spaces of the env below any tabular wrapper, for predictions on raw observations."""
    if isinstance(env, VecEnv):
        # Only in-process envs can hand over their innermost env; others predict on table states only.
        if not isinstance(env, DummyVecEnv):
            return None, None
        inner = env.envs[0].unwrapped
    else:
        inner = env.unwrapped
    return inner.observation_space, inner.action_space


def wrap_tabular(env: GymEnv, discretizer: Discretizer) -> GymEnv:
    """Put a raw env behind the table's spaces (:class:`DiscretizedEnv`); an env that is already tabular is kept."""
    if isinstance(env.observation_space, spaces.Discrete):
        return env
    if isinstance(env, VecEnv):
        raise ValueError("wrap each env in a tabular wrapper (e.g. DiscretizedEnv) before vectorising it")
    assert isinstance(env, gym.Env)
    return DiscretizedEnv(env, discretizer)


class DiscretizedEnv(gym.Wrapper):
    """Exposes a discretiser's cells as ``Discrete`` spaces; a cell's env action is drawn from ``np_random``.

    :param env: the raw env.
    :param discretizer: a :class:`Discretizer` with ``n_states`` and ``n_actions`` attributes.
    """

    def __init__(self, env: gym.Env, discretizer: Any) -> None:
        super().__init__(env)
        self.discretizer = discretizer
        self.observation_space = spaces.Discrete(int(discretizer.n_states))
        self.action_space = spaces.Discrete(int(discretizer.n_actions))

    def reset(self, **kwargs: Any) -> tuple[int, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self.discretizer.state(obs), info

    def step(self, action: Any) -> tuple[int, Any, bool, bool, dict[str, Any]]:
        options = np.atleast_1d(np.asarray(self.discretizer.env_actions(int(action))))
        env_action = int(options[self.env.unwrapped.np_random.integers(len(options))])
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        info["env_action"] = env_action
        return self.discretizer.state(obs), reward, terminated, truncated, info
