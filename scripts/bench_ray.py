"""Benchmark: EpisodePool work on Ray actors, at 1 and 2 workers, against the process pool, in one run.

Four pools are open at once: the process backend and the ray backend, each at 1 and 2 workers
(1 process worker runs the episodes in this process). Each plays the same seeded episodes: first a
cold pass, which pays what a stage pays once (workers starting, each building its envs), then
warm passes, which pay only what every episode pays (dispatch, shipping arguments and results).
The warm passes go round the pools in turn, several rounds, and the fastest of each pool counts,
so that other load on the machine, which comes and goes, weighs on every pool alike. The script
checks that every pass gives the same episode lengths, then prints the times and Ray's ratios to
the process pool. Starting the local Ray instance, once per run whatever the number of stages, and
Ray's actors, once per stage, are timed apart.

    python scripts/bench_ray.py                    # 4 episodes of up to 10 steps at 320x240, 3 rounds
    python scripts/bench_ray.py --episodes 8 --rounds 5
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time

from bench_episodes import gentle_workload, timed_pass

from sb3_slamirl.backends import BackendSettings, use_backend
from sb3_slamirl.envs import make_env
from sb3_slamirl.episodes import EpisodePool

POOLS = (("process", 1), ("process", 2), ("ray", 1), ("ray", 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=4, help="episodes per pass")
    parser.add_argument("--max-steps", type=int, default=10, help="step cap per episode")
    parser.add_argument("--rounds", type=int, default=3, help="warm passes per pool")
    parser.add_argument("--width", type=int, default=320, help="image width")
    parser.add_argument("--height", type=int, default=240, help="image height")
    args = parser.parse_args()

    config = {"width": args.width, "height": args.height, "max_steps": args.max_steps}
    policy, episodes = gentle_workload(args.episodes)
    cold: dict[tuple[str, int], float] = {}
    warm: dict[tuple[str, int], list[float]] = {key: [] for key in POOLS}
    actors_up: dict[int, float] = {}
    lengths: set[tuple[int, ...]] = set()
    start = time.perf_counter()
    # One CPU per actor of the two ray pools: 1 + 2.
    with use_backend(BackendSettings("ray"), workers=3), contextlib.ExitStack() as stack:
        ray_start = time.perf_counter() - start
        pools = {}
        for backend, workers in POOLS:
            t0 = time.perf_counter()
            pools[(backend, workers)] = pool = stack.enter_context(
                EpisodePool(workers, env_factory=make_env, backend=BackendSettings(backend))
            )
            if backend == "ray":
                pool.backend.worker_pids()  # every actor up
                actors_up[workers] = time.perf_counter() - t0
            _, played = timed_pass(pool, policy, config, episodes)
            cold[(backend, workers)] = time.perf_counter() - t0
            lengths.add(tuple(played))
        for _ in range(args.rounds):
            for key, pool in pools.items():
                seconds, played = timed_pass(pool, policy, config, episodes)
                warm[key].append(seconds)
                lengths.add(tuple(played))
    if len(lengths) != 1:
        raise SystemExit(f"the backends or a warm pool changed the episodes: {sorted(lengths)}")
    steps = sum(next(iter(lengths)))
    print(f"{args.episodes} episodes, {steps} steps at {args.width}x{args.height}, {args.rounds} warm rounds")
    print(
        f"local Ray start (ray.init): {ray_start:.1f} s, once per run; actors up, once per stage: "
        f"{actors_up[1]:.1f} s for 1, {actors_up[2]:.1f} s for 2"
    )
    print("backend  workers  cold pass (s)  best warm pass (s)  warm steps/s  all warm passes (s)")
    for key in POOLS:
        best = min(warm[key])
        passes = ", ".join(f"{s:.1f}" for s in warm[key])
        print(f"{key[0]:<8} {key[1]:>7}  {cold[key]:>13.1f}  {best:>18.1f}  {steps / best:>12.2f}  {passes}")
    for workers in (1, 2):
        p, r = ("process", workers), ("ray", workers)
        print(
            f"ray / process at {workers} worker(s): cold {cold[r] / cold[p]:.2f}x, "
            f"best warm {min(warm[r]) / min(warm[p]):.2f}x"
        )
    speed_up = {backend: min(warm[(backend, 1)]) / min(warm[(backend, 2)]) for backend in ("process", "ray")}
    print(
        f"speed-up of 2 workers over 1 (best warm): process {speed_up['process']:.2f}x, ray {speed_up['ray']:.2f}x; "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"
    )


if __name__ == "__main__":
    main()
