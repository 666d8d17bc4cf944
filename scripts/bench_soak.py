"""Soak benchmark: seeded random-policy episodes on every built-in map, at 160x120 and at 320x240.

A reset must initialise the tracker, and no reset or step may raise, whatever the map, the seed and the
resolution (docs/env.md, "Resets"). Per resolution, episode ``e`` runs on ``EPISODE_MAPS[e % n]`` with seed
``seed + e`` (the reset's and the random policy's), from the map's start ``S`` exactly on half the rounds over
the maps and jittered by ±0.3 m and ±10° (navigation's start jitter) on the other half, with actuation noise
σ = 0.05 (navigation's) in the glide and the steps. The policy draws uniformly over the 74 actions, so most
episodes end with the tracker LOST within a few steps; ``--max-steps`` caps the rest. The episodes run through
the project's worker pool, and the figures (episodes, exceptions, resets that needed more than one placement,
mean reset frames and seconds, steps per second) go to stdout and to a JSON file written atomically.

    python scripts/bench_soak.py                          # 2 x 1000 episodes of up to 20 steps, 2 workers
    python scripts/bench_soak.py --episodes 50 --max-steps 5 --resolutions 160x120
    python scripts/bench_soak.py --resume                 # go on with an interrupted soak of the same settings
"""

from __future__ import annotations

import argparse
import os
import time
import traceback
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from sb3_slamirl.envs import EPISODE_MAPS, check_episode_settings, make_env
from sb3_slamirl.episodes import EpisodePool, cached_env
from sb3_slamirl.errors import InvalidSettingError
from sb3_slamirl.io import read_json, write_json
from sb3_slamirl.navigation.run import START_JITTER
from sb3_slamirl.provenance import process_git_state

STARTS: dict[str, tuple[float, float]] = {"S": (0.0, 0.0), "jittered": START_JITTER}
"""The two ways an episode starts: exactly at ``S`` (what ``gym.make`` does), or jittered as navigation's runs."""

SAVE_EVERY_S = 30.0
"""How often the JSON is rewritten while the soak runs, so that ``--resume`` loses little."""


def soak_episode(config: dict[str, Any], map_name: str, seed: int, start: str) -> dict[str, Any]:
    """One random-policy episode; an exception is returned as data (where it arose and its traceback).

    :param config: env settings (:data:`sb3_slamirl.envs.ENV_SETTINGS`), without the start jitter.
    :param map_name: a built-in map.
    :param seed: seed of the reset and of the policy's draws.
    :param start: a key of :data:`STARTS`.
    """
    record: dict[str, Any] = {
        "width": config["width"],
        "height": config["height"],
        "map": map_name,
        "start": start,
        "seed": seed,
        "steps": 0,
        "step_s": 0.0,
        "error": None,
    }
    env = cached_env({**config, "start_jitter": list(STARTS[start])}, map_name, make_env)
    tic = time.perf_counter()
    try:
        _, info = env.reset(seed=seed)
    except Exception as err:
        error = f"{type(err).__name__}: {err}"
        return {**record, "where": "reset", "error": error, "traceback": traceback.format_exc()}
    record.update(
        reset_s=time.perf_counter() - tic, placements=int(info["init_placements"]), init_frames=int(info["init_frames"])
    )
    rng = np.random.default_rng(seed)
    tic = time.perf_counter()
    try:
        while True:
            _, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            record["steps"] += 1
            if terminated or truncated:
                record["ended"] = "LOST" if terminated else "max_steps"
                break
    except Exception as err:
        record.update(where="step", error=f"{type(err).__name__}: {err}", traceback=traceback.format_exc())
    record["step_s"] = time.perf_counter() - tic
    return record


