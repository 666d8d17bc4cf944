"""Benchmark: resident memory (RSS) of one env over many episodes, on a fixed map and on ``random``.

A fixed map is built once; the ``random`` map builds a new pybullet scene at every reset. pybullet
never frees the vertices of a visual shape, not on ``removeBody``, ``resetSimulation`` or even
``disconnect``, so ``CameraWorld`` reuses its shapes, and ``random`` maps are made of a finite set
of pieces (``MapSpec.tiled``): once those exist, a new map costs no memory. RSS still swings with
the map on show (its bodies' render data), so this prints RSS every ``--every`` episodes and, per map
(each in a fresh process), its start (after ``--warmup`` episodes), end, growth per episode and the
range of the printed samples.

    python scripts/bench_memory.py                        # 200 episodes per map, 160x120, 2 steps each
    python scripts/bench_memory.py --episodes 40 --maps random
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

from sb3_slamirl.envs import make_env
from sb3_slamirl.errors import TrackerInitError


def rss_mb() -> float:
    """This process's resident set size, MiB (Linux ``/proc``)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS line in /proc/self/status")


def episodes_rss(
    map_name: str, episodes: int, warmup: int, every: int, settings: dict
) -> tuple[float, float, list[float]]:
    """Run ``episodes`` seeded random-policy episodes on one env; RSS after ``warmup`` of them and at the end.

    :param map_name: a built-in map name.
    :param episodes: episodes to run after the warm-up.
    :param warmup: episodes run first, so that lazily allocated buffers (textures, tracker) are in place.
    :param every: print RSS every this many episodes.
    :param settings: env settings, as a collection's ``config.json``.
    :return: RSS in MiB after the warm-up, at the end, and every ``every`` episodes.
    """
    env = make_env(map_name, settings)
    env.action_space.seed(0)
    start, samples = rss_mb(), []
    for episode in range(warmup + episodes):
        if episode == warmup:
            start = rss_mb()
        try:
            env.reset(seed=episode)
        except TrackerInitError:
            pass  # the maps were built all the same: that is what this measures
        else:
            done = False
            while not done:
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                done = terminated or truncated
        if episode >= warmup and (episode - warmup + 1) % every == 0:
            samples.append(rss_mb())
            print(f"  {map_name} episode {episode - warmup + 1:4d}: RSS {samples[-1]:7.1f} MiB", flush=True)
    end = rss_mb()  # before closing: closing frees the scene, not what pybullet keeps
    env.close()
    return start, end, samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=200, help="measured episodes per map")
    parser.add_argument("--warmup", type=int, default=10, help="episodes before the first measurement")
    parser.add_argument("--every", type=int, default=25, help="print RSS every this many episodes")
    parser.add_argument("--max-steps", type=int, default=2, help="step cap per episode")
    parser.add_argument("--width", type=int, default=160, help="image width")
    parser.add_argument("--height", type=int, default=120, help="image height")
    parser.add_argument("--maps", nargs="+", default=["map1", "random"], help="maps to measure, in turn")
    args = parser.parse_args()

    settings = {"width": args.width, "height": args.height, "max_steps": args.max_steps}
    results = []
    for map_name in args.maps:
        began = time.perf_counter()
        # A fresh process per map, so that one map's figures do not start from what another left.
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as process:
            job = process.submit(episodes_rss, map_name, args.episodes, args.warmup, args.every, settings)
            start, end, samples = job.result()
        results.append((map_name, start, end, samples or [end], time.perf_counter() - began))
    print(
        f"{args.episodes} episodes per map after {args.warmup} of warm-up, {args.width}x{args.height}, "
        f"at most {args.max_steps} steps each"
    )
    for map_name, start, end, samples, seconds in results:
        per_episode = (end - start) / args.episodes
        print(
            f"{map_name:>8}: RSS {start:.1f} -> {end:.1f} MiB, {per_episode:+.3f} MiB per episode, "
            f"{min(samples):.1f}-{max(samples):.1f} MiB on the way ({seconds:.0f} s)"
        )


if __name__ == "__main__":
    main()
