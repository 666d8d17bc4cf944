"""Benchmark of the floor-plan localiser: cost of one update and its error, on a checkered and a plain floor.

A robot drives ``--steps`` 1 m steps straight ahead from a map's start on odometry that runs 6 % long and
veers 0.3° a step, as the actuation noise it knows can. Each step renders the true view and times one
:meth:`~sb3_slamirl.navigation.localisation.FloorPlanLocaliser.update` (the render is not timed). It prints
the median and p90 update time, what it measured (wall-foot columns, floor-line points) and the position
error of the belief and of the odometry after the last step.

    python scripts/bench_localiser.py                      # map1 (checkered floor) and map4 (plain floor)
    python scripts/bench_localiser.py --maps map1 --steps 6 --width 160 --height 120
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from sb3_slamirl.envs.world import CameraWorld
from sb3_slamirl.navigation.localisation import FloorBoundaryModel, FloorPlanLocaliser, placement_covariance

START_POSES = {"map1": (1.5, 2.5, 0.0), "map4": (11.0, 3.0, math.pi / 2)}
"""Where each map's drive starts: map1's start, facing its hall; map4's plain east corridor, facing north."""


def drive(map_name: str, steps: int, width: int, height: int) -> dict[str, float]:
    """Time the localiser over one straight drive on ``map_name``; return its figures."""
    with CameraWorld(map_name, width, height) as world:
        model = FloorBoundaryModel(world.map_spec, world.camera_matrix, width, height, world.camera_height)
        localiser = FloorPlanLocaliser(model, actuation_noise=0.05)
        truth = np.array(START_POSES[map_name], dtype=float)
        localiser.reset(truth, placement_covariance((0.05, 2.0)))
        odometry, seconds, columns, points = truth.copy(), [], [], []
        for _ in range(steps):
            truth = truth + np.array([math.cos(truth[2]), math.sin(truth[2]), 0.0])
            odometry = odometry + np.array([1.06 * math.cos(odometry[2]), 1.06 * math.sin(odometry[2]), 0.005])
            image = world.render(*truth)
            t0 = time.perf_counter()
            belief = localiser.update(odometry, image)
            seconds.append(time.perf_counter() - t0)
            columns.append(localiser.last_step.measured_columns)
            points.append(localiser.last_step.measured_points)
    return {
        "median_ms": 1e3 * float(np.median(seconds)),
        "p90_ms": 1e3 * float(np.percentile(seconds, 90)),
        "columns": float(np.mean(columns)),
        "points": float(np.mean(points)),
        "belief_error_m": math.dist(belief[:2], truth[:2]),
        "odometry_error_m": math.dist(odometry[:2], truth[:2]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", default=list(START_POSES), help="maps to drive on")
    parser.add_argument("--steps", type=int, default=5, help="1 m steps per drive")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}")
    for name in args.maps:
        if name not in START_POSES:
            parser.error(f"unknown map {name!r}; valid choices: {list(START_POSES)}")
    for name in args.maps:
        f = drive(name, args.steps, args.width, args.height)
        print(
            f"{name}: update median {f['median_ms']:.1f} ms, p90 {f['p90_ms']:.1f} ms; measured "
            f"{f['columns']:.0f} columns and {f['points']:.0f} floor-line points a step; after {args.steps} steps "
            f"the belief is {f['belief_error_m']:.3f} m off, odometry {f['odometry_error_m']:.3f} m",
            flush=True,
        )


if __name__ == "__main__":
    main()
