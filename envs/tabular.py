"""The paper's Table 1 discretisation of states and actions, and a wrapper exposing it to tabular learners.

State: ΔFOV over 0 to 600 in 20 bins of 30 features (read from observation index 0,
``min(ΔFOV, 600) / 600``). Action: direction (forward, backward) × |Δθ| over 0 to 30° in 20 bins
of 1.5°. Signed turns fold onto their magnitude, so a left and a right turn of the same size share
a Q cell: 20 states × 40 actions = 800 entries, as in Table 1.

Tabular action ``t``: direction forward for ``t < 20`` and backward otherwise; |Δθ| bin ``t % 20``.
Bin ``k`` holds turns with ``1.5 k <= |Δθ| < 1.5 (k + 1)``. The env's turns are 0° to 27°, so bins 0
to 18 each hold one magnitude (bin 0: straight; bins 1 to 18: ±1.5 k°); bin 19 (28.5° to 30°) holds
none and executes as the largest turn, 27°.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_slamirl.envs.actions import N_ACTIONS, N_TURNS, TURNS_DEG
from sb3_slamirl.features import DELTA_THETA_RANGE_DEG, FOV_CAP

N_STATE_BINS = 20
"""ΔFOV bins (Table 1)."""

N_TURN_BINS = 20
"""|Δθ| bins per direction (Table 1)."""

TURN_BIN_DEG = DELTA_THETA_RANGE_DEG / N_TURN_BINS
"""Width of a |Δθ| bin: 1.5°."""


class TableOneDiscretizer:
    """Maps env observations and ``Discrete(74)`` env actions onto Table 1's 20 states and 40 actions."""

    n_states = N_STATE_BINS
    n_actions = 2 * N_TURN_BINS

    def state(self, obs: Any) -> int:
        """ΔFOV bin (0 to 19) of an env observation (a vector, or a dict with ``"vector"``).

        :param obs: the env's observation; index 0 is ``min(ΔFOV, 600) / 600``.
        """
        vector = obs["vector"] if isinstance(obs, dict) else obs
        value = float(np.asarray(vector, dtype=np.float64).reshape(-1)[0])
        if not np.isfinite(value):
            raise ValueError(f"observation index 0 must be finite, got {value}")
        # ΔFOV is a count: recover it before binning, so float32 rounding of k/600 cannot drop a bin.
        delta_fov = round(value * FOV_CAP)
        return int(np.clip(delta_fov // (FOV_CAP // N_STATE_BINS), 0, N_STATE_BINS - 1))

    def turn_bin(self, turn_deg: float) -> int:
        """|Δθ| bin (0 to 19) of a signed heading change in degrees.

        :param turn_deg: heading change, degrees; magnitudes beyond 30° fall into the last bin.
        """
        return int(min(np.floor(abs(turn_deg) / TURN_BIN_DEG + 1e-6), N_TURN_BINS - 1))

    def action(self, env_action: int) -> int:
        """Tabular action (0 to 39) of an env action (0 to 73).

        :param env_action: index of the env's ``Discrete(74)``: forward for ``a < 37``, turn ``TURNS_DEG[a % 37]``.
        """
        a = _check(env_action, N_ACTIONS, "env action")
        backward = a >= N_TURNS
        return int(backward) * N_TURN_BINS + self.turn_bin(TURNS_DEG[a % N_TURNS])

    def env_actions(self, tabular_action: int) -> np.ndarray:
        """The env actions a tabular action stands for: two signed turns, one for bin 0 (straight),
        and the ±27° turns for bin 19, which no env turn reaches.

        :param tabular_action: index 0 to 39.
        :return: int64 array of env action indices.
        """
        t = _check(tabular_action, 2 * N_TURN_BINS, "tabular action")
        direction_offset = N_TURNS if t >= N_TURN_BINS else 0
        k = min(t % N_TURN_BINS, round(TURNS_DEG[-1] / TURN_BIN_DEG))
        turns = np.flatnonzero(np.isclose(np.abs(TURNS_DEG), k * TURN_BIN_DEG))
        return (direction_offset + turns).astype(np.int64)


def _check(value: Any, n: int, label: str) -> int:
    if isinstance(value, np.ndarray):
        value = value.item()
    if isinstance(value, bool) or int(value) != value or not 0 <= int(value) < n:
        raise ValueError(f"{label} {value!r} is outside Discrete({n}): valid 0..{n - 1}")
    return int(value)


class TableOneWrapper(gym.Wrapper):
    """Exposes Table 1: ``Discrete(20)`` ΔFOV-bin observations and ``Discrete(40)`` actions.

    A tabular action's turn sign is drawn from the wrapped env's ``np_random``, so seeding
    ``reset`` still makes episodes reproducible. ``info["env_action"]`` is the executed env action.

    :param env: an env with ``Discrete(74)`` actions whose observation index 0 is the capped ΔFOV.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if env.action_space != spaces.Discrete(N_ACTIONS):
            raise ValueError(f"TableOneWrapper needs Discrete({N_ACTIONS}) actions, got {env.action_space}")
        self.discretizer = TableOneDiscretizer()
        self.observation_space = spaces.Discrete(N_STATE_BINS)
        self.action_space = spaces.Discrete(2 * N_TURN_BINS)

    def reset(self, **kwargs: Any) -> tuple[int, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self.discretizer.state(obs), info

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        candidates = self.discretizer.env_actions(action)
        env_action = int(candidates[self.env.unwrapped.np_random.integers(len(candidates))])
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        info["env_action"] = env_action
        return self.discretizer.state(obs), reward, terminated, truncated, info
