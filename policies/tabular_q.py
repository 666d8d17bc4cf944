"""Tabular Q-learning as a Stable-Baselines3 algorithm, online (``learn``) and offline (``learn_offline``).

The paper (sections 3.4 and 4.1) learns an 800-entry Q table offline from about 13,500 transitions
logged by a random policy, fills rarely visited entries by SGD regression initialised with the
immediate rewards, and runs the result ε-greedy with 95 % exploitation. ``TabularQ`` does all of
that on any env with ``Discrete`` spaces, and on ActiveSlam through the Table 1 discretiser.

The learner knows nothing of SLAM: ``learn_offline`` takes its rewards, and how a terminated
transition is treated (the end of the return, or the entry to an absorbing state), from its caller
(``sb3_slamirl.expert`` for Algorithm 2, ``sb3_slamirl.irl`` for ``w · φ``).
"""

from __future__ import annotations

import os
import pathlib
import sys
import time
import zipfile
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm, maybe_make_env
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import safe_mean

from sb3_slamirl.io import atomic_path
from sb3_slamirl.policies.discretized import Discretizer, find_discretizer, raw_spaces, wrap_tabular
from sb3_slamirl.policies.offline import OfflineReport, fit_table, transition_fields
from sb3_slamirl.policies.policies import TabularPolicy

SelfTabularQ = TypeVar("SelfTabularQ", bound="TabularQ")


