"""Q over state-action cells, learnt offline by fitted Q iteration: ``Q(s, a) = θ[cell(s, a)]``.

A :class:`~sb3_slamirl.policies.TabularQ` has one row per state and one column per action. Where what
decides an action's value is a feature of the pair (how much it changes the last motion, what it is
predicted to keep in view), a table of states × actions would be mostly empty; a table over the pairs'
cells is not. ``CellQ`` is that table: a discretiser maps each input to the cell of every action
(``action_cells``), the offline learner runs equation (6) over logged transitions, bootstrapping from the
next state's cells, and the SGD fill sets the rarely visited cells (the paper's section 4.1).

Like the other learners it knows nothing of SLAM: its rewards and failure model come from its caller, and
its inputs are whatever its discretiser reads (on ActiveSlam: the observation and each action's predicted
ΔFOV, :func:`sb3_slamirl.envs.tabular.with_overlap`). It is a plain model, not an SB3 algorithm: it has no
online ``learn``, and it saves to a ``.npz`` of arrays and JSON (no pickle), so loading one runs no code
but its discretiser's named class, which must be one of :data:`DISCRETIZERS`.
"""

from __future__ import annotations

import importlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from sb3_slamirl.io import write_npz
from sb3_slamirl.policies.failure import FailureModel
from sb3_slamirl.policies.offline import fit_cells

DISCRETIZERS = ("sb3_slamirl.envs.tabular.CellDiscretizer",)
"""The discretiser classes :meth:`CellQ.load` builds, by dotted name."""


