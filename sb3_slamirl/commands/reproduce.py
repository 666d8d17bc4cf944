"""``slamirl reproduce``: the flags of :class:`sb3_slamirl.reproduce.Reproduction`, then the report."""

from __future__ import annotations

import argparse
from dataclasses import asdict
from pathlib import Path

from sb3_slamirl.commands import refuse
from sb3_slamirl.commands.backend import add_backend_arguments
from sb3_slamirl.commands.checks import count, natural, out_dir
from sb3_slamirl.navigation.certify import DEFAULT_OUT as CERTIFY_OUT
from sb3_slamirl.report import write_report
from sb3_slamirl.reproduce import DEFAULT_WORKERS, PROFILES, Profile, Reproduction, check_profile


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl reproduce``."""
    parser.add_argument(
        "--out", type=out_dir, default=Path("logs/reproduce"), help="output folder (resumed if present)"
    )
    parser.add_argument(
        "--profile",
        choices=tuple(PROFILES),
        default="full",
        help="quick: about 3 min, 240 transitions; full: about 80–100 min on 2 idle cores, 4,000 transitions; "
        "paper: the paper's 13,500 transitions and 200-step episodes, many hours",
    )
    parser.add_argument("--quick", action="store_true", help="same as --profile quick")
    parser.add_argument(
        "--workers", type=count, default=DEFAULT_WORKERS, help="processes running episodes in every stage"
    )
    add_backend_arguments(parser)
    parser.add_argument("--seed", type=natural, default=0, help="base seed of every stage")
    parser.add_argument(
        "--nav-runs", type=count, default=None, help="runs per map and ladder row (default: the profile's)"
    )
    parser.add_argument(
        "--frames-per-step",
        type=count,
        default=None,
        help="frames tracked per step in every stage: another robot, learnt from its own data (default: 4)",
    )
    parser.add_argument(
        "--certify-dir",
        type=Path,
        default=CERTIFY_OUT,
        help="a slamirl certify folder whose oracle and regular runs are reused where they match "
        "(default: logs/certify)",
    )


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl reproduce``."""
    label = "quick" if args.quick else args.profile
    profile = PROFILES[label]
    given = {"nav_runs": args.nav_runs, "frames_per_step": args.frames_per_step}
    profile = Profile(**{**asdict(profile), **{k: v for k, v in given.items() if v is not None}})
    try:
        check_profile(args.out, profile)
    except ValueError as err:
        return refuse("reproduce", err)
    reproduction = Reproduction(
        args.out, profile, workers=args.workers, seed=args.seed, label=label, certify_dir=args.certify_dir
    )
    report = write_report(reproduction, reproduction.run())
    print(f"report -> {report}")
    return 0
