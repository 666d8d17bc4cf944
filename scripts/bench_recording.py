"""Benchmark: what recording a run to a rerun ``.rrd`` costs (target: at most 20 % on top of the run).

Runs the same short ``ActiveSlam-v0`` episode (same map, seed and action sequence), and the same
``slamirl navigate`` run, without and with a :class:`sb3_slamirl.recording.Recorder`, alternating the
two so drifting machine load hits both alike. Prints the shortest CPU and wall time of each, the
overhead, the file size, and the recorder's cost per frame on synthetic data. The verdict uses CPU
time (all threads, so rerun's background work counts): on a machine shared with other jobs, wall
time mostly measures the neighbours.

    python scripts/bench_recording.py [--steps 8] [--nav-steps 15] [--repeats 3] [--width 320 --height 240]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")

import gymnasium as gym
import numpy as np

import sb3_slamirl
from sb3_slamirl.recording import Recorder
from sb3_slamirl.slam.types import TrackingResult, TrackingState


def actions(env: gym.Env, n: int) -> list[int]:
    """A fixed sequence that stays near the start: two steps forward, two back, weaving by ±3°."""
    encode = env.unwrapped.encode_action
    return [encode(1 if i % 4 < 2 else -1, 3.0 if i % 2 else -3.0) for i in range(n)]


def run_episode(args: argparse.Namespace, rrd: Path | None) -> tuple[float, float, int]:
    """Wall and CPU time of a run: recorder construction, reset, up to ``args.steps`` steps, ``close()``.

    CPU time is the whole process's, so it includes rerun's background threads. Building the env
    (pybullet world, textures) is the same for both variants and is left out.

    :param args: the command line.
    :param rrd: where to record, or None for a plain run.
    :return: wall seconds, CPU seconds and the number of steps taken.
    """
    start, start_cpu = time.perf_counter(), time.process_time()
    recorder = Recorder(rrd, image_every=args.image_every) if rrd is not None else None
    init, init_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    env = gym.make(sb3_slamirl.ENV_ID, map_name=args.map, width=args.width, height=args.height, recorder=recorder)
    plan = actions(env, args.steps)
    start, start_cpu = time.perf_counter() - init, time.process_time() - init_cpu
    env.reset(seed=args.seed)
    steps = 0
    for action in plan:
        _, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    if recorder is not None:
        recorder.close()
    elapsed, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    env.close()
    return elapsed, cpu, steps


def run_navigation(args: argparse.Namespace, rrd: Path | None) -> tuple[float, float, int]:
    """Wall and CPU time of ``slamirl navigate --planner regular`` (env built, top-down PNG written).

    :param args: the command line.
    :param rrd: the ``--record`` path, or None for a plain run.
    :return: wall seconds, CPU seconds and the number of steps taken.
    """
    from sb3_slamirl.navigation.run import navigate

    start, start_cpu = time.perf_counter(), time.process_time()
    result = navigate(
        args.map,
        "regular",
        args.seed,
        max_steps=args.nav_steps,
        record=rrd,
        env_kwargs={"width": args.width, "height": args.height},
    )
    return time.perf_counter() - start, time.process_time() - start_cpu, result.steps


def report(title: str, runs: dict[str, list[tuple[float, float, int]]]) -> None:
    """Print the least-disturbed (minimum) CPU and wall time of each variant and the overhead.

    :param title: what was run.
    :param runs: ``plain`` and ``recorded`` lists of (wall, CPU, steps).
    """
    steps = sorted({n for results in runs.values() for _, _, n in results})
    print(f"{title}: steps {steps}")
    best = {}
    for name, results in runs.items():
        # The minimum is the estimate least disturbed by other work on a shared machine.
        wall, cpu = min(r[0] for r in results), min(r[1] for r in results)
        best[name] = wall, cpu
        walls = ", ".join(f"{r[0]:.2f}" for r in results)
        cpus = ", ".join(f"{r[1]:.2f}" for r in results)
        print(f"  {name:9s}: CPU {cpu:6.2f} s (min of {cpus}), wall {wall:6.2f} s (min of {walls})")
    cpu_overhead = 100 * (best["recorded"][1] / best["plain"][1] - 1)
    wall_overhead = 100 * (best["recorded"][0] / best["plain"][0] - 1)
    verdict = "OK" if cpu_overhead <= 20 else "OVER"
    print(f"  overhead : CPU {cpu_overhead:+.1f} % (target <= 20 %: {verdict}), wall {wall_overhead:+.1f} %")


def recorder_alone(args: argparse.Namespace, out: Path, n_frames: int = 200) -> float:
    """CPU milliseconds (all threads) the recorder spends per frame plus step, on synthetic data."""
    from sb3_slamirl.envs.maps import make_map

    rng = np.random.default_rng(0)
    spec = make_map(args.map)
    K = np.array([[args.width, 0, args.width / 2], [0, args.width, args.height / 2], [0, 0, 1.0]])
    images = rng.integers(0, 255, (8, args.height, args.width, 3), dtype=np.uint8)
    points = rng.uniform(0, 5, (1500, 3))
    colors = rng.integers(0, 255, (1500, 3), dtype=np.uint8)
    keypoints = rng.uniform((0, 0), (args.width, args.height), (500, 2)).astype(np.float32)
    matched = rng.random(500) < 0.6
    info = {"delta_fov": 200, "n_inliers": 150, "n_matches": 200, "tracker_state": "OK", "collision": False}
    start = time.process_time()
    with Recorder(out, image_every=args.image_every) as rec:
        rec.log_map(spec, K)
        for i in range(n_frames):
            T = np.eye(4)
            T[:3, 3] = (1 + 0.02 * i, 4 + 0.3 * np.sin(i / 10), 0.45)
            T_est = T.copy()
            T_est[:3, 3] *= 0.5
            result = TrackingResult(TrackingState.OK, T_est, 200, 150, keypoints=keypoints, matched=matched)
            rec.log_frame(i, images[i % 8], result, T, T_est, points, colors)
            rec.log_step(i, {**info, "pose_gt": (T[0, 3], T[1, 3], 0.0)}, reward=-1.0, q_value=0.0)
    return 1e3 * (time.process_time() - start) / n_frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default="map1")
    parser.add_argument("--steps", type=int, default=8, help="steps of the fixed-action env run")
    parser.add_argument("--nav-steps", type=int, default=15, help="step cap of the navigation run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--width", type=int, default=320, help="image width (the env's default)")
    parser.add_argument("--height", type=int, default=240, help="image height (the env's default)")
    parser.add_argument("--image-every", type=int, default=1)
    args = parser.parse_args()

    print(f"map {args.map}, {args.width}x{args.height}, seed {args.seed}, {args.repeats} repeats, alternating")
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "bench.rrd"
        # The first Recorder in a process pays one-off imports (pyarrow pulls in pandas): shown apart.
        first = time.perf_counter()
        Recorder(Path(tmp) / "first.rrd").close()
        first = time.perf_counter() - first
        run_episode(args, None)  # warm-up: texture generation, caches
        env_runs: dict[str, list[tuple[float, float, int]]] = {"plain": [], "recorded": []}
        nav_runs: dict[str, list[tuple[float, float, int]]] = {"plain": [], "recorded": []}
        for _ in range(args.repeats):
            env_runs["plain"].append(run_episode(args, None))
            env_runs["recorded"].append(run_episode(args, rrd))
        size_mib = rrd.stat().st_size / 2**20
        env_steps = max(n for _, _, n in env_runs["recorded"])
        for _ in range(args.repeats):
            nav_runs["plain"].append(run_navigation(args, None))
            nav_runs["recorded"].append(run_navigation(args, rrd))
        per_frame_ms = recorder_alone(args, Path(tmp) / "alone.rrd")

    report(f"env run (fixed actions, {args.steps} steps at most)", env_runs)
    report(f"slamirl navigate --planner regular (at most {args.nav_steps} steps)", nav_runs)
    print(f"recording size   : {size_mib:.2f} MiB for the env run ({1024 * size_mib / env_steps:.0f} KiB per step)")
    print(f"recorder alone   : {per_frame_ms:.2f} ms CPU per frame + step (synthetic, 1500 map points, 500 keypoints)")
    print(f"first Recorder() : {first:.2f} s once per process (imports)")


if __name__ == "__main__":
    main()
