"""Benchmark of ActiveSlamEnv: render cost, MDP step cost against its render-plus-tracking floor, and
SubprocVecEnv scaling.

The floor is the time the step spends inside ``CameraWorld.render`` and ``MonocularTracker.track``,
timed around those calls within the very same steps, so load from other processes hits both alike.
The ratio ``step / floor`` is what the env itself adds (target ≤ 1.3). Scaling compares steps/s of
one and two ``SubprocVecEnv`` workers (target ≥ 1.8× on 2 free cores; other load on the machine
lowers it, so the load average is printed too).

    python scripts/bench_env.py                      # 320x240, map1, 4 frames per step
    python scripts/bench_env.py --width 160 --height 120 --steps 60
"""

from __future__ import annotations

import argparse
import functools
import os
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from stable_baselines3.common.vec_env import SubprocVecEnv

from sb3_slamirl.envs import ActiveSlamEnv, encode_action

CAREFUL_TURNS_DEG = (-3.0, -1.5, 0.0, 1.5, 3.0)
"""Gentle turns, so tracking survives and resets stay rare."""


def careful_action(rng: np.random.Generator, step: int) -> int:
    """Alternate forward and backward every other step with a gentle random turn.

    :param rng: source of the turn.
    :param step: step index, sets the direction.
    """
    return encode_action(1 if step % 4 < 2 else -1, float(rng.choice(CAREFUL_TURNS_DEG)))


def timed(fn: Callable[..., Any], totals: dict[str, float], key: str) -> Callable[..., Any]:
    """``fn`` wrapped to add its wall time to ``totals[key]``."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    return wrapper


def bench_single(env_kwargs: dict[str, Any], steps: int, seed: int) -> None:
    env = ActiveSlamEnv(**env_kwargs)
    totals = {"render": 0.0, "track": 0.0}
    env.world.render = timed(env.world.render, totals, "render")
    env.tracker.track = timed(env.tracker.track, totals, "track")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    step_time, done_steps, resets = 0.0, 0, 0
    totals.update(render=0.0, track=0.0)
    while done_steps < steps:
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(careful_action(rng, done_steps))
        step_time += time.perf_counter() - start
        done_steps += 1
        if terminated or truncated:
            # Resets are not steps: keep their render and tracking out of the floor.
            floor = dict(totals)
            env.reset()
            totals.update(floor)
            resets += 1
    frames = steps * env.frames_per_step
    floor = totals["render"] + totals["track"]
    w, h = env_kwargs["width"], env_kwargs["height"]
    print(f"map {env_kwargs['map_name']}, {w}x{h}, {env_kwargs['frames_per_step']} frames/step, {steps} steps")
    print(f"  render ms/frame        {1000 * totals['render'] / frames:8.1f}")
    print(f"  tracking ms/frame      {1000 * totals['track'] / frames:8.1f}")
    print(f"  MDP step ms            {1000 * step_time / steps:8.1f}   ({resets} resets on LOST, not timed)")
    print(f"  render+tracking floor  {1000 * floor / steps:8.1f} ms/step")
    print(f"  step / floor           {step_time / floor:8.3f}   (target <= 1.3)")
    env.close()


def steps_to_lost(env_kwargs: dict[str, Any], policy: str, episodes: int, max_steps: int, seed: int) -> list[int]:
    """Steps of each episode until LOST (``max_steps`` when it survived, i.e. was truncated).

    :param env_kwargs: ActiveSlamEnv keyword arguments.
    :param policy: ``"random"`` (uniform over the 74 actions) or ``"careful"`` (forward, turns of at most 3°;
        pass a short ``step_length`` in ``env_kwargs`` for slow motion).
    :param episodes: episodes to run, seeds ``seed, seed + 1, ...``.
    :param max_steps: step cap of an episode.
    :param seed: first seed.
    """
    env = ActiveSlamEnv(**env_kwargs, max_steps=max_steps)
    lengths = []
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        rng = np.random.default_rng(seed + episode)
        steps, done = 0, False
        while steps < max_steps and not done:
            if policy == "random":
                action = int(rng.integers(74))
            else:
                action = encode_action(1, float(rng.choice(CAREFUL_TURNS_DEG)))
            _, _, terminated, truncated, _ = env.step(action)
            steps += 1
            done = terminated or truncated
        lengths.append(steps)
    env.close()
    return lengths


def _make(env_kwargs: dict[str, Any]) -> ActiveSlamEnv:
    cv2.setNumThreads(1)
    return ActiveSlamEnv(**env_kwargs)


def steps_per_second(env_kwargs: dict[str, Any], n_envs: int, steps: int, seed: int) -> float:
    """Steps/s (all workers together, auto-resets included) of ``n_envs`` SubprocVecEnv workers.

    :param env_kwargs: ActiveSlamEnv keyword arguments.
    :param n_envs: workers.
    :param steps: vectorised steps to time (each advances every worker).
    :param seed: seed of the envs and actions.
    """
    vec = SubprocVecEnv([functools.partial(_make, env_kwargs)] * n_envs, start_method="fork")
    vec.seed(seed)
    vec.reset()
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    for i in range(steps):
        vec.step(np.array([careful_action(rng, i) for _ in range(n_envs)]))
    elapsed = time.perf_counter() - start
    vec.close()
    return n_envs * steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default="map1")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--frames-per-step", type=int, default=4)
    parser.add_argument("--steps", type=int, default=40, help="MDP steps timed in the single-env part")
    parser.add_argument("--vec-steps", type=int, default=20, help="vectorised steps timed per worker count")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--survival",
        type=int,
        default=0,
        metavar="EPISODES",
        help="instead: median steps to LOST of random 1 m steps and slow careful steps on map1, map3 and map4",
    )
    parser.add_argument("--max-steps", type=int, default=50, help="step cap of the --survival episodes")
    parser.add_argument("--careful-step", type=float, default=0.25, help="step length of the careful policy, m")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    env_kwargs = {
        "map_name": args.map,
        "width": args.width,
        "height": args.height,
        "frames_per_step": args.frames_per_step,
    }
    if args.survival:
        for map_name in ("map1", "map3", "map4"):
            for policy in ("random", "careful"):
                kwargs = {**env_kwargs, "map_name": map_name}
                if policy == "careful":
                    kwargs["step_length"] = args.careful_step
                lengths = steps_to_lost(kwargs, policy, args.survival, args.max_steps, args.seed)
                survived = sum(n == args.max_steps for n in lengths)
                print(
                    f"{map_name} {policy:8s} median steps to LOST {np.median(lengths):5.1f}  "
                    f"survived {args.max_steps} steps: {survived}/{len(lengths)}  {lengths}",
                    flush=True,
                )
        return
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    bench_single(env_kwargs, args.steps, args.seed)
    one = steps_per_second(env_kwargs, 1, args.vec_steps, args.seed)
    two = steps_per_second(env_kwargs, 2, args.vec_steps, args.seed)
    print(f"  SubprocVecEnv steps/s  1 worker {one:.2f}, 2 workers {two:.2f}: {two / one:.2f}x   (target >= 1.8x)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
