"""``slamirl expert``: the flags of :func:`sb3_slamirl.expert.train_expert`."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_slamirl.commands import config_from_args
from sb3_slamirl.commands.backend import add_backend_arguments
from sb3_slamirl.commands.checks import (
    count,
    discount,
    map_ref,
    natural,
    out_dir,
    probability,
    require_dataset,
)
from sb3_slamirl.expert import ALGOS, ExpertConfig, train_expert
from sb3_slamirl.features import FAILURE_MODELS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl expert``."""
    d = ExpertConfig()
    parser.add_argument("--data", type=Path, default=d.data, help="collection folder or its Minari dataset")
    parser.add_argument("--out", type=out_dir, default=d.out, help="output folder")
    parser.add_argument("--algo", choices=ALGOS, default=d.algo, help="learner")
    parser.add_argument("--gamma", type=discount, default=d.gamma, help="discount factor")
    parser.add_argument(
        "--n-sweeps", type=count, default=d.n_sweeps, help="maximum offline Q-learning sweeps (tabular)"
    )
    parser.add_argument(
        "--min-visits", type=natural, default=d.min_visits, help="entries with fewer visits are SGD-filled (tabular)"
    )
    parser.add_argument(
        "--failure",
        choices=FAILURE_MODELS,
        default=d.failure,
        help="SLAM failure ends the return, or leads to an absorbing failed state (tabular)",
    )
    parser.add_argument(
        "--dqn-gradient-steps", type=count, default=d.dqn_gradient_steps, help="offline gradient steps (dqn)"
    )
    parser.add_argument("--dqn-online-steps", type=natural, default=d.dqn_online_steps, help="online env steps (dqn)")
    parser.add_argument(
        "--exploration-rate",
        type=probability,
        default=d.exploration_rate,
        help="epsilon of the expert (0.05: 95%% greedy)",
    )
    parser.add_argument("--episodes", type=natural, default=d.episodes, help="episodes measuring mu_E (0: skip)")
    parser.add_argument(
        "--maps", nargs="+", type=map_ref, default=d.maps, help="maps of the mu_E episodes (default: the data's)"
    )
    parser.add_argument(
        "--max-steps", type=count, default=d.max_steps, help="time limit of the mu_E episodes (default: the data's)"
    )
    parser.add_argument("--seed", type=natural, default=d.seed, help="seed of the model and of episode 0 of mu_E")
    parser.add_argument("--compare-random", action="store_true", help="also run a random policy on the same seeds")
    parser.add_argument("--workers", type=count, default=d.workers, help="processes running the mu_E episodes")
    add_backend_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl expert``."""
    require_dataset(args.data)
    train_expert(config_from_args(ExpertConfig, args))
    return 0