def summarise(episodes: list[dict[str, Any]], wall_s: dict[str, float]) -> list[dict[str, Any]]:
    """One row per resolution, map and start, and one per resolution over all of them ("all", "all")."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for e in episodes:
        resolution = f"{e['width']}x{e['height']}"
        for key in ((resolution, e["map"], e["start"]), (resolution, "all", "all")):
            groups[key].append(e)
    rows = []
    order = {name: i for i, name in enumerate([*EPISODE_MAPS, "all"])}
    starts = {name: i for i, name in enumerate([*STARTS, "all"])}
    keys = sorted(groups, key=lambda k: (tuple(int(v) for v in k[0].split("x")), order.get(k[1], -1), starts[k[2]]))
    for resolution, map_name, start in keys:
        group = groups[resolution, map_name, start]
        reset = [e for e in group if "placements" in e]
        steps, step_s = sum(e["steps"] for e in group), sum(e["step_s"] for e in group)
        row = {
            "resolution": resolution,
            "map": map_name,
            "start": start,
            "episodes": len(group),
            "exceptions": sum(e["error"] is not None for e in group),
            "retried_resets": sum(e["placements"] > 1 for e in reset),
            "max_placements": max((e["placements"] for e in reset), default=0),
            "mean_reset_frames": float(np.mean([e["init_frames"] for e in reset])) if reset else None,
            "mean_reset_s": float(np.mean([e["reset_s"] for e in reset])) if reset else None,
            "steps": steps,
            "steps_per_s_per_worker": steps / step_s if step_s else None,
            "lost": sum(e.get("ended") == "LOST" for e in group),
        }
        if map_name == "all" and resolution in wall_s:
            row["wall_s"] = wall_s[resolution]
        rows.append(row)
    return rows


def print_table(rows: list[dict[str, Any]]) -> None:
    """The summary as a Markdown table."""
    print(
        "| resolution | map | start | episodes | exceptions | retried resets | max placements "
        "| mean reset frames | mean reset s | steps | steps/s per worker | ended LOST |"
    )
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        frames = f"{r['mean_reset_frames']:.1f}" if r["mean_reset_frames"] is not None else "-"
        seconds = f"{r['mean_reset_s']:.2f}" if r["mean_reset_s"] is not None else "-"
        rate = f"{r['steps_per_s_per_worker']:.2f}" if r["steps_per_s_per_worker"] else "-"
        print(
            f"| {r['resolution']} | {r['map']} | {r['start']} | {r['episodes']} | {r['exceptions']} "
            f"| {r['retried_resets']} | {r['max_placements']} | {frames} | {seconds} | {r['steps']} | {rate} "
            f"| {r['lost']} |"
        )


def run_jobs(
    jobs: list[tuple], workers: int, total: int, label: str, keep: Callable[[dict], None], save: Callable[[], None]
) -> None:
    """Run :func:`soak_episode` over ``jobs`` on an :class:`EpisodePool`, with a progress bar of ``total`` episodes.

    :param keep: called with each episode's record as it finishes.
    :param save: writes what is kept so far; called every :data:`SAVE_EVERY_S` seconds and at the end.
    """
    bar = tqdm(total=total, initial=total - len(jobs), desc=label, unit="ep")
    last_save = time.perf_counter()

    def collect(_: int, record: dict[str, Any]) -> None:
        nonlocal last_save
        keep(record)
        if record["error"] is not None:
            tqdm.write(f"  {record['map']} seed {record['seed']}: {record['where']}: {record['error']}")
        bar.update()
        if time.perf_counter() - last_save > SAVE_EVERY_S:
            save()
            last_save = time.perf_counter()

    try:
        # A pool per resolution: its workers' envs close with it.
        with EpisodePool(workers, env_factory=make_env) as pool:
            pool.map(soak_episode, jobs, on_result=collect)
    finally:
        bar.close()
        save()


def resolution(text: str) -> tuple[int, int]:
    """An argparse type: ``WIDTHxHEIGHT``."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 160x120, got {text!r}") from None
    return width, height


