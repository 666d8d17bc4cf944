"""Benchmark: EpisodePool work on Ray actors, at 1 and 2 workers, against the process pool, in one run.

Each backend and worker count plays the same seeded episodes twice on one pool: the cold pass pays
what a stage pays once (workers starting, each building its envs), the warm pass only what every
episode pays (dispatch, shipping arguments and results). The script checks that every pass gives the
same episode lengths, then prints the times and Ray's ratios to the process pool. Starting the local
Ray instance is timed apart: a run pays it once, whatever the number of stages. Other load on the
machine slows both backends, so the load average is printed too.

    python scripts/bench_ray.py                   # 8 episodes of up to 10 steps at 320x240
    python scripts/bench_ray.py --episodes 4 --max-steps 5
"""

from __future__ import annotations

import argparse
import os
import time

from bench_episodes import GentlePolicy

from sb3_slamirl.backends import BackendSettings, use_backend
from sb3_slamirl.envs import ActiveSlamEnv, make_env
from sb3_slamirl.episodes import EpisodePool, spread
from sb3_slamirl.irl import pool_expectations


def passes(workers: int, policy: GentlePolicy, config: dict, episodes: list) -> tuple[float, float, list[int]]:
    """Seconds of the cold pass (pool start included) and of the warm pass, and the episode lengths."""
    start = time.perf_counter()
    with EpisodePool(workers, env_factory=make_env) as pool:
        cold = [int(p.lengths[0]) for p in pool_expectations(pool, policy, config, episodes, gamma=0.9)]
        middle = time.perf_counter()
        warm = [int(p.lengths[0]) for p in pool_expectations(pool, policy, config, episodes, gamma=0.9)]
        end = time.perf_counter()
    if cold != warm:
        raise SystemExit(f"a warm pool changed the episodes: {cold}, then {warm}")
    return middle - start, end - middle, cold


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=8, help="episodes per pass")
    parser.add_argument("--max-steps", type=int, default=10, help="step cap per episode")
    parser.add_argument("--width", type=int, default=320, help="image width")
    parser.add_argument("--height", type=int, default=240, help="image height")
    args = parser.parse_args()

    config = {"width": args.width, "height": args.height, "max_steps": args.max_steps}
    probe = ActiveSlamEnv("map1", width=64, height=48)
    policy = GentlePolicy(probe.observation_space, probe.action_space, seed=0)
    probe.close()
    episodes = spread(["map1", "map2", "map3", "map4"], args.episodes, seed=0)
    times: dict[tuple[str, int], tuple[float, float]] = {}
    lengths: dict[tuple[str, int], list[int]] = {}
    for workers in (1, 2):
        *times[("process", workers)], lengths[("process", workers)] = passes(workers, policy, config, episodes)
    start = time.perf_counter()
    with use_backend(BackendSettings("ray"), workers=2):
        ray_start = time.perf_counter() - start
        for workers in (1, 2):
            *times[("ray", workers)], lengths[("ray", workers)] = passes(workers, policy, config, episodes)
    if len({tuple(v) for v in lengths.values()}) != 1:
        raise SystemExit(f"the backends changed the episodes: {lengths}")
    steps = sum(lengths[("process", 1)])
    print(f"{args.episodes} episodes, {steps} steps at {args.width}x{args.height} (lengths {lengths[('process', 1)]})")
    print(f"local Ray start (ray.init, 2 CPUs): {ray_start:.1f} s, once per run")
    print("backend  workers  cold pass (s)  warm pass (s)  warm steps/s")
    for (backend, workers), (cold, warm) in times.items():
        print(f"{backend:<8} {workers:>7}  {cold:>13.1f}  {warm:>13.1f}  {steps / warm:>12.2f}")
    for workers in (1, 2):
        (p_cold, p_warm), (r_cold, r_warm) = times[("process", workers)], times[("ray", workers)]
        print(f"ray / process at {workers} worker(s): cold {r_cold / p_cold:.2f}x, warm {r_warm / p_warm:.2f}x")
    print(
        f"speed-up of 2 workers over 1 (warm): process {times[('process', 1)][1] / times[('process', 2)][1]:.2f}x, "
        f"ray {times[('ray', 1)][1] / times[('ray', 2)][1]:.2f}x; load average {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