class CellDiscretizerLike(Protocol):
    """What :class:`CellQ` needs of its discretiser."""

    n_cells: int
    n_actions: int

    def action_cells(self, inputs: Any) -> np.ndarray:
        """``(N, n_actions)`` cells of every action for a batch of inputs (``(n_actions,)`` for one)."""
        ...

    def cell_features(self) -> np.ndarray:
        """``(n_cells, k)`` regression features of the cells, for the SGD fill."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """Its parameters, JSON-ready."""
        ...


@dataclass
class CellReport:
    """What :meth:`CellQ.learn_offline` did.

    :param n_transitions: transitions used.
    :param n_sweeps: sweeps run.
    :param max_change: largest change of a cell in the last sweep.
    :param visits: ``(n_cells,)`` transitions per cell.
    :param filled: ``(n_cells,)`` bool, cells set by the SGD fill.
    :param seconds: wall time.
    """

    n_transitions: int
    n_sweeps: int
    max_change: float
    visits: np.ndarray
    filled: np.ndarray
    seconds: float

    @property
    def visited_share(self) -> float:
        """The share of cells with at least one transition."""
        return float(np.mean(self.visits > 0))

    @property
    def filled_share(self) -> float:
        """The share of cells set by the SGD fill (rarely visited or never)."""
        return float(np.mean(self.filled))


class CellQ:
    """A Q table over state-action cells.

    :param discretizer: maps inputs to the cell of every action (:class:`sb3_slamirl.envs.tabular.CellDiscretizer`).
    :param gamma: discount factor γ.
    :param exploration_rate: ε of :meth:`predict` when not deterministic (0.05: 95 % exploitation, as in the paper).
    :param seed: seed of the exploration generator and the SGD fill.
    :param failure: a :class:`~sb3_slamirl.policies.FailureModel` over the discretiser's ``action_features``,
        learnt from the same transitions (:meth:`failure_probabilities`); None: none.
    """

    def __init__(
        self,
        discretizer: CellDiscretizerLike,
        gamma: float = 0.9,
        exploration_rate: float = 0.05,
        seed: int = 0,
        failure: FailureModel | None = None,
    ) -> None:
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {gamma}")
        if not 0.0 <= exploration_rate <= 1.0:
            raise ValueError(f"exploration_rate must be in [0, 1], got {exploration_rate}")
        self.discretizer = discretizer
        self.gamma = float(gamma)
        self.exploration_rate = float(exploration_rate)
        self.seed = int(seed)
        self.q_table = np.zeros(discretizer.n_cells)
        self.failure = failure
        self._rng = np.random.default_rng(seed)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.discretizer!r}, gamma={self.gamma})"

    def q_values(self, inputs: Any) -> np.ndarray:
        """Q of every action: ``(n_actions,)`` for one input, ``(N, n_actions)`` for a batch (a copy).

        :param inputs: what the discretiser reads.
        """
        return self.q_table[self.discretizer.action_cells(inputs)]

    def failure_probabilities(self, inputs: Any) -> np.ndarray:
        """The failure model's loss probability of every action: ``(n_actions,)`` for one input, ``(N, n_actions)``
        for a batch.

        :param inputs: what the discretiser reads.
        :raises RuntimeError: a model without a failure model.
        """
        if self.failure is None:
            raise RuntimeError(f"{self!r} has no failure model")
        return self.failure.probabilities(self.discretizer.action_features(inputs))

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        """Greedy action, or ε-greedy when not deterministic, as SB3's ``predict``.

        :param observation: one input or a batch.
        :param state: unused; returned as is.
        :param episode_start: unused.
        :param deterministic: greedy when True.
        """
        q = self.q_values(observation)
        batch = np.atleast_2d(q)
        actions = batch.argmax(axis=1)
        if not deterministic:
            explore = self._rng.random(len(actions)) < self.exploration_rate
            actions[explore] = self._rng.integers(batch.shape[1], size=int(explore.sum()))
        return (actions if q.ndim == 2 else actions[0]), state

    def learn_offline(
        self,
        inputs: Any,
        actions: Any,
        next_inputs: Any,
        terminations: Any,
        rewards: Any,
        absorbing_reward: float | None = None,
        n_sweeps: int = 300,
        min_visits: int = 5,
        learning_rate: float = 1.0,
        tol: float = 1e-9,
        fill: bool = True,
    ) -> CellReport:
        """Fitted Q iteration over logged transitions, then the SGD fill of rare cells.

        :param inputs: each transition's input before the step ``(N, ...)``.
        :param actions: its action ``(N,)``.
        :param next_inputs: its input after the step.
        :param terminations: ``(N,)`` bool, the step ended the episode by failure.
        :param rewards: ``(N,)`` the caller's reward of each transition.
        :param absorbing_reward: None: a termination ends the return; a float ``r_abs``: it leads to an
            absorbing state paying ``r_abs`` at every step (bootstrapping from ``r_abs / (1 − γ)``).
        :param n_sweeps: most sweeps.
        :param min_visits: cells with fewer transitions are filled, and not bootstrapped from.
        :param learning_rate: step of each sweep towards the mean target, in (0, 1].
        :param tol: stop when no cell changes by more than this.
        :param fill: run the SGD fill.
        :raises ValueError: fields that disagree in length, or non-finite rewards.
        """
        start = time.perf_counter()
        if n_sweeps < 1 or min_visits < 1:
            raise ValueError(f"n_sweeps and min_visits must be at least 1, got {n_sweeps} and {min_visits}")
        if not 0.0 < learning_rate <= 1.0:
            raise ValueError(f"learning_rate must be in (0, 1], got {learning_rate}")
        acts = np.asarray(actions, dtype=np.int64).reshape(-1)
        terminated = np.asarray(terminations, dtype=bool).reshape(-1)
        step_rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
        n = len(acts)
        if n == 0 or not (len(terminated) == len(step_rewards) == n):
            raise ValueError(f"need one action, termination and reward per transition, got {n}, "
                             f"{len(terminated)} and {len(step_rewards)}")  # fmt: skip
        if not np.all(np.isfinite(step_rewards)):
            raise ValueError("rewards contain NaN or inf")
        if acts.min() < 0 or acts.max() >= self.discretizer.n_actions:
            raise ValueError(f"actions must lie in 0..{self.discretizer.n_actions - 1}")
        now, after = self.discretizer.action_cells(inputs), self.discretizer.action_cells(next_inputs)
        if now.shape != (n, self.discretizer.n_actions) or after.shape != now.shape:
            raise ValueError(f"inputs give cells of shape {now.shape} and {after.shape}, expected "
                             f"({n}, {self.discretizer.n_actions})")  # fmt: skip
        terminal_value = 0.0
        if absorbing_reward is not None:
            if not np.isfinite(absorbing_reward):
                raise ValueError(f"absorbing_reward must be finite, got {absorbing_reward}")
            terminal_value = float(absorbing_reward) / (1.0 - self.gamma)
        self.q_table[:] = 0.0
        sweeps, max_change, visits, filled = fit_cells(
            self.q_table,
            now[np.arange(n), acts],
            after,
            terminated,
            step_rewards,
            self.gamma,
            terminal_value,
            n_sweeps,
            min_visits,
            learning_rate,
            tol,
            fill,
            self.seed,
            self.discretizer.cell_features(),
        )
        return CellReport(n, sweeps, max_change, visits, filled, time.perf_counter() - start)

    def save(self, path: str | os.PathLike) -> Path:
        """Save to ``path`` (``.npz``), atomically: the table, γ, ε, the seed, the discretiser by name
        and the failure model's arrays, if it has one.

        :return: the written path.
        """
        path = Path(path).with_suffix(".npz")
        kind = type(self.discretizer)
        meta = {
            "discretizer": f"{kind.__module__}.{kind.__qualname__}",
            "discretizer_params": self.discretizer.to_dict(),
            "gamma": self.gamma,
            "exploration_rate": self.exploration_rate,
            "seed": self.seed,
        }
        failure = {} if self.failure is None else self.failure.to_arrays()
        write_npz(path, q_table=self.q_table, meta=np.array(json.dumps(meta)), **failure)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> CellQ:
        """Load a model :meth:`save` wrote.

        :raises FileNotFoundError: no such file.
        :raises ValueError: not a CellQ file, an unknown discretiser, or a table that does not fit it.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"CellQ model not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as data:
                table, meta = np.asarray(data["q_table"], dtype=np.float64), json.loads(str(data["meta"]))
                failure = FailureModel.from_arrays(data) if "failure_coef" in data.files else None
        except (KeyError, ValueError, OSError) as err:
            raise ValueError(f"{path} is not a CellQ model: {err}") from err
        name = meta.get("discretizer")
        if name not in DISCRETIZERS:
            raise ValueError(f"{path} names the discretiser {name!r}; CellQ builds only {list(DISCRETIZERS)}")
        module, _, qualname = name.rpartition(".")
        discretizer = getattr(importlib.import_module(module), qualname).from_dict(meta["discretizer_params"])
        if table.shape != (discretizer.n_cells,) or not np.all(np.isfinite(table)):
            raise ValueError(f"{path}: a table of shape {table.shape} does not fit {discretizer!r}")
        model = cls(discretizer, meta["gamma"], meta["exploration_rate"], meta["seed"], failure)
        model.q_table[:] = table
        return model