def positive(text: str) -> int:
    """An argparse type: an integer >= 1."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return int(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=positive, default=1000, help="episodes per resolution (default 1000)")
    parser.add_argument("--max-steps", type=positive, default=20, help="step cap of an episode (default 20)")
    parser.add_argument("--workers", type=positive, default=2, help="worker processes (default 2)")
    parser.add_argument(
        "--resolutions", type=resolution, nargs="+", default=[(160, 120), (320, 240)], help="default 160x120 320x240"
    )
    parser.add_argument("--frames-per-step", type=positive, default=4, help="frames per step (default 4)")
    parser.add_argument("--actuation-noise", type=float, default=0.05, help="σ of the actuation noise (default 0.05)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    parser.add_argument("--out", type=Path, default=Path("logs/bench_soak.json"), help="default logs/bench_soak.json")
    parser.add_argument("--resume", action="store_true", help="keep the episodes --out already holds")
    args = parser.parse_args()

    try:  # every map and resolution is checked before any episode runs
        for width, height in args.resolutions:
            for map_name in EPISODE_MAPS:
                check_episode_settings(map_name, width, height)
    except InvalidSettingError as err:
        parser.error(str(err))
    settings = {
        "maps": list(EPISODE_MAPS),
        "resolutions": [list(r) for r in args.resolutions],
        "episodes": args.episodes,
        "max_steps": args.max_steps,
        "frames_per_step": args.frames_per_step,
        "actuation_noise": args.actuation_noise,
        "starts": {k: list(v) for k, v in STARTS.items()},
        "seed": args.seed,
    }
    done: list[dict[str, Any]] = []
    if args.resume and args.out.is_file():
        saved = read_json(args.out, "soak")
        if saved.get("settings") != settings:
            parser.error(f"{args.out} holds a soak of other settings ({saved.get('settings')}); drop --resume")
        done = saved["episodes"]
    episodes = list(done)
    # The code that ran the soak; a resumed soak keeps the first part's record beside its own.
    made_by = [*(saved.get("made_by", []) if done else []), process_git_state()]
    wall_s: dict[str, float] = {}
    ran: dict[str, tuple[int, int]] = {}  # resolution -> episodes and steps this run
    load = [os.getloadavg()[0]]

    def save(final: bool = False) -> None:
        summary = summarise(episodes, wall_s) if final else None
        write_json(
            args.out,
            {"settings": settings, "made_by": made_by, "episodes": episodes, "summary": summary, "load": load},
        )

    n_maps, finished = len(EPISODE_MAPS), {(e["width"], e["height"], e["map"], e["seed"]) for e in done}
    for width, height in args.resolutions:
        config = {
            "width": width,
            "height": height,
            "max_steps": args.max_steps,
            "frames_per_step": args.frames_per_step,
            "actuation_noise": args.actuation_noise,
        }
        jobs = []
        for e in range(args.episodes):
            map_name, seed = EPISODE_MAPS[e % n_maps], args.seed + e
            if (width, height, map_name, seed) not in finished:
                jobs.append((config, map_name, seed, list(STARTS)[(e // n_maps) % len(STARTS)]))
        tic, first = time.perf_counter(), len(episodes)
        run_jobs(jobs, args.workers, args.episodes, f"soak {width}x{height}", episodes.append, save)
        if jobs:
            wall_s[f"{width}x{height}"] = time.perf_counter() - tic
            ran[f"{width}x{height}"] = (len(jobs), sum(e["steps"] for e in episodes[first:]))
        load.append(os.getloadavg()[0])
    save(final=True)
    rows = summarise(episodes, wall_s)
    print_table(rows)
    for name, (n, steps) in ran.items():
        print(
            f"{name}: {n} episodes, {steps} steps in {wall_s[name]:.0f} s on {args.workers} workers "
            f"({steps / wall_s[name]:.2f} steps/s, {n / wall_s[name] * 60:.1f} episodes/min, resets included)"
        )
    print(f"load average at the start and after each resolution: {', '.join(f'{v:.2f}' for v in load)}")
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
