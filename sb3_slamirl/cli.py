"""The ``slamirl`` command: one subcommand per pipeline stage.

Each subcommand lives in its own module, which defines ``add_arguments(parser)`` and
``run(args) -> int``. Only the chosen module is imported, so ``slamirl --help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from types import ModuleType

COMMANDS: dict[str, tuple[str, str]] = {
    "collect": ("sb3_slamirl.data.collect", "record random-policy transitions with the tracker in the loop"),
    "expert": ("sb3_slamirl.expert", "learn the RL expert (Algorithm 2 reward) offline and write mu_E"),
    "irl": ("sb3_slamirl.irl.run", "run max-margin IRL (Algorithm 1) from the expert's artefacts"),
    "evaluate": ("sb3_slamirl.evaluation", "steps to SLAM failure for random, expert and IRL agents (Fig. 3)"),
    "navigate": ("sb3_slamirl.navigation.run", "goal-navigation runs with a regular, SLAM-safe or oracle planner"),
    "certify": ("sb3_slamirl.navigation.certify", "oracle and regular runs per map: is it hard but passable?"),
    "reproduce": ("sb3_slamirl.reproduce", "the whole pipeline and the report with Tables 2, 3 and Fig. 3"),
}


def _top_level_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="slamirl",
        description="Active monocular SLAM with inverse reinforcement learning.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="commands:\n" + "\n".join(f"  {name:<10} {text}" for name, (_, text) in COMMANDS.items()),
    )
    parser.add_argument("command", choices=sorted(COMMANDS), metavar="command", help="one of the commands below")
    return parser


def command_parser(name: str) -> tuple[ModuleType, argparse.ArgumentParser]:
    """The module of subcommand ``name`` and its argument parser.

    :raises KeyError: an unknown command.
    """
    module_name, text = COMMANDS[name]
    module = importlib.import_module(module_name)
    parser = argparse.ArgumentParser(
        prog=f"slamirl {name}", description=text, formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    module.add_arguments(parser)
    return module, parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``slamirl`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        _top_level_parser().parse_args(argv or ["--help"])
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        _top_level_parser().error(f"unknown command {name!r}; choose from {', '.join(COMMANDS)}")
    module, parser = command_parser(name)
    return int(module.run(parser.parse_args(rest)) or 0)


if __name__ == "__main__":
    sys.exit(main())
