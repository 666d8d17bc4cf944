"""``slamirl collect``: the flags of :func:`sb3_slamirl.data.collect.collect`."""

from __future__ import annotations

import argparse
import sys

from sb3_slamirl.artifacts import DEFAULT_DATA
from sb3_slamirl.commands import config_from_args
from sb3_slamirl.commands.backend import add_backend_arguments
from sb3_slamirl.commands.checks import count, map_name, natural, non_negative, out_dir, pixels
from sb3_slamirl.data.collect import PAPER_TRANSITIONS, CollectConfig, CollectionError, collect


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl collect``."""
    d = CollectConfig()
    parser.add_argument("-n", "--n-transitions", type=count, default=PAPER_TRANSITIONS, help="transitions to record")
    parser.add_argument("--out", type=out_dir, default=DEFAULT_DATA, help="collection folder (resumed if it exists)")
    parser.add_argument("--maps", nargs="+", type=map_name, default=list(d.maps), help="maps visited in turn")
    parser.add_argument("--seed", type=natural, default=d.seed, help="seed of episode 0 (episode e uses seed + e)")
    parser.add_argument("--workers", type=count, default=1, help="processes recording in parallel")
    add_backend_arguments(parser)
    parser.add_argument("--width", type=pixels, default=d.width, help="image width, pixels")
    parser.add_argument("--height", type=pixels, default=d.height, help="image height, pixels")
    parser.add_argument("--max-steps", type=count, default=d.max_steps, help="episode time limit")
    parser.add_argument("--frames-per-step", type=count, default=d.frames_per_step, help="frames tracked per step")
    parser.add_argument(
        "--actuation-noise", type=non_negative, default=d.actuation_noise, help="sigma of the actuation noise"
    )
    parser.add_argument(
        "--start-jitter",
        type=non_negative,
        nargs=2,
        default=d.start_jitter,
        metavar=("METRES", "DEGREES"),
        help="each episode starts this far from the map's start, drawn from its seed (varied situations)",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl collect``."""
    config = config_from_args(CollectConfig, args)
    try:
        summary = collect(args.out, args.n_transitions, config, args.workers, progress_bar=not args.no_progress)
    except CollectionError as err:
        print(f"slamirl collect: {err}; what was recorded is kept in {args.out / 'chunks'}", file=sys.stderr)
        return 1
    rate = summary["transitions_per_second"]
    print(
        f"{summary['transitions']} transitions in {summary['episodes']} episodes "
        f"({summary['failures']} SLAM failures) -> {summary['dataset']}"
        + (f"; {rate:.2f} transitions/s this run with {args.workers} worker(s)" if rate else "")
    )
    for line in summary["skipped_resets"]:
        print(f"skipped: {line}")
    return 0
