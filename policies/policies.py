"""The policy of :class:`~sb3_slamirl.policies.TabularQ`: a Q table and its greedy action."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs


class TabularPolicy(BasePolicy):
    """Greedy policy over a Q table of shape ``(n_states, n_actions)``.

    The table is a non-gradient :class:`torch.nn.Parameter`, so it is part of the policy's
    ``state_dict`` and SB3's ``save``/``load`` round-trip it exactly, with no special code.
    Exploration (ε-greedy) is the algorithm's job, as in SB3's DQN: the policy is always greedy.

    :param observation_space: a ``Discrete`` space, one row of the table per state.
    :param action_space: a ``Discrete`` space, one column per action.
    :param lr_schedule: unused (the table has no optimiser); accepted for SB3's policy signature.
    :param initial_q: value every entry starts from.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any = None,
        initial_q: float = 0.0,
    ) -> None:
        if not isinstance(observation_space, spaces.Discrete) or not isinstance(action_space, spaces.Discrete):
            raise ValueError(
                "TabularPolicy needs Discrete observation and action spaces, got "
                f"{observation_space} and {action_space}; pass a discretizer for continuous observations"
            )
        super().__init__(observation_space, action_space)
        self.initial_q = float(initial_q)
        table = th.full((int(observation_space.n), int(action_space.n)), self.initial_q, dtype=th.float64)
        self.q_table = th.nn.Parameter(table, requires_grad=False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(initial_q=self.initial_q)
        return data

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        """Greedy actions for a batch of state indices (relative to the space's ``start``).

        :param obs: integer tensor of shape ``(n,)``.
        :param deterministic: ignored; the policy is greedy.
        """
        return self._predict(obs, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        assert isinstance(self.observation_space, spaces.Discrete)
        states = observation.long().reshape(-1) - int(self.observation_space.start)  # type: ignore[union-attr]
        return self.q_table[states].argmax(dim=1) + int(self.action_space.start)  # type: ignore[attr-defined]
