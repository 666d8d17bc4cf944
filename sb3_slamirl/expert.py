"""``slamirl expert``: the RL expert of the paper, learnt offline with Algorithm 2's reward, and its μ_E.

The expert is ``TabularQ`` learnt by :meth:`~sb3_slamirl.policies.TabularQ.learn_offline` from the
transitions of ``slamirl collect`` with the hand-crafted reward (Algorithm 2), exactly as every
IRL policy is learnt from the same data with ``w · φ``. Every step of that reward is negative, so
with failure as the end of the return a learner prefers to fail early; by default
(``--failure absorbing``) failure leads instead to an absorbing state that keeps paying a failed,
motionless step's reward, which is worse than any surviving step (docs/learners.md). Its feature
expectations μ_E are then
measured with the tracker in the loop, ε-greedy with 95 % exploitation, over episodes that cycle
through the collection's maps (``sb3_slamirl.irl.feature_expectations``, variable horizon).

``--algo dqn`` uses SB3's DQN on the vector observation instead: its replay buffer is filled with
the logged transitions (rewards from Algorithm 2), it takes ``--dqn-gradient-steps`` offline
gradient steps, then optionally ``--dqn-online-steps`` online steps on the env, whose reward is
already Algorithm 2's.

Outputs under ``--out``: ``expert.zip`` (the model, SB3 format), ``mu_expert.json`` (μ_E with its
per-episode figures, seeds and maps), ``offline_report.json`` (which Q entries the SGD fill set),
and with ``--compare-random`` the steps to SLAM failure of the expert and of a random policy
on the same seeds (``survival.json``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from sb3_slamirl.features import expert_reward_from_features
from sb3_slamirl.io import write_json

DEFAULT_DATA = Path("logs/data/random")
DEFAULT_OUT = Path("logs/expert")

ABSORBING_FAILURE_FEATURES = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
"""φ of the absorbing state after a SLAM failure for ``--failure absorbing``: no motion, failed.

