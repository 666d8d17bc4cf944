"""``--backend``, ``--ray-address`` and ``--ray-log``: where a command's episodes run.

A command adds the options with :func:`add_backend_arguments`; :func:`sb3_slamirl.commands.main`
then runs the command inside :func:`backend_session`, so every pool the stage builds uses the
chosen backend and the stage's code names none.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator

from sb3_slamirl.backends import BACKENDS, BackendSettings, use_backend


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the backend options to a command whose ``--workers`` sets the workers of its pools."""
    group = parser.add_argument_group("backend")
    group.add_argument(
        "--backend",
        choices=BACKENDS,
        default="process",
        help="process: this machine's processes; ray: Ray actors, one per worker (pip install 'sb3-slamirl[ray]')",
    )
    group.add_argument(
        "--ray-address",
        default=None,
        metavar="HOST:PORT",
        help="join this Ray cluster (host:port, ray://host:port or auto); default: start a local Ray "
        "instance with --workers CPUs",
    )
    group.add_argument("--ray-log", action="store_true", help="show Ray's own logs and its workers' output")


@contextlib.contextmanager
def backend_session(args: argparse.Namespace) -> Iterator[None]:
    """Run the block on the backend that ``args`` chose; a command without the options runs as it is.

    :raises InvalidSettingError: ``--ray-address`` without ``--backend ray``.
    :raises ClusterUnreachableError: no Ray cluster answers at ``--ray-address``.
    """
    if not hasattr(args, "backend"):
        yield
        return
    settings = BackendSettings(args.backend, args.ray_address, args.ray_log)
    with use_backend(settings, workers=getattr(args, "workers", 1)):
        yield
