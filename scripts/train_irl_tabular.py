"""Offline max-margin IRL with TabularQ: the paper's Algorithm 1, top to bottom.

Each iteration learns TabularQ offline from logged random-policy transitions for the reward w·φ,
measures the policy's feature expectations μ (ε-greedy, 95 % exploitation) and re-solves the
max-margin QP for w. Copy it and swap the env, the data or the learner.

    python scripts/train_irl_tabular.py --env gridworld                    # seconds
    python scripts/train_irl_tabular.py --env activeslam --data logs/data/random --expert logs/expert
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from sb3_slamirl.envs.gridworld import FeatureGridWorld
from sb3_slamirl.io import read_json
from sb3_slamirl.irl import (
    IRLConfig,
    MaxMarginIRL,
    OfflineTabularLearner,
    collect_random_transitions,
    feature_expectations,
)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", choices=("gridworld", "activeslam"), default="gridworld", help="the environment")
    parser.add_argument("--out", type=Path, default=Path("logs/irl_tabular"), help="checkpoint and models")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument("--method", choices=("max_margin", "projection"), default="max_margin", help="weight step")
    parser.add_argument("--gamma", type=float, default=0.9, help="discount factor (activeslam: mu_E's)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per mu estimate")
    parser.add_argument("--eval-episodes", type=int, default=20, help="held-out episodes per policy")
    parser.add_argument("--max-iterations", type=int, default=15, help="most policies after the random one")
    parser.add_argument("--epsilon", type=float, default=0.05, help="epsilon of the stop tests")
    parser.add_argument("--seed", type=int, default=0, help="base seed")
    parser.add_argument("--transitions", type=int, default=3000, help="random transitions to log (gridworld)")
    parser.add_argument("--data", type=Path, default=Path("logs/data/random"), help="collection (activeslam)")
    parser.add_argument("--expert", type=Path, default=Path("logs/expert"), help="slamirl expert's folder (activeslam)")
    parser.add_argument("--map", default="map1", help="map of the mu episodes (activeslam)")
    parser.add_argument("--width", type=int, default=320, help="image width (activeslam)")
    parser.add_argument("--height", type=int, default=240, help="image height (activeslam)")
    parser.add_argument("--max-steps", type=int, default=200, help="episode limit (activeslam)")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    start = time.perf_counter()

    # 1. The env, logged random-policy transitions, and the expert's feature expectations μ_E.
    if args.env == "gridworld":
        gamma = args.gamma
        env = FeatureGridWorld()
        data = collect_random_transitions(FeatureGridWorld(), args.transitions, seed=args.seed)
        # the gridworld's expert is optimal for its known true reward, learnt from the same data
        expert = OfflineTabularLearner(env, data, gamma=gamma).learn(FeatureGridWorld.TRUE_WEIGHTS, seed=args.seed)
        mu_expert = feature_expectations(env, expert, args.episodes, gamma, seed=args.seed).mu
    else:
        from sb3_slamirl.artifacts import resolve_dataset
        from sb3_slamirl.data import load_transitions
        from sb3_slamirl.envs import ActiveSlamEnv

        expert_file = read_json(args.expert / "mu_expert.json", "expert feature expectations (run slamirl expert)")
        mu_expert, gamma = np.asarray(expert_file["mu"]), float(expert_file["gamma"])
        env = ActiveSlamEnv(
            map_name=args.map, width=args.width, height=args.height, max_steps=args.max_steps, render_mode=None
        )
        data = load_transitions(resolve_dataset(args.data))

    # 2. The learner: a fresh TabularQ learnt offline from the logged data for each new w.
    learner = OfflineTabularLearner(env, data, gamma=gamma, exploration_rate=0.05)
    print(f"mu_E = {np.round(mu_expert, 3).tolist()}; {len(learner.features)} logged transitions")

    # 3. Algorithm 1: alternate the max-margin QP and the learner until the stop tests hold.
    config = IRLConfig(
        gamma=gamma,
        n_episodes=args.episodes,
        n_eval_episodes=args.eval_episodes,
        max_iterations=args.max_iterations,
        epsilon=args.epsilon,
        method=args.method,
        seed=args.seed,
        select_by="mu_distance" if args.env == "gridworld" else "mean_length",
    )

    def show(record):
        weights = "random policy" if record.weights is None else f"w = {np.round(record.weights, 3).tolist()}"
        print(f"iteration {record.iteration}: {weights}, mu = {np.round(record.mu, 3).tolist()}")

    irl = MaxMarginIRL(learner, env, mu_expert, config, run_dir=args.out, on_iteration=show)
    result = irl.run(resume=args.resume)

    # 4. The result: why it stopped, and the weights of the best iteration.
    print(
        f"stopped ({result.stop_reason}) after {result.n_iterations} iterations in {time.perf_counter() - start:.1f} s"
    )
    if result.best is not None:
        names = env.unwrapped.feature_names
        best = dict(zip(names, np.round(result.best.weights, 4).tolist()))
        print(f"best iteration {result.best.iteration} ({config.select_by}): {best}")
        print(f"its model: {args.out / result.best.model_path}")


if __name__ == "__main__":
    main()
