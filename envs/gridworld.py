"""A small feature gridworld: the IRL test bed, whose true reward is linear in known features.

The agent starts in the top-left cell and walks (up, down, left, right) to the goal in the
bottom-right cell, avoiding trap cells. Each step emits ``info["features"]`` in [0, 1]^4:

- ``goal``: 1 on the step that reaches the goal (the episode terminates);
- ``trap``: 1 on the step that enters a trap (the episode terminates, as SLAM failure does);
- ``bump``: 1 when the move hits the border and the agent stays put;
- ``step``: 1 on every step, so its discounted sum encodes the episode length.

The env's reward is ``true_weights · φ`` (by default :attr:`FeatureGridWorld.TRUE_WEIGHTS`), so
IRL can be checked against known weights, and against several true rewards. The
observation is the cell index, ``Discrete(size * size)``, so ``TabularQ`` works on it directly.
With ``slip > 0`` a move goes in a uniformly random direction with that probability, drawn
from ``np_random``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)])
"""Row and column change of each action: up, down, left, right."""


class FeatureGridWorld(gym.Env):
    """A gridworld with a reward linear in ``feature_names``.

    :param size: the grid is ``size × size`` cells (at least 3).
    :param max_steps: the episode is truncated after this many steps.
    :param slip: probability that a move goes in a random direction.
    :param traps: (row, col) trap cells; None puts traps on the middle row, leaving its first and
        last cells open, so that the safe path is a detour.
    :param true_weights: the weights of the env's reward, one per feature; None uses
        :attr:`TRUE_WEIGHTS`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    feature_names: tuple[str, ...] = ("goal", "trap", "bump", "step")
    TRUE_WEIGHTS = np.array([1.0, -1.0, -0.2, -0.05])
    """Default weights of the env's reward, in the order of :attr:`feature_names`."""

    def __init__(
        self,
        size: int = 5,
        max_steps: int = 50,
        slip: float = 0.0,
        traps: list[tuple[int, int]] | None = None,
        true_weights: Sequence[float] | None = None,
    ) -> None:
        if size < 3:
            raise ValueError(f"size must be at least 3, got {size}")
        if not 0.0 <= slip <= 1.0:
            raise ValueError(f"slip must be a probability, got {slip}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        self.size, self.max_steps, self.slip = size, max_steps, slip
        weights = self.TRUE_WEIGHTS if true_weights is None else np.array(true_weights, dtype=np.float64)
        if weights.shape != (len(self.feature_names),) or not np.all(np.isfinite(weights)):
            raise ValueError(
                f"true_weights must be {len(self.feature_names)} finite numbers for {self.feature_names}, "
                f"got {true_weights!r}"
            )
        self.true_weights = weights
        self.start, self.goal = (0, 0), (size - 1, size - 1)
        if traps is None:
            middle = size // 2
            traps = [(middle, col) for col in range(1, size - 1)]
        self.traps = frozenset((int(r), int(c)) for r, c in traps)
        for cell in self.traps:
            if not (0 <= cell[0] < size and 0 <= cell[1] < size) or cell in (self.start, self.goal):
                raise ValueError(f"trap {cell} is outside the grid or on the start or goal")
        self.observation_space = gym.spaces.Discrete(size * size)
        self.action_space = gym.spaces.Discrete(len(MOVES))
        self._pos = self.start
        self._steps = 0

    def _obs(self) -> int:
        return self._pos[0] * self.size + self._pos[1]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._pos, self._steps = self.start, 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        if self.slip > 0 and self.np_random.random() < self.slip:
            action = int(self.np_random.integers(len(MOVES)))
        row, col = self._pos[0] + MOVES[action][0], self._pos[1] + MOVES[action][1]
        bump = not (0 <= row < self.size and 0 <= col < self.size)
        if not bump:
            self._pos = (int(row), int(col))
        self._steps += 1
        at_goal, in_trap = self._pos == self.goal, self._pos in self.traps
        features = np.array([float(at_goal), float(in_trap), float(bump), 1.0])
        terminated = at_goal or in_trap
        truncated = not terminated and self._steps >= self.max_steps
        info = {"features": features}
        return self._obs(), float(features @ self.true_weights), terminated, truncated, info
