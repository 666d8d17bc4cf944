"""``slamirl navigate``: the flags of :func:`sb3_slamirl.navigation.run.navigate`, for one run or several."""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import math
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sb3_slamirl.artifacts import DEFAULT_DATA, check_model_settings, default_model_path, load_model, load_threshold
from sb3_slamirl.commands import refuse
from sb3_slamirl.commands.backend import add_backend_arguments
from sb3_slamirl.commands.checks import (
    count,
    existing_file,
    map_ref,
    natural,
    non_negative,
    out_file,
    pixels,
    positive,
    real,
)
from sb3_slamirl.envs import MAP_NAMES, TableOneDiscretizer
from sb3_slamirl.episodes import EpisodePool, cached_model
from sb3_slamirl.io import write_json
from sb3_slamirl.navigation.path import UnreachableGoalError
from sb3_slamirl.navigation.robot import POSE_SOURCES
from sb3_slamirl.navigation.run import MODEL_OF, PLANNER_SAFETY, PLANNERS, SAFETY_PARTS, Safety, navigate

_DEFAULTS = {name: p.default for name, p in inspect.signature(navigate).parameters.items()}  # written once, there
_PART_HELP = {
    "q": "the learnt Q: it neither gates nor ranks, and no model is loaded",
    "failure_model": "the learnt model's failure model: it prices no action's loss probability",
    "turn_rule": "the change-of-turn rule",
    "overlap_gate": "the predicted-overlap gate",
    "risk_ranking": "Q's ranking of the safe actions",
    "look_ahead": "the safe look-ahead (the paper's best-aligned detour instead)",
    "loop_memory": "the loop memory",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``slamirl navigate``.

    :param parser: the subcommand's parser.
    """
    d = _DEFAULTS
    parser.add_argument(
        "--map", type=map_ref, default="map1", help=f"one of {', '.join(MAP_NAMES)}, or a .json/.py map file"
    )
    parser.add_argument("--planner", choices=PLANNERS, default=d["planner"], help="the planner")
    parser.add_argument(
        "--seed", type=natural, default=d["seed"], help="reset seed of the env (start jitter, actuation noise)"
    )
    parser.add_argument(
        "--runs", type=count, default=1, help="runs with seeds --seed, --seed + 1, ...; prints runs/min"
    )
    parser.add_argument(
        "--model", type=existing_file, default=None, help="TabularQ model of the rl/irl planner (default: logs/...)"
    )
    parser.add_argument(
        "--threshold", type=real(-math.inf), default=None, help="Q threshold; default: chosen on --data"
    )
    parser.add_argument("--data", default=None, help=f"slamirl collect's folder (default: {DEFAULT_DATA})")
    parser.add_argument("--goal", default=d["goal"], help="named goal of the map")
    parser.add_argument("--goal-radius", type=positive, default=d["goal_radius"], help="success radius, metres")
    parser.add_argument(
        "--arrival-radius",
        type=positive,
        default=d["arrival_radius"],
        help="the robot stops when its estimate is this close to the goal, metres (at most --goal-radius)",
    )
    safe = ", ".join(PLANNER_SAFETY)
    parser.add_argument(
        "--min-overlap",
        type=natural,
        default=None,
        help=f"{safe}: refuse an action predicted to keep fewer of the tracker's inliers in view "
        "(default: the planner's)",
    )
    parser.add_argument(
        "--risk-weight",
        type=non_negative,
        default=None,
        help=f"{safe}: path metres given up to take the safe action Q rates safest (default: the planner's)",
    )
    parser.add_argument(
        "--max-turn-change",
        type=positive,
        default=None,
        help=f"{safe}: refuse a step whose turn differs from the last step's by more degrees (default: the planner's)",
    )
    for part in SAFETY_PARTS:
        parser.add_argument(
            f"--no-{part.replace('_', '-')}",
            action="append_const",
            const=part,
            dest="without",
            help=f"{safe}: switch off {_PART_HELP[part]} (recorded in the run's settings)",
        )
    parser.add_argument(
        "--past-slam-loss",
        action="store_true",
        help="a lost tracker does not end the run: the robot drives on, on odometry (with --planner regular: "
        "the drift floor of its route, docs/navigation.md)",
    )
    parser.add_argument("--max-steps", type=count, default=None, help="step cap (default: 3 × path length + 20)")
    parser.add_argument("--pose", default=d["pose_source"], choices=POSE_SOURCES, help="what the robot drives on")
    parser.add_argument(
        "--actuation-noise", type=non_negative, default=d["actuation_noise"], help="the env's actuation noise σ"
    )
    parser.add_argument(
        "--placement-error",
        type=non_negative,
        nargs=2,
        default=d["placement_error"],
        metavar=("METRES", "DEGREES"),
        help="σ of where the robot truly stands against the start it is told (0 0: it knows its start exactly)",
    )
    parser.add_argument(
        "--start-jitter",
        type=non_negative,
        nargs=2,
        default=d["start_jitter"],
        metavar=("METRES", "DEGREES"),
        help="the start moves by up to this much, drawn from the seed (0 0: exactly at the named start)",
    )
    parser.add_argument("--width", type=pixels, default=None, help="camera image width (default: the env's)")
    parser.add_argument("--height", type=pixels, default=None, help="camera image height (default: the env's)")
    parser.add_argument(
        "--record",
        type=out_file,
        default=None,
        help="write a rerun recording (.rrd) and a top-down PNG (per seed with --runs)",
    )
    parser.add_argument("--json", type=out_file, default=None, help="also write the result as JSON here")
    parser.add_argument("--workers", type=count, default=1, help="workers running the runs of --runs")
    add_backend_arguments(parser)


def _safety(args: argparse.Namespace) -> Safety | None:
    """The SLAM-safe planner's :class:`Safety` from the flags: its defaults, less the parts switched off,
    with the constants given; None for a planner without one.

    :raises ValueError: a safety flag for a planner without safety parts.
    """
    given = {
        "min_overlap": args.min_overlap,
        "risk_weight": args.risk_weight,
        "max_turn_change": args.max_turn_change,
    }
    given = {k: v for k, v in given.items() if v is not None}
    if args.planner not in PLANNER_SAFETY:
        flags = [f"--{k.replace('_', '-')}" for k in given] + [
            f"--no-{p.replace('_', '-')}" for p in args.without or []
        ]
        if flags:
            raise ValueError(
                f"{' '.join(flags)} apply to the SLAM-safe planners ({', '.join(PLANNER_SAFETY)}), "
                f"not to --planner {args.planner}"
            )
        return None
    safety = PLANNER_SAFETY[args.planner].without(tuple(args.without or ()))
    return dataclasses.replace(safety, **given)


def navigation_run(model_ref: tuple, seed: int, record: Path | None, options: dict[str, Any]) -> Any:
    """One run of ``slamirl navigate --runs`` (a pool job): :func:`navigate` with the referenced model.

    :param model_ref: the planner's model (None for planners without one), as
        :meth:`~sb3_slamirl.episodes.EpisodePool.shared` gives it.
    :param seed: the run's seed.
    :param record: the run's recording, or None.
    :param options: the other :func:`navigate` arguments, the same for every run.
    """
    return navigate(seed=seed, model=cached_model(model_ref), record=record, **options)


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl navigate``; exit status 0 for completed runs (successful or not), 2 on bad input.

    :param args: parsed arguments.
    """
    env_kwargs = {k: v for k, v in (("width", args.width), ("height", args.height)) if v is not None}
    start = time.perf_counter()
    try:
        if args.arrival_radius > args.goal_radius:
            raise ValueError(f"--arrival-radius {args.arrival_radius} must not exceed --goal-radius {args.goal_radius}")
        safety = _safety(args)
        model, threshold = args.model, args.threshold
        if safety is not None and safety.use_q:
            learnt = MODEL_OF[args.planner]
            # A model learnt in another env than --data's: its Q and the threshold chosen there disagree.
            check_model_settings(model or default_model_path(learnt), args.data or DEFAULT_DATA)
            # Once for all runs: loading the model and choosing the threshold cost more than a decision.
            model = load_model(learnt, model)
            if threshold is None:
                choice = load_threshold(model, model.discretizer or TableOneDiscretizer(), args.data)
                threshold = choice.threshold
                print(
                    f"threshold {choice.threshold:.3f} on {choice.n_transitions} training transitions: "
                    f"TPR {choice.tpr:.2f}, FPR {choice.fpr:.2f}, Youden's J {choice.youden_j:.2f}"
                )
        else:
            model = None
        # A bar over the runs, each run's outcome printed above it: one run can take a minute (the oracle's).
        bar = tqdm(total=args.runs, desc="navigate", unit="run", disable=args.runs == 1)
        options = {
            "map_name": args.map,
            "planner": args.planner,
            "threshold": threshold,
            "data_dir": args.data,
            "goal": args.goal,
            "goal_radius": args.goal_radius,
            "arrival_radius": args.arrival_radius,
            "safety": safety,
            "end_on_slam_loss": not args.past_slam_loss,
            "max_steps": args.max_steps,
            "pose_source": args.pose,
            "actuation_noise": args.actuation_noise,
            "env_kwargs": env_kwargs,
            "start_jitter": tuple(args.start_jitter),
            "placement_error": tuple(args.placement_error),
        }

        def show(i: int, result: Any) -> None:
            shown = "" if result.threshold is None else f", threshold {result.threshold:.3f}"
            if result.slam_lost_step is not None and result.reason != "SLAM lost":
                shown += f", SLAM lost after step {result.slam_lost_step}"
            tqdm.write(
                f"{result.map_name} {result.planner} seed {result.seed}: {'SUCCESS' if result.success else 'FAILURE'} "
                f"({result.reason}) after {result.steps} steps, {result.final_distance_m:.2f} m from the goal; "
                f"{result.n_unsafe} unsafe actions refused, {result.n_replans} replans{shown}, "
                f"{result.wall_time_s:.1f} s"
            )
            bar.update()

        with EpisodePool(args.workers) as pool, pool.shared(model) as ref:
            jobs = []
            for seed in range(args.seed, args.seed + args.runs):
                record = args.record
                if record is not None and args.runs > 1:
                    record = Path(record).with_name(f"{Path(record).stem}_seed{seed}{Path(record).suffix}")
                jobs.append((ref, seed, record, options))
            results = pool.map(navigation_run, jobs, on_result=show)
        bar.close()
    except (ValueError, FileNotFoundError, UnreachableGoalError) as err:
        return refuse("navigate", err)
    if args.runs > 1:
        minutes = (time.perf_counter() - start) / 60.0
        n_lost = sum(r.slam_lost_step is not None for r in results)
        lost = f" (SLAM lost on the way in {n_lost})" if args.past_slam_loss else ""
        print(
            f"{sum(r.success for r in results)}/{len(results)} runs succeeded{lost}; "
            f"{len(results) / minutes:.1f} navigation runs per minute"
        )
    if args.json:
        write_json(args.json, [r.to_dict() for r in results] if args.runs > 1 else results[0].to_dict())
    return 0
