"""``slamirl reproduce``: the flags of :class:`sb3_slamirl.reproduce.Reproduction`, then the report."""

from __future__ import annotations

import argparse
from dataclasses import asdict
from pathlib import Path

from sb3_slamirl.report import write_report
from sb3_slamirl.reproduce import DEFAULT_WORKERS, PROFILES, Profile, Reproduction, check_profile


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl reproduce``."""
    parser.add_argument("--out", type=Path, default=Path("logs/reproduce"), help="output folder (resumed if present)")
    parser.add_argument(
        "--profile",
        choices=tuple(PROFILES),
        default="full",
        help="quick: minutes, 240 transitions; full: about 1.5 h on 2 cores, 4,000 transitions; "
        "paper: the paper's 13,500 transitions and 200-step episodes, many hours",
    )
    parser.add_argument("--quick", action="store_true", help="same as --profile quick")
    parser.add_argument(
        "--workers", type=int, default=DEFAULT_WORKERS, help="processes running episodes in every stage"
    )
    parser.add_argument("--seed", type=int, default=0, help="base seed of every stage")
    parser.add_argument("--nav-runs", type=int, default=None, help="runs per map and planner (default: the profile's)")


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl reproduce``."""
    label = "quick" if args.quick else args.profile
    profile = PROFILES[label]
    if args.nav_runs is not None:
        if args.nav_runs < 1:
            raise ValueError(f"--nav-runs must be at least 1, got {args.nav_runs}")
        profile = Profile(**{**asdict(profile), "nav_runs": args.nav_runs})
    check_profile(args.out, profile)
    reproduction = Reproduction(args.out, profile, workers=args.workers, seed=args.seed, label=label)
    report = write_report(reproduction, reproduction.run())
    print(f"report -> {report}")
    return 0
