"""Benchmark: the oracle planner's decision cost and runs per minute, beside the regular planner's.

Each map gets ``--runs`` seeded navigation runs per planner at the env's default settings (320×240,
4 frames per step, actuation noise 0.05, jittered starts), as ``slamirl certify`` runs them. A
decision of the oracle simulates candidate steps on env snapshots, so its cost is counted in
simulated steps as well as in seconds; the regular planner's decision is the path-cost ranking alone.

    python scripts/bench_oracle.py                 # 2 runs per map and planner, map1-map4
    python scripts/bench_oracle.py --maps map3 --runs 4
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_slamirl.navigation.run import navigate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", default=["map1", "map2", "map3", "map4"])
    parser.add_argument("--runs", type=int, default=2, help="seeded runs per map and planner")
    args = parser.parse_args()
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


if __name__ == "__main__":
    main()
