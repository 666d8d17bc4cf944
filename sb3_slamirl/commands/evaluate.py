"""``slamirl evaluate``: the flags of :func:`sb3_slamirl.evaluation.evaluate`."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_slamirl.commands import config_from_args
from sb3_slamirl.evaluation import AGENTS, EvaluateConfig, evaluate


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl evaluate``.

    :param parser: the subcommand's parser.
    """
    d = EvaluateConfig()
    parser.add_argument("--agents", nargs="+", default=list(d.agents), choices=AGENTS, help="agents to compare")
    parser.add_argument("--episodes", type=int, default=d.episodes, help="episodes per agent")
    parser.add_argument("--maps", nargs="+", default=d.maps, help="maps cycled through (default: the collection's)")
    parser.add_argument("--seed", type=int, default=d.seed, help="reset seed of episode 0 (default: unseen by collect)")
    parser.add_argument("--expert", type=Path, default=d.expert, help="expert model (default: slamirl expert's)")
    parser.add_argument("--irl", type=Path, default=d.irl, help="IRL agent model (default: slamirl irl's)")
    parser.add_argument("--data", type=Path, default=d.data, help="collection folder whose config.json sets the env")
    parser.add_argument(
        "--max-steps", type=int, default=d.max_steps, help="step cap per episode (default: the collection's)"
    )
    parser.add_argument("--out", type=Path, default=d.out, help="output folder")
    parser.add_argument("--record", type=Path, default=d.record, help="write a rerun recording (.rrd) of every episode")
    parser.add_argument(
        "--workers", type=int, default=d.workers, help="processes running the episodes (not with --record)"
    )


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl evaluate``; exit status 2 on bad input or a missing model.

    :param args: parsed arguments.
    """
    try:
        evaluate(config_from_args(EvaluateConfig, args))
    except (ValueError, FileNotFoundError) as err:
        print(f"slamirl evaluate: error: {err}")
        return 2
    return 0