``slamirl irl`` uses the same state for its learners and its feature expectations."""

FAILURE_MODELS = ("absorbing", "terminal")
"""How SLAM failure is treated: ``absorbing`` (the default) or ``terminal`` (the end of the return)."""


def resolve_dataset(path: str | Path) -> Path:
    """The Minari dataset folder: ``path`` itself or ``path/dataset`` (a ``slamirl collect`` folder).

    :param path: either folder.
    """
    path = Path(path)
    return path / "dataset" if (path / "dataset").is_dir() else path


def make_env(config: dict[str, Any], map_name: str, **overrides: Any) -> Any:
    """An ActiveSlam env with the image size and dynamics the data was collected with.

    :param config: the collection's ``config.json`` (or defaults when missing).
    :param map_name: the map.
    :param overrides: further ``ActiveSlamEnv`` keyword arguments (e.g. ``recorder``).
    """
    from sb3_slamirl.data.collect import CollectConfig
    from sb3_slamirl.envs import ActiveSlamEnv

    kwargs = CollectConfig().env_kwargs()  # the collection's defaults, where its config is silent
    kwargs.update({key: config[key] for key in kwargs.keys() & config.keys()})
    return ActiveSlamEnv(map_name=map_name, **{**kwargs, **overrides})


def learn_tabular_expert(
    data: Any,
    env: Any,
    gamma: float,
    n_sweeps: int,
    min_visits: int,
    exploration_rate: float,
    failure: str,
    seed: int,
) -> tuple[Any, Any]:
    """TabularQ learnt offline with Algorithm 2's reward.

    :param data: transitions (a :class:`~sb3_slamirl.data.TransitionDataset`).
    :param env: the env the expert acts in (gives the spaces and the Table 1 discretiser).
    :param gamma: discount factor.
    :param n_sweeps: maximum Q-learning sweeps.
    :param min_visits: entries with fewer transitions are filled by SGD.
    :param exploration_rate: ε of the expert's ``predict``.
    :param failure: ``"terminal"`` (failure ends the return) or ``"absorbing"`` (failure leads to an
        absorbing state that keeps paying Algorithm 2's reward of a failed, motionless step).
    :param seed: seed of the model.
    :return: the model and its :class:`~sb3_slamirl.policies.OfflineReport`.
    """
    from sb3_slamirl.policies import TabularQ

    if failure not in FAILURE_MODELS:
        raise ValueError(f"failure must be one of {FAILURE_MODELS}, got {failure!r}")
    model = TabularQ("TabularPolicy", env, gamma=gamma, exploration_rate=exploration_rate, seed=seed)
    absorbing = float(expert_reward_from_features(ABSORBING_FAILURE_FEATURES)) if failure == "absorbing" else None
    report = model.learn_offline(
        data,
        rewards=expert_reward_from_features(data.features),
        n_sweeps=n_sweeps,
        min_visits=min_visits,
        absorbing_reward=absorbing,
    )
    return model, report


def learn_dqn_expert(
    data: Any,
    env: Any,
    gamma: float,
    gradient_steps: int,
    online_steps: int,
    exploration_rate: float,
    seed: int,
) -> Any:
    """SB3 DQN on the vector observation: offline steps on the logged transitions, then online ones.

    :param data: transitions (a :class:`~sb3_slamirl.data.TransitionDataset`).
    :param env: the ActiveSlam env (its reward is Algorithm 2's).
    :param gamma: discount factor.
    :param gradient_steps: offline gradient steps on the logged transitions.
    :param online_steps: env steps of online DQN afterwards (tracker in the loop).
    :param exploration_rate: ε of the final policy's ``predict``.
    :param seed: seed of the model.
    """
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import polyak_update

    model = DQN(
        "MlpPolicy",
        env,
        gamma=gamma,
        buffer_size=len(data) + online_steps + 1,
        learning_starts=0,
        exploration_final_eps=exploration_rate,
        seed=seed,
        device="cpu",
    )
    rewards = expert_reward_from_features(data.features)
    for i in range(len(data)):
        model.replay_buffer.add(
            data.observations[i : i + 1],
            data.next_observations[i : i + 1],
            data.actions[i : i + 1],
            rewards[i : i + 1],
            np.array([data.terminations[i] or data.truncations[i]]),
            [{"TimeLimit.truncated": bool(data.truncations[i] and not data.terminations[i])}],
        )
    model.set_logger(configure(folder=None, format_strings=[]))
    # DQN.train does not refresh the target network (collect_rollouts does): do it here, as its _on_step would.
    interval = max(1, model.target_update_interval // 4)
    for done in range(0, gradient_steps, interval):
        model.train(gradient_steps=min(interval, gradient_steps - done), batch_size=model.batch_size)
        polyak_update(model.q_net.parameters(), model.q_net_target.parameters(), model.tau)
        polyak_update(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)
    if online_steps > 0:
        model.exploration_initial_eps = exploration_rate
        model.learn(online_steps, reset_num_timesteps=False)
    model.exploration_rate = exploration_rate
    return model


def measure(
    model: Any, config: dict[str, Any], maps: list[str], n_episodes: int, gamma: float, seed: int, workers: int = 1
) -> Any:
    """μ of ``model`` over ``n_episodes`` episodes cycling through ``maps``; episode ``e`` uses seed ``seed + e``.

    :param workers: processes running the episodes.
    :return: a :class:`sb3_slamirl.irl.FeatureExpectations` over all episodes, plus the maps and seeds.
    """
    from sb3_slamirl.episodes import EpisodePool, spread
    from sb3_slamirl.irl import FeatureExpectations

    episodes = spread(maps, n_episodes, seed)

    def progress(i: int, part: Any) -> None:
        end = "SLAM failure" if part.terminated[0] else "time limit"
        map_name, episode_seed = episodes[i]
        print(
            f"  {type(model).__name__} seed {episode_seed} on {map_name}: {part.lengths[0]} steps ({end})", flush=True
        )

    with EpisodePool(workers) as pool:
        parts = pool.expectations(model, config, episodes, gamma, on_result=progress)
    return FeatureExpectations.concatenate(parts), [m for m, _ in episodes], [s for _, s in episodes]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl expert``."""
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="collection folder or its Minari dataset")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--algo", choices=("tabular", "dqn"), default="tabular", help="learner")
    parser.add_argument("--gamma", type=float, default=0.9, help="discount factor")
    parser.add_argument("--n-sweeps", type=int, default=300, help="maximum offline Q-learning sweeps (tabular)")
    parser.add_argument("--min-visits", type=int, default=5, help="entries with fewer visits are SGD-filled (tabular)")
    parser.add_argument(
        "--failure",
        choices=FAILURE_MODELS,
        default="absorbing",
        help="SLAM failure ends the return, or leads to an absorbing failed state (tabular)",
    )
    parser.add_argument("--dqn-gradient-steps", type=int, default=10_000, help="offline gradient steps (dqn)")
    parser.add_argument("--dqn-online-steps", type=int, default=0, help="online env steps after them (dqn)")
    parser.add_argument(
        "--exploration-rate", type=float, default=0.05, help="epsilon of the expert (0.05: 95%% greedy)"
    )
    parser.add_argument("--episodes", type=int, default=20, help="episodes measuring mu_E (0: skip)")
    parser.add_argument("--maps", nargs="+", default=None, help="maps of the mu_E episodes (default: the data's)")
    parser.add_argument(
        "--max-steps", type=int, default=None, help="time limit of the mu_E episodes (default: the data's)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the model and of episode 0 of mu_E")
    parser.add_argument("--compare-random", action="store_true", help="also run a random policy on the same seeds")
    parser.add_argument("--workers", type=int, default=1, help="processes running the mu_E episodes")


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl expert``."""
    from sb3_slamirl.data import load_transitions
    from sb3_slamirl.data.collect import collection_config

    start = time.perf_counter()
    dataset_dir = resolve_dataset(args.data)
    data = load_transitions(dataset_dir)
    config = collection_config(dataset_dir)
    maps = args.maps or config.get("maps") or sorted(set(data.episode_maps.tolist()))
    if args.max_steps is not None:
        config = {**config, "max_steps": args.max_steps}
    print(f"{len(data)} transitions in {data.n_episodes} episodes from {dataset_dir}")

    env = make_env(config, maps[0])
    try:
        if args.algo == "tabular":
            model, report = learn_tabular_expert(
                data, env, args.gamma, args.n_sweeps, args.min_visits, args.exploration_rate, args.failure, args.seed
            )
            print(
                f"TabularQ: {report.n_sweeps} sweeps in {report.seconds:.3f} s, "
                f"{int(report.filled.sum())} of {report.filled.size} entries filled by SGD"
            )
            write_json(
                args.out / "offline_report.json",
                {
                    "n_transitions": report.n_transitions,
                    "n_sweeps": report.n_sweeps,
                    "max_change": report.max_change,
                    "seconds": report.seconds,
                    "failure": args.failure,
                    "filled_entries": report.filled_entries,
                    "visits": report.visits,
                },
            )
        else:
            model = learn_dqn_expert(
                data,
                env,
                args.gamma,
                args.dqn_gradient_steps,
                args.dqn_online_steps,
                args.exploration_rate,
                args.seed,
            )
    finally:
        env.close()
    args.out.mkdir(parents=True, exist_ok=True)
    model_path = args.out / "expert.zip"
    if args.algo == "tabular":
        model.save(model_path)
    else:
        from sb3_slamirl.io import atomic_path

        with atomic_path(model_path) as tmp:
            model.save(tmp)
    print(f"expert model -> {model_path}")

    if args.episodes > 0:
        mu, episode_maps, seeds = measure(model, config, maps, args.episodes, args.gamma, args.seed, args.workers)
        write_json(
            args.out / "mu_expert.json",
            {
                **mu.to_dict(),
                "gamma": args.gamma,
                "algo": args.algo,
                # the DQN expert's buffer ends the return at failure; slamirl irl learns with the same model
                "failure": args.failure if args.algo == "tabular" else "terminal",
                "maps": episode_maps,
                "seeds": seeds,
            },
        )
        print(f"mu_E = {np.round(mu.mu, 4).tolist()}; median steps to failure {np.median(mu.lengths):.1f}")
        if args.compare_random:
            from sb3_slamirl.irl import RandomPolicy

            probe = make_env(config, maps[0])
            random_policy = RandomPolicy(probe.observation_space, probe.action_space, seed=args.seed)
            probe.close()
            mu_random, _, _ = measure(random_policy, config, maps, args.episodes, args.gamma, args.seed, args.workers)
            survival = {
                "seeds": seeds,
                "maps": episode_maps,
                "expert_lengths": mu.lengths,
                "expert_terminated": mu.terminated,
                "random_lengths": mu_random.lengths,
                "random_terminated": mu_random.terminated,
                "expert_median": float(np.median(mu.lengths)),
                "random_median": float(np.median(mu_random.lengths)),
            }
            write_json(args.out / "survival.json", survival)
            print(
                f"median steps to SLAM failure over seeds {seeds[0]}..{seeds[-1]}: "
                f"expert {survival['expert_median']:.1f}, random {survival['random_median']:.1f}"
            )
    print(f"done in {time.perf_counter() - start:.1f} s -> {args.out}")
    return 0