class TabularQ(BaseAlgorithm):
    """Q-learning with a lookup table, equation (6) of the paper.

    On ActiveSlam (an env whose ``unwrapped`` has ``tabular_discretizer``) the env is wrapped in
    :class:`DiscretizedEnv` so the table has Table 1's 20 ΔFOV states × 40 (direction × |Δθ|)
    actions. A left and a right turn of the same size share a column: the
    wrapper draws the sign of the turn from the env's ``np_random``, and :meth:`predict` on a raw
    ActiveSlam observation does the same from the model's own generator. Every method also
    accepts raw env observations (``Box``) and then answers in env actions.

    :param policy: ``"TabularPolicy"`` or the class.
    :param env: the environment (or its id); ``Discrete`` observations and actions, or ActiveSlam.
    :param learning_rate: α of the online update, a float or a schedule of the remaining progress.
    :param gamma: discount factor γ.
    :param exploration_rate: ε of the ε-greedy :meth:`predict` and of online learning (0.05: 95 %
        exploitation, as in the paper).
    :param discretizer: maps env observations and actions to table cells; None uses the env's
        ``tabular_discretizer`` when it has one.
    :param stats_window_size: episodes averaged in the logged episode statistics.
    :param tensorboard_log: folder for TensorBoard logs, or None.
    :param policy_kwargs: keyword arguments of the policy (``initial_q``).
    :param verbose: 0 silent, 1 info.
    :param seed: seed of the exploration generator and of SB3's generators.
    :param device: torch device; the table lives on the CPU.
    :param _init_setup_model: build the table at construction (SB3's ``load`` passes False).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"TabularPolicy": TabularPolicy}
    policy: TabularPolicy

    def __init__(
        self,
        policy: str | type[TabularPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 0.1,
        gamma: float = 0.9,
        exploration_rate: float = 0.05,
        discretizer: Discretizer | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        if not 0.0 <= exploration_rate <= 1.0:
            raise ValueError(f"exploration_rate must be in [0, 1], got {exploration_rate}")
        env_observation_space = env_action_space = None
        if env is not None:
            env = maybe_make_env(env, verbose)
            discretizer = discretizer if discretizer is not None else find_discretizer(env)
            if discretizer is not None:
                env_observation_space, env_action_space = raw_spaces(env)
                env = wrap_tabular(env, discretizer)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
            supported_action_spaces=(spaces.Discrete,),
        )
        self.gamma = float(gamma)
        self.exploration_rate = float(exploration_rate)
        self.discretizer = discretizer
        self.env_observation_space = env_observation_space
        self.env_action_space = env_action_space
        self._rng = np.random.default_rng(seed)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if not isinstance(self.observation_space, spaces.Discrete):
            raise ValueError(
                f"TabularQ needs a Discrete observation space, got {self.observation_space}; "
                "pass a discretizer (e.g. sb3_slamirl.envs.tabular.TableOneDiscretizer)"
            )
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(self.observation_space, self.action_space, **self.policy_kwargs)
        self.policy = self.policy.to(self.device)

    def set_random_seed(self, seed: int | None = None) -> None:
        """Seed SB3's generators and the ε-greedy exploration generator.

        :param seed: the seed; None leaves the generators as they are.
        """
        super().set_random_seed(seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    @property
    def q_table(self) -> np.ndarray:
        """The Q table, ``(n_states, n_actions)`` float64: a view, writing to it changes the model."""
        return self.policy.q_table.data.cpu().numpy()

    # Observations and actions

    def _states(self, observation: Any) -> tuple[np.ndarray, bool, bool]:
        """Table rows of ``observation``; also whether it was a batch and whether it was a raw env one."""
        space = self.env_observation_space
        if self.discretizer is not None and isinstance(space, spaces.Box):
            obs = np.asarray(observation)
            if np.issubdtype(obs.dtype, np.floating) and obs.shape[-len(space.shape) :] == space.shape:
                batch = obs.reshape(-1, *space.shape)
                inside = np.all(
                    (batch >= space.low) & (batch <= space.high) & ~np.isnan(batch), axis=tuple(range(1, batch.ndim))
                )
                if not inside.all():
                    row = batch[np.argmin(inside)]
                    raise ValueError(f"observation {row} is outside the observation space {space}")
                return self._discretize(batch), obs.ndim > len(space.shape), True
        return self._discrete_states(observation), np.ndim(observation) > 0, False

    def _discretize(self, batch: np.ndarray) -> np.ndarray:
        """Discretiser states of a batch: its vectorised ``states`` if it has one, else row by row.

        Logged data repeats rows (an observation is the next observation of the step before), so
        the row-by-row path discretises each distinct row once.
        """
        vectorised = getattr(self.discretizer, "states", None)
        if vectorised is not None:
            return np.asarray(vectorised(batch), dtype=np.int64).reshape(-1)
        unique, inverse = np.unique(batch.reshape(len(batch), -1), axis=0, return_inverse=True)
        cells = np.array([self.discretizer.state(row.reshape(batch.shape[1:])) for row in unique], dtype=np.int64)  # type: ignore[union-attr]
        return cells[inverse.reshape(-1)]

    def _discrete_states(self, observation: Any) -> np.ndarray:
        space = self.observation_space
        assert isinstance(space, spaces.Discrete)
        obs = np.asarray(observation)
        if obs.ndim > 1 or obs.size == 0:
            raise ValueError(f"observation of shape {obs.shape} is not a state of {space} or a batch of them")
        if not np.issubdtype(obs.dtype, np.integer):
            if not np.issubdtype(obs.dtype, np.floating) or not np.all(obs == np.round(obs)):
                raise ValueError(f"observation {observation!r} is outside the observation space {space}")
            obs = obs.astype(np.int64)
        states = obs.reshape(-1).astype(np.int64) - int(space.start)
        if np.any(states < 0) or np.any(states >= space.n):
            raise ValueError(f"observation {observation!r} is outside the observation space {space}")
        return states

    def _actions_to_cells(self, actions: Any, raw: bool) -> np.ndarray:
        acts = np.asarray(actions).reshape(-1)
        if raw:
            env_space = self.env_action_space
            assert isinstance(env_space, spaces.Discrete)
            offset = acts - int(env_space.start) if np.issubdtype(acts.dtype, np.integer) else None
            if offset is None or np.any(offset < 0) or np.any(offset >= env_space.n):
                raise ValueError(f"actions outside the env's action space {env_space}")
            unique, inverse = np.unique(acts, return_inverse=True)
            cells = np.array([self.discretizer.action(int(a)) for a in unique], dtype=np.int64)  # type: ignore[union-attr]
            return cells[inverse.reshape(-1)]
        space = self.action_space
        assert isinstance(space, spaces.Discrete)
        cells = acts.astype(np.int64) - int(space.start)
        if not np.issubdtype(acts.dtype, np.integer) or np.any(cells < 0) or np.any(cells >= space.n):
            raise ValueError(f"actions outside the action space {space}")
        return cells

    def _cells_to_env_actions(self, cells: np.ndarray) -> np.ndarray:
        """One env action per table column, the sign of a turn drawn from the model's generator."""
        out = np.empty(len(cells), dtype=np.int64)
        for i, cell in enumerate(cells):
            options = np.atleast_1d(np.asarray(self.discretizer.env_actions(int(cell))))  # type: ignore[union-attr]
            out[i] = options[self._rng.integers(len(options))]
        return out

    def q_values(self, observation: Any) -> np.ndarray:
        """The Q row of a state: ``(n_actions,)``, or ``(n, n_actions)`` for a batch.

        Columns are table actions; on ActiveSlam map them to env actions with
        ``model.discretizer.env_actions(column)``.

        :param observation: a state of the table's ``Discrete`` space, or a raw env observation
            (discretised), or a batch of either.
        :return: a copy of the rows.
        """
        states, batched, _ = self._states(observation)
        rows = self.q_table[states].copy()
        return rows if batched else rows[0]

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy action, or ε-greedy (probability ``exploration_rate`` of a uniform action) when not deterministic.

        :param observation: a state, a raw env observation, or a batch of either.
        :param state: unused (no recurrent state); returned as is.
        :param episode_start: unused.
        :param deterministic: greedy when True.
        :return: the action (env actions for raw env observations) and ``state``.
        """
        states, batched, raw = self._states(observation)
        cells = self.q_table[states].argmax(axis=1)
        if not deterministic:
            explore = self._rng.random(len(cells)) < self.exploration_rate
            cells[explore] = self._rng.integers(self.q_table.shape[1], size=int(explore.sum()))
        if raw:
            actions = self._cells_to_env_actions(cells)
        else:
            actions = cells + int(self.action_space.start)  # type: ignore[attr-defined]
        return (actions if batched else actions[0]), state

    # Online learning

    def learn(
        self: SelfTabularQ,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "TabularQ",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTabularQ:
        """Online ε-greedy Q-learning: ``Q(s,a) += α [r + γ max Q(s',·) − Q(s,a)]`` after every env step.

        :param total_timesteps: env steps to train for (summed over vectorised envs).
        :param callback: SB3 callback(s), called after every step; ``on_step`` returning False stops.
        :param log_interval: dump the logs every this many episodes (None: never).
        :param tb_log_name: name of the TensorBoard run.
        :param reset_num_timesteps: restart the step counter (and the env) as SB3 does.
        :param progress_bar: show a progress bar (tqdm and rich).
        :return: the trained model.
        """
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        assert self.env is not None
        callback.on_training_start(locals(), globals())
        callback.on_rollout_start()
        q = self.q_table
        n_actions = q.shape[1]
        while self.num_timesteps < total_timesteps:
            states = self._discrete_states(self._last_obs)
            actions = q[states].argmax(axis=1)
            explore = self._rng.random(len(actions)) < self.exploration_rate
            actions[explore] = self._rng.integers(n_actions, size=int(explore.sum()))
            new_obs, rewards, dones, infos = self.env.step(actions + int(self.action_space.start))  # type: ignore[attr-defined]
            self.num_timesteps += self.env.num_envs
            self._update_info_buffer(infos, dones)
            alpha = self.lr_schedule(self._current_progress_remaining)
            for i in range(self.env.num_envs):
                terminated = bool(dones[i]) and not infos[i].get("TimeLimit.truncated", False)
                target = float(rewards[i])
                if not terminated:
                    next_obs = infos[i]["terminal_observation"] if dones[i] else new_obs[i]
                    target += self.gamma * q[self._discrete_states(next_obs)[0]].max()
                q[states[i], actions[i]] += alpha * (target - q[states[i], actions[i]])
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            callback.update_locals(locals())
            if not callback.on_step():
                break
            for done in dones:
                if done:
                    self._episode_num += 1
                    if log_interval is not None and self._episode_num % log_interval == 0:
                        self.dump_logs()
        callback.on_rollout_end()
        callback.on_training_end()
        return self

    def dump_logs(self) -> None:
        """Write episode statistics, exploration rate and speed to SB3's logger."""
        elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / elapsed)
        self.logger.record("time/episodes", self._episode_num, exclude="tensorboard")
        if self.ep_info_buffer:
            self.logger.record("rollout/ep_rew_mean", safe_mean([ep["r"] for ep in self.ep_info_buffer]))
            self.logger.record("rollout/ep_len_mean", safe_mean([ep["l"] for ep in self.ep_info_buffer]))
        self.logger.record("rollout/exploration_rate", self.exploration_rate)
        self.logger.record("train/learning_rate", self.lr_schedule(self._current_progress_remaining))
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)

    # Offline learning

    def learn_offline(
        self,
        dataset: Any,
        rewards: Any,
        n_sweeps: int = 300,
        min_visits: int = 5,
        learning_rate: float = 1.0,
        tol: float = 1e-9,
        absorbing_reward: float | None = None,
        fill: bool = True,
        reset: bool = True,
    ) -> OfflineReport:
        """Q-learning over logged transitions, then the SGD fill of rarely visited entries (section 4.1).

        Each sweep applies equation (6) to every entry at once, towards the mean TD target of the
        entry's transitions, bootstrapping from the table of the previous sweep; with
        ``learning_rate=1`` a sweep is one step of value iteration on the empirical MDP. The
        bootstrap ``max Q(s', ·)`` only looks at entries with at least ``min_visits`` transitions
        (all entries of a row that has none), so rare and unseen entries cannot inflate it.

        Then an ``SGDRegressor`` over one-hot (state, action) codes is fitted to the immediate
        rewards, and from those coefficients (``coef_init``) to the Q values of the well-visited
        entries; it sets the entries with fewer than ``min_visits`` transitions (to the
        immediate-reward model alone when no entry is well visited).

        :param dataset: an object or mapping with ``observations``, ``actions``,
            ``next_observations`` and ``terminations``, e.g. :class:`sb3_slamirl.data.TransitionDataset`.
            Observations are table states or raw env observations (discretised).
        :param rewards: the reward of each transition, shape ``(N,)`` (the caller's reward:
            Algorithm 2 for the expert, ``w · φ`` for IRL).
        :param n_sweeps: maximum number of sweeps.
        :param min_visits: entries with fewer transitions are rarely visited and filled.
        :param learning_rate: step of each sweep towards the mean TD target, in (0, 1].
        :param tol: stop when no entry changes by more than this in a sweep.
        :param absorbing_reward: how a terminated transition (a failure) is treated. None: it ends
            the return (terminal). A float ``r_abs``: it leads to an absorbing state that pays
            ``r_abs`` at every step, so it bootstraps from ``r_abs / (1 − γ)`` instead of 0.
        :param fill: run the SGD fill.
        :param reset: start from a zero table (False continues from the current one).
        :return: an :class:`OfflineReport`, with the filled entries.
        """
        start = time.perf_counter()
        if n_sweeps < 1 or min_visits < 1:
            raise ValueError(f"n_sweeps and min_visits must be at least 1, got {n_sweeps} and {min_visits}")
        if not 0.0 < learning_rate <= 1.0:
            raise ValueError(f"learning_rate must be in (0, 1], got {learning_rate}")
        fields = transition_fields(dataset)
        obs, next_obs = np.asarray(fields["observations"]), np.asarray(fields["next_observations"])
        if obs.shape != next_obs.shape:
            raise ValueError(f"observations {obs.shape} and next_observations {next_obs.shape} differ in shape")
        both, _, raw = self._states(np.concatenate([obs, next_obs]))
        states, next_states = both[: len(obs)], both[len(obs) :]
        actions = self._actions_to_cells(fields["actions"], raw)
        terminated = np.asarray(fields["terminations"], dtype=bool).reshape(-1)
        n = len(states)
        if not (len(next_states) == len(actions) == len(terminated) == n) or n == 0:
            raise ValueError(
                f"dataset fields disagree in length: {n} observations, {len(next_states)} next observations, "
                f"{len(actions)} actions, {len(terminated)} terminations"
            )
        step_rewards = np.asarray(rewards, dtype=np.float64)
        if step_rewards.shape != (n,):
            raise ValueError(f"expected {n} rewards, one per transition, got shape {np.shape(rewards)}")
        if not np.all(np.isfinite(step_rewards)):
            raise ValueError("rewards contain NaN or inf (check the dataset's features)")
        terminal_value = 0.0
        if absorbing_reward is not None:
            if self.gamma >= 1.0:
                raise ValueError(f"an absorbing failure state needs gamma < 1, got gamma={self.gamma}")
            if not np.isfinite(absorbing_reward):
                raise ValueError(f"absorbing_reward must be finite, got {absorbing_reward}")
            terminal_value = float(absorbing_reward) / (1.0 - self.gamma)

        q = self.q_table
        if reset:
            q[:] = 0.0
        seed = None if self.seed is None else int(self.seed)
        sweeps, max_change, visits, filled = fit_table(
            q,
            states,
            actions,
            next_states,
            terminated,
            step_rewards,
            self.gamma,
            terminal_value,
            n_sweeps,
            min_visits,
            learning_rate,
            tol,
            fill,
            seed,
            # A discretiser may know more about its cells than their row and column (RichDiscretizer).
            getattr(self.discretizer, "cell_features", lambda: None)(),
        )
        report = OfflineReport(n, sweeps, max_change, visits, filled, time.perf_counter() - start)
        if self.verbose >= 1:
            print(
                f"learn_offline: {n} transitions, {sweeps} sweeps (last change {max_change:.2e}), "
                f"{int(filled.sum())} of {q.size} entries filled by SGD, {report.seconds:.3f} s"
            )
        return report

    # Saving and loading

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_rng"]

    def save(
        self,
        path: str | pathlib.Path | Any,
        exclude: Any = None,
        include: Any = None,
    ) -> None:
        """Save the model to a zip file, atomically (a ``.zip`` suffix is added when there is none).

        :param path: file path, or a file-like object.
        :param exclude: extra attributes not to save.
        :param include: attributes to save although excluded by default.
        """
        if not isinstance(path, (str, os.PathLike)):
            super().save(path, exclude, include)
            return
        path = pathlib.Path(path)
        if path.suffix == "":
            path = path.with_suffix(".zip")
        with atomic_path(path) as tmp:
            super().save(tmp, exclude, include)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfTabularQ],
        path: str | pathlib.Path | Any,
        env: GymEnv | None = None,
        device: th.device | str = "cpu",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfTabularQ:
        """Load a model saved by :meth:`save`; a raw ActiveSlam env is wrapped as at construction.

        :param path: the zip file (``.zip`` may be left out), or a file-like object.
        :param env: env to attach, or None for prediction only.
        :param device: torch device.
        :param custom_objects: objects replacing saved ones, as in SB3.
        :param print_system_info: print the saved and current system info.
        :param force_reset: reset the env before the next ``learn``.
        :param kwargs: attributes to override after loading.
        :raises FileNotFoundError: no such file.
        :raises ValueError: the file is not a TabularQ model.
        """
        if isinstance(path, (str, os.PathLike)):
            path = pathlib.Path(path)
            if not path.is_file() and path.suffix == "" and path.with_suffix(".zip").is_file():
                path = path.with_suffix(".zip")
            if not path.is_file():
                raise FileNotFoundError(f"TabularQ model not found: {path}")
        if env is not None:
            env = maybe_make_env(env, 0)
            discretizer = find_discretizer(env)
            if discretizer is not None:
                env = wrap_tabular(env, discretizer)
        try:
            model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        except (zipfile.BadZipFile, ValueError, KeyError, EOFError, RuntimeError, AssertionError) as err:
            raise ValueError(f"TabularQ model {path} is corrupt or not a TabularQ model: {err}") from err
        if not isinstance(model.policy, TabularPolicy):
            raise ValueError(f"{path} holds a {type(model.policy).__name__}, not a TabularPolicy")
        model._rng = np.random.default_rng(model.seed)
        return model
