"""The ``slamirl`` command: one subcommand per pipeline stage, kept apart from the library it calls.

Each subcommand is a module here that defines ``add_arguments(parser)`` and ``run(args) -> int``:
the parser takes its defaults from the stage's config dataclass, and ``run`` builds that config
and calls the stage's library function. Only the chosen module is imported, so ``slamirl --help``
is instant.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
from dataclasses import fields
from types import FrameType, ModuleType
from typing import Any, NoReturn, TypeVar

from sb3_slamirl import __version__
from sb3_slamirl.commands.backend import backend_session
from sb3_slamirl.errors import SlamIrlError

COMMANDS: dict[str, tuple[str, str]] = {
    "collect": ("sb3_slamirl.commands.collect", "record random-policy transitions with the tracker in the loop"),
    "expert": ("sb3_slamirl.commands.expert", "learn the RL expert (Algorithm 2 reward) offline and write mu_E"),
    "irl": ("sb3_slamirl.commands.irl", "run max-margin IRL (Algorithm 1) from the expert's artefacts"),
    "evaluate": ("sb3_slamirl.commands.evaluate", "steps to SLAM failure for random, expert and IRL agents (Fig. 3)"),
    "navigate": ("sb3_slamirl.commands.navigate", "goal-navigation runs with a regular, SLAM-safe or oracle planner"),
    "certify": ("sb3_slamirl.commands.certify", "oracle and regular runs per map: is it hard but passable?"),
    "reproduce": ("sb3_slamirl.commands.reproduce", "the whole pipeline and the report with Tables 2, 3 and Fig. 3"),
}


ConfigT = TypeVar("ConfigT")


def config_from_args(cls: type[ConfigT], args: argparse.Namespace, **extra: Any) -> ConfigT:
    """The config dataclass ``cls`` from the parsed flags of the same names (lists become tuples).

    :param cls: a dataclass whose field names are the flags' ``dest`` names.
    :param args: parsed arguments.
    :param extra: values for fields that no flag sets.
    """
    values = {f.name: getattr(args, f.name) for f in fields(cls) if hasattr(args, f.name)}  # type: ignore[arg-type]
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    return cls(**values, **extra)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose refusals are one line on stderr (``slamirl collect: error: ...``), exit status 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``message`` on one line, with where to read more, and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds ``(default: ...)`` to the help of flags whose help does not already say its default."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action)


def _top_level_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="slamirl",
        description="Active monocular SLAM with inverse reinforcement learning.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="commands:\n" + "\n".join(f"  {name:<10} {text}" for name, (_, text) in COMMANDS.items()),
    )
    parser.add_argument("command", choices=sorted(COMMANDS), metavar="command", help="one of the commands below")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    return parser


def command_parser(name: str) -> tuple[ModuleType, argparse.ArgumentParser]:
    """The module of subcommand ``name`` and its argument parser.

    :raises KeyError: an unknown command.
    """
    module_name, text = COMMANDS[name]
    module = importlib.import_module(module_name)
    parser = OneLineParser(prog=f"slamirl {name}", description=text, formatter_class=DefaultsFormatter)
    module.add_arguments(parser)
    return module, parser


def refuse(name: str, err: BaseException | str) -> int:
    """Print a refusal of ``slamirl name`` as one line on stderr; return exit status 2.

    :param name: the subcommand.
    :param err: what was wrong, naming the value and what was expected.
    """
    print(f"slamirl {name}: error: {' '.join(str(err).split())}", file=sys.stderr)
    return 2


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``slamirl`` console script.

    Exit status: 0 done, 1 done without a result (e.g. no IRL policy learnt), 2 refused (bad input:
    one line on stderr), 130 stopped by SIGINT or SIGTERM (what had finished is kept). Any other
    exception is a bug and shows its traceback.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        _top_level_parser().parse_args(argv or ["--help"])
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        _top_level_parser().error(f"unknown command {name!r}; choose from {', '.join(COMMANDS)}")
    module, parser = command_parser(name)
    try:
        args = parser.parse_args(rest)
    except SystemExit as stop:  # a refused flag (2) or --help (0): returned, so callers see the status
        return int(stop.code or 0)
    # SIGTERM unwinds like Ctrl-C: pools stop their workers and atomic writes leave no half files.
    signal.signal(signal.SIGTERM, _terminate)
    try:
        with backend_session(args):
            return int(module.run(args) or 0)
    except SlamIrlError as err:
        return refuse(name, err)
    except KeyboardInterrupt:
        print(f"slamirl {name}: stopped; what had finished is kept", file=sys.stderr)
        return 130
