"""Benchmark of the IRL weight step and of whole IRL runs; prints figures.

1. One max-margin QP solve (cvxpy, CLARABEL) at 5 features and 50 policies: target ≤ 50 ms. Also
   the infeasible case (QP, then the 'max t' fallback) and the projection step.
2. A whole IRL run at default settings (``IRLConfig()``: 20 episodes per μ, 20 held-out episodes)
   on the feature gridworld, offline TabularQ learner: wall time and iterations (the paper: 6–7 on
   ActiveSlam).
3. When ``slamirl irl`` has run, its ``summary.json``: the same figures on ActiveSlam.

    python scripts/bench_irl.py [--repeats 30] [--irl-summary logs/irl/summary.json]
"""

from __future__ import annotations

import argparse
import time
import warnings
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
    max_margin_step,
    projection_step,
)


def episode_mus(rng: np.random.Generator, n: int, gamma: float, p: np.ndarray) -> np.ndarray:
    """μ of ``n`` synthetic policies: discounted sums of random [0,1]^5 features over random horizons."""
    mus = []
    for _ in range(n):
        length = int(rng.integers(5, 60))
        phi = (rng.random((length, 5)) < p).astype(float) * rng.random((length, 5))
        mus.append((gamma ** np.arange(length)) @ phi)
    return np.array(mus)


def timed(fn, repeats: int) -> tuple[float, float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e3, float(np.max(times)) * 1e3, result


def bench_solvers(repeats: int) -> None:
    rng = np.random.default_rng(0)
    policies = episode_mus(rng, 50, 0.9, np.array([0.5, 0.5, 0.8, 0.6, 0.1]))
    expert = policies.mean(axis=0) * np.array([0.2, 1.8, 0.3, 2.0, 0.0])  # forward, low Δθ, high ΔFOV, no failure
    max_margin_step(expert, policies)  # warm cvxpy's caches once
    median, worst, result = timed(lambda: max_margin_step(expert, policies), repeats)
    print(f"max_margin_step, 5 features x 50 policies ({result.method}): median {median:.1f} ms, max {worst:.1f} ms")
    print(f"  target <= 50 ms: {'met' if median <= 50 else 'MISSED'}")

    inside = policies[:10].mean(axis=0) * 1.5  # a scaled hull point: no separating hyperplane through 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        median, worst, result = timed(lambda: max_margin_step(inside, policies), repeats)
    print(f"max_margin_step, infeasible QP -> {result.method} fallback: median {median:.1f} ms, max {worst:.1f} ms")
    median, worst, _ = timed(lambda: projection_step(expert, policies), repeats)
    print(f"projection_step, 5 features x 50 policies: median {median:.2f} ms, max {worst:.2f} ms")


def bench_gridworld_run() -> None:
    env = FeatureGridWorld()
    config = IRLConfig()
    data = collect_random_transitions(FeatureGridWorld(), 3000, seed=0)
    learner = OfflineTabularLearner(env, data, gamma=config.gamma)
    expert = learner.learn(FeatureGridWorld.TRUE_WEIGHTS, seed=0)
    mu_expert = feature_expectations(env, expert, config.n_episodes, config.gamma, seed=12345)
    for method in ("max_margin", "projection"):
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result = MaxMarginIRL(learner, env, mu_expert, IRLConfig(method=method)).run()
        seconds = time.perf_counter() - start
        distance = result.best.evaluation["mu_distance"] / np.linalg.norm(mu_expert.mu)
        print(
            f"gridworld IRL, default settings, {method}: {result.n_iterations} iterations ({result.stop_reason}), "
            f"{seconds:.1f} s wall; best iteration {result.best.iteration}, held-out |mu - mu_E| / |mu_E| = "
            f"{distance:.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=30, help="solves per timing")
    parser.add_argument("--irl-summary", type=Path, default=Path("logs/irl/summary.json"), help="slamirl irl's summary")
    args = parser.parse_args()

    bench_solvers(args.repeats)
    bench_gridworld_run()
    if args.irl_summary.is_file():
        summary = read_json(args.irl_summary, "slamirl irl summary")
        print(
            f"ActiveSlam IRL ({args.irl_summary}): {summary['iterations']} iterations ({summary['stop_reason']}), "
            f"{summary['wall_seconds']:.0f} s wall"
        )
    else:
        print(f"ActiveSlam IRL: no {args.irl_summary} yet (run slamirl irl)")


if __name__ == "__main__":
    main()
