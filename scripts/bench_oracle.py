"""Benchmark: the oracle planner's decision cost and runs per minute, beside the regular planner's.

Each map gets ``--runs`` seeded navigation runs per planner at the env's default settings (320×240,
4 frames per step, actuation noise 0.05, jittered starts), as ``slamirl certify`` runs them. A
decision of the oracle simulates candidate steps on env snapshots, so its cost is counted in
simulated steps as well as in seconds; the regular planner's decision is the path-cost ranking alone.

    python scripts/bench_oracle.py                 # 2 runs per map and planner, map1-map4
    python scripts/bench_oracle.py --maps map3 --runs 4
    python scripts/bench_oracle.py --reuse-check   # the oracle reusing its simulated steps against simulating
                                                   # every step afresh: same runs (checked), time ratio
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sb3_slamirl.navigation.run import navigate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", default=["map1", "map2", "map3", "map4"])
    parser.add_argument("--runs", type=int, default=2, help="seeded runs per map and planner")
    parser.add_argument(
        "--reuse-check",
        action="store_true",
        help="instead: oracle runs with and without reusing simulated steps, interleaved; results must be equal",
    )
    args = parser.parse_args()
    if args.reuse_check:
        reuse_check(args.maps, args.runs)
        return
    totals: dict[str, list[float]] = {"regular": [0.0, 0.0, 0.0, 0.0], "oracle": [0.0, 0.0, 0.0, 0.0]}
    print("| map | planner | runs | success | steps | decision ms/step | simulated steps/step | run s |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for map_name in args.maps:
        for planner in ("regular", "oracle"):
            tic = time.perf_counter()
            results = [navigate(map_name, planner, seed=seed) for seed in range(args.runs)]
            wall = time.perf_counter() - tic
            steps = sum(r.steps for r in results)
            decision = sum(r.decision_time_s for r in results)
            sims = sum(r.n_simulations for r in results)
            totals[planner] = [a + b for a, b in zip(totals[planner], (len(results), wall, decision, steps))]
            print(
                f"| {map_name} | {planner} | {len(results)} | {sum(r.success for r in results)} | {steps} "
                f"| {1000 * decision / max(steps, 1):.0f} | {sims / max(steps, 1):.1f} | {wall / len(results):.1f} |",
                flush=True,
            )
    (n_reg, wall_reg, dec_reg, steps_reg), (n_or, wall_or, dec_or, steps_or) = totals["regular"], totals["oracle"]
    per_step = np.array([dec_reg / max(steps_reg, 1), dec_or / max(steps_or, 1)])
    print(
        f"\nregular: {60 * n_reg / wall_reg:.1f} runs/min, {1000 * per_step[0]:.0f} ms per decision; "
        f"oracle: {60 * n_or / wall_or:.1f} runs/min, {1000 * per_step[1]:.0f} ms per decision "
        f"({per_step[1] / per_step[0]:.0f}x the regular planner's decision, "
        f"{(wall_or / n_or) / (wall_reg / n_reg):.1f}x its run time)"
    )


def reuse_check(maps: list[str], runs: int) -> None:
    """Each seeded oracle run twice, simulating every step afresh and reusing simulated outcomes, in turn.

    :raises SystemExit: when a run's result (timings aside) differs between the two.
    """
    seconds = {False: 0.0, True: 0.0}
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print("| map | seed | steps | simulated steps | afresh s | reusing s | ratio |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for map_name in maps:
        for seed in range(runs):
            results, walls = {}, {}
            for reuse in (False, True):
                tic = time.perf_counter()
                results[reuse] = navigate(map_name, "oracle", seed=seed, oracle_reuse=reuse).to_dict()
                walls[reuse] = time.perf_counter() - tic
                seconds[reuse] += walls[reuse]
                for key in ("wall_time_s", "decision_time_s"):
                    results[reuse].pop(key)
            if results[False] != results[True]:
                diff = [k for k in results[False] if results[False][k] != results[True][k]]
                raise SystemExit(f"{map_name} seed {seed}: reusing simulated steps changed {diff}")
            r = results[True]
            print(
                f"| {map_name} | {seed} | {r['steps']} | {r['n_simulations']} | {walls[False]:.1f} | "
                f"{walls[True]:.1f} | {walls[False] / walls[True]:.2f}x |",
                flush=True,
            )
    print(
        f"\nidentical results; reusing simulated steps: {seconds[False] / seconds[True]:.2f}x as fast "
        f"({seconds[False]:.0f} s afresh, {seconds[True]:.0f} s reusing); load average {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
