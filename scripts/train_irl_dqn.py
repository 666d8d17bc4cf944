"""IRL inside one DQN run: LinearRewardWrapper + IRLCallback, with TensorBoard logs, top to bottom.

The training env's reward is w·φ (``LinearRewardWrapper``). Every ``--update-every`` steps the
callback measures the current policy's feature expectations μ on a separate evaluation env,
re-solves the max-margin QP for w against the expert's μ_E, pushes w into the training env and
relabels DQN's replay buffer; it stops training once the margin is below ε. The weights and the
margin are logged as ``irl/w_<feature>`` and ``irl/margin``:

    python scripts/train_irl_dqn.py --env activeslam --expert logs/expert     # tracker in the loop: slow
    python scripts/train_irl_dqn.py --env gridworld                            # a minute
    tensorboard --logdir logs/irl_dqn
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.logger import configure

from sb3_slamirl.envs.gridworld import FeatureGridWorld
from sb3_slamirl.io import atomic_path, read_json
from sb3_slamirl.irl import (
    IRLCallback,
    LinearRewardWrapper,
    OfflineTabularLearner,
    collect_random_transitions,
    feature_expectations,
)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", choices=("gridworld", "activeslam"), default="activeslam", help="the environment")
    parser.add_argument("--log-dir", type=Path, default=Path("logs/irl_dqn"), help="TensorBoard/CSV logs and model")
    parser.add_argument("--timesteps", type=int, default=50_000, help="total DQN env steps")
    parser.add_argument("--update-every", type=int, default=5_000, help="env steps between IRL weight updates")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per mu estimate")
    parser.add_argument("--method", choices=("max_margin", "projection"), default="max_margin", help="weight step")
    parser.add_argument("--epsilon", type=float, default=0.05, help="stop when the margin is at most this")
    parser.add_argument("--gamma", type=float, default=0.9, help="discount factor (activeslam: mu_E's)")
    parser.add_argument("--learning-starts", type=int, default=1_000, help="DQN steps before learning")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (small networks: 1 is fastest)")
    parser.add_argument("--seed", type=int, default=0, help="seed")
    parser.add_argument("--expert", type=Path, default=Path("logs/expert"), help="slamirl expert's folder (activeslam)")
    parser.add_argument("--map", default="map1", help="map (activeslam)")
    parser.add_argument("--width", type=int, default=320, help="image width (activeslam)")
    parser.add_argument("--height", type=int, default=240, help="image height (activeslam)")
    parser.add_argument("--max-steps", type=int, default=200, help="episode limit (activeslam)")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    torch.set_num_threads(args.threads)
    start = time.perf_counter()

    # 1. Two copies of the env (training, and measuring μ), and the expert's μ_E.
    if args.env == "gridworld":
        gamma = args.gamma

        def make_env():
            return FeatureGridWorld(max_steps=30)

        # the gridworld's expert is optimal for its known true reward: TabularQ learnt from random transitions
        data = collect_random_transitions(make_env(), 3000, seed=args.seed)
        expert = OfflineTabularLearner(make_env(), data, gamma=gamma).learn(FeatureGridWorld.TRUE_WEIGHTS, args.seed)
        mu_expert = feature_expectations(make_env(), expert, args.episodes, gamma, seed=args.seed).mu
    else:
        from sb3_slamirl.envs import ActiveSlamEnv

        expert_file = read_json(args.expert / "mu_expert.json", "expert feature expectations (run slamirl expert)")
        mu_expert, gamma = np.asarray(expert_file["mu"]), float(expert_file["gamma"])

        def make_env():
            return ActiveSlamEnv(
                map_name=args.map, width=args.width, height=args.height, max_steps=args.max_steps, render_mode=None
            )

    print(f"mu_E = {np.round(mu_expert, 3).tolist()}")

    # 2. The training env's reward is w·φ; the callback sets w before the first step.
    train_env = LinearRewardWrapper(make_env(), np.zeros(len(mu_expert)))
    eval_env = make_env()

    # 3. DQN with SB3's logger: stdout, CSV and (when installed) TensorBoard under --log-dir.
    model = DQN(
        "MlpPolicy",
        train_env,
        gamma=gamma,
        learning_starts=args.learning_starts,
        exploration_fraction=0.3,
        exploration_final_eps=0.05,  # 95 % exploitation, as the paper's policies
        seed=args.seed,
        device="cpu",
    )
    formats = ["stdout", "csv"] + (["tensorboard"] if importlib.util.find_spec("tensorboard") else [])
    model.set_logger(configure(str(args.log_dir), formats))

    # 4. The IRL callback: μ every --update-every steps, new w, stop when converged; it keeps the
    #    policy whose μ came nearest μ_E (log_dir/best_model.zip) and puts it back at the end.
    callback = IRLCallback(
        mu_expert,
        eval_env,
        update_every=args.update_every,
        n_episodes=args.episodes,
        gamma=gamma,
        method=args.method,
        epsilon=args.epsilon,
        seed=args.seed,
        best_model_save_path=args.log_dir,
        verbose=1,
    )
    model.learn(total_timesteps=args.timesteps, callback=callback)

    # 5. The result: the weights and the best policy (restored into model).
    with atomic_path(args.log_dir / "model.zip") as tmp:
        model.save(tmp)
    names = train_env.feature_names or tuple(range(len(mu_expert)))
    print(
        f"{len(callback.history)} weight updates in {time.perf_counter() - start:.1f} s; stop: {callback.stop_reason}"
    )
    if callback.best is not None:
        best = callback.best
        print(f"best policy: measured at {best['timesteps']} steps, |mu - mu_E| = {best['mu_distance']:.4f}")
    if callback.weights is not None:
        print(f"final weights: {dict(zip(names, np.round(callback.weights, 4).tolist()))}")
    print(f"logs and model in {args.log_dir}")


if __name__ == "__main__":
    main()
