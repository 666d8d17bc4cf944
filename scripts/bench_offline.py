"""Benchmark: TabularQ.learn_offline on 13,500 transitions, against a plain Python loop; collection throughput.

Run from the repository root::

    python scripts/bench_offline.py                    # both parts
    python scripts/bench_offline.py --skip-collect     # the offline learner only (no pybullet)

Part 1 builds 13,500 transitions on Table 1's 20 × 40 table (raw 14-dim ActiveSlam-shaped
observations and Discrete(74) env actions, so the discretisation is timed too; features drawn at
random), times ``learn_offline`` at its default sweeps (the sklearn import is done beforehand, as
in a long-running IRL loop), then times the same synchronous sweeps written as a plain Python loop
over transitions and checks that both give the same table.

Part 2 records a few dozen random-policy transitions with the tracker in the loop, with 1 and
with 2 workers, and prints transitions per second (worker start-up and env construction included).
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings

import numpy as np
import sklearn.linear_model  # noqa: F401  (imported up front: a one-off cost, not the learner's)

from sb3_slamirl.envs import ActiveSlamEnv
from sb3_slamirl.features import expert_reward_from_features
from sb3_slamirl.policies import TabularQ


def synthetic_transitions(n: int, seed: int) -> dict[str, np.ndarray]:
    """Random episodes of ActiveSlam-shaped transitions (about one failure every ten steps)."""
    rng = np.random.default_rng(seed)
    obs = rng.random((n + 1, 14)).astype(np.float32)
    features = np.column_stack([rng.random((n, 4)), rng.random(n) < 0.1]).astype(np.float64)
    return {
        "observations": obs[:-1],
        "next_observations": obs[1:],
        "actions": rng.integers(74, size=n),
        "terminations": features[:, 4] > 0,
        "features": features,
    }


def python_loop_sweeps(model: TabularQ, cells: dict[str, np.ndarray], n_sweeps: int, min_visits: int) -> np.ndarray:
    """learn_offline's sweeps (without the fill) as a plain Python loop over transitions."""
    s, s2, a = cells["observations"].tolist(), cells["next_observations"].tolist(), cells["actions"].tolist()
    r = expert_reward_from_features(cells["features"]).tolist()
    done = cells["terminations"].tolist()
    n_s, n_a = model.q_table.shape
    visits = [[0] * n_a for _ in range(n_s)]
    for i in range(len(s)):
        visits[s[i]][a[i]] += 1
    q = [[0.0] * n_a for _ in range(n_s)]
    for _ in range(n_sweeps):
        v = []
        for row, counts in zip(q, visits):
            reliable = [x for x, c in zip(row, counts) if c >= min_visits]
            v.append(max(reliable) if reliable else max(row))
        sums = [[0.0] * n_a for _ in range(n_s)]
        for i in range(len(s)):
            sums[s[i]][a[i]] += r[i] + (0.0 if done[i] else model.gamma * v[s2[i]])
        for x in range(n_s):
            for y in range(n_a):
                if visits[x][y]:
                    q[x][y] = sums[x][y] / visits[x][y]
    return np.array(q)


def bench_offline(n: int, seed: int) -> None:
    data = synthetic_transitions(n, seed)
    # The real env gives the learner ActiveSlam's spaces and Table 1 discretiser; it is never stepped.
    env = ActiveSlamEnv("map1", width=96, height=72, render_mode=None)
    model = TabularQ("TabularPolicy", env, gamma=0.9, seed=seed)
    rewards = expert_reward_from_features(data["features"])  # Algorithm 2, as slamirl expert passes it
    model.learn_offline(data, rewards)  # warm-up: first-call costs of numpy and sklearn paths
    times, cpu = [], []
    for _ in range(3):
        start = time.process_time()
        report = model.learn_offline(data, rewards)
        cpu.append(time.process_time() - start)
        times.append(report.seconds)
    # CPU time is reported beside wall time: on a shared machine the wall time mostly measures the queue.
    print(
        f"learn_offline: {n} transitions, {report.n_sweeps} sweeps (default max 300, converged to "
        f"{report.max_change:.1e}), {int(report.filled.sum())}/{report.filled.size} entries SGD-filled: "
        f"wall best {min(times):.3f} s, median {np.median(times):.3f} s; CPU best {min(cpu):.3f} s (target <= 1 s)"
    )
    # The sweeps alone, on table cells discretised once (the same for both implementations).
    cells = dict(data)
    cells["observations"], _, _ = model._states(data["observations"])
    cells["next_observations"], _, _ = model._states(data["next_observations"])
    cells["actions"] = model._actions_to_cells(data["actions"], raw=True)
    sweeps = 20
    start = time.process_time()
    model.learn_offline(cells, rewards, n_sweeps=sweeps, tol=0.0, fill=False)
    vectorised = time.process_time() - start
    vector_q = model.q_table.copy()
    start = time.process_time()
    loop_q = python_loop_sweeps(model, cells, sweeps, min_visits=5)
    loop = time.process_time() - start
    same = np.allclose(loop_q, vector_q, atol=1e-9)
    print(
        f"{sweeps} sweeps without fill, CPU time: vectorised {vectorised:.3f} s, plain Python loop {loop:.3f} s, "
        f"ratio {loop / vectorised:.0f}x, same table: {same}"
    )
    env.close()
    if not same:
        raise SystemExit("the vectorised sweeps and the Python loop disagree")


def bench_collect(n: int, width: int, height: int, maps: list[str]) -> None:
    from sb3_slamirl.data.collect import CollectConfig, collect

    config = CollectConfig(maps=tuple(maps), width=width, height=height)
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as out, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            start = time.perf_counter()
            summary = collect(out, n, config, workers=workers, progress_bar=False)
            wall = time.perf_counter() - start
        print(
            f"collect {width}x{height} on {','.join(maps)}, {workers} worker(s): "
            f"{summary['recorded_this_run']} transitions recorded in {wall:.1f} s -> "
            f"{summary['recorded_this_run'] / wall:.2f} transitions/s "
            f"({summary['episodes']} episodes, {summary['failures']} SLAM failures in the first {n})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=13_500, help="transitions for learn_offline")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-collect", action="store_true", help="only benchmark learn_offline")
    parser.add_argument("--collect-transitions", type=int, default=40, help="transitions per collection run")
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--maps", nargs="+", default=["map1", "map2"])
    args = parser.parse_args()
    bench_offline(args.transitions, args.seed)
    if not args.skip_collect:
        bench_collect(args.collect_transitions, args.width, args.height, args.maps)


if __name__ == "__main__":
    main()
