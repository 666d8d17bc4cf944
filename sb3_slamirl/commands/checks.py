"""Argument types of the ``slamirl`` commands: every value is checked while the flags are parsed.

A rejected value never reaches a stage, so nothing is written or computed for it: argparse turns
the ``argparse.ArgumentTypeError`` raised here into one line on stderr and exit status 2
(:class:`sb3_slamirl.commands.OneLineParser`). The checks of what an input folder holds, which
need the file system rather than the flag alone, are the ``require_*`` functions; they raise
:mod:`sb3_slamirl.errors` types, which the command line prints the same way.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

from sb3_slamirl.errors import ArtifactError, MissingArtifactError


def _number(text: str, kind: type) -> float | int:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected {'an integer' if kind is int else 'a number'}, got {text!r}"
        ) from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def integer(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[low, high]`` (no upper bound when ``high`` is None)."""

    def parse(text: str) -> int:
        value = int(_number(text, int))
        if value < low or (high is not None and value > high):
            wanted = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
        return value

    parse.__name__ = "integer"  # argparse names the type in its messages
    return parse


def real(
    low: float, high: float | None = None, *, open_low: bool = False, open_high: bool = False
) -> Callable[[str], float]:
    """An argparse type: a finite number in the interval from ``low`` to ``high`` (ends open as asked)."""

    def parse(text: str) -> float:
        value = float(_number(text, float))
        too_low = value <= low if open_low else value < low
        too_high = high is not None and (value >= high if open_high else value > high)
        if too_low or too_high:
            left, right = "(" if open_low else "[", ")" if open_high or high is None else "]"
            raise argparse.ArgumentTypeError(
                f"expected a finite number in {left}{low}, {'inf' if high is None else high}{right}, got {text!r}"
            )
        return value

    parse.__name__ = "number"
    return parse


count = integer(1)
"""Episodes, runs, workers, iterations, steps: at least 1."""
natural = integer(0)
"""Seeds and counts where 0 means "none": at least 0 (numpy refuses negative seeds)."""
probability = real(0.0, 1.0)
"""ε-greedy rates."""
discount = real(0.0, 1.0, open_low=True, open_high=True)
"""γ in (0, 1): 1 would make the discounted sums of an endless absorbing state diverge."""
non_negative = real(0.0)
"""Noise σ, jitter, tolerances."""
positive = real(0.0, open_low=True)
"""Radii, thresholds' ε."""


def pixels(text: str) -> int:
    """An argparse type: an image side the camera supports."""
    from sb3_slamirl.envs.world import MAX_RESOLUTION, MIN_RESOLUTION

    return integer(MIN_RESOLUTION, MAX_RESOLUTION)(text)


def map_name(text: str) -> str:
    """An argparse type: a built-in map name."""
    from sb3_slamirl.envs import MAP_NAMES

    if text not in MAP_NAMES:
        raise argparse.ArgumentTypeError(f"expected one of {', '.join(MAP_NAMES)}, got {text!r}")
    return text


def map_ref(text: str) -> str:
    """An argparse type: a built-in map name, or an existing ``.json`` / ``.py`` map file."""
    from sb3_slamirl.envs import MAP_NAMES

    if text in MAP_NAMES or (Path(text).suffix in (".json", ".py") and Path(text).is_file()):
        return text
    raise argparse.ArgumentTypeError(
        f"expected one of {', '.join(MAP_NAMES)} or an existing .json/.py map file, got {text!r}"
    )


def _writable(path: Path) -> bool:
    """Whether ``path`` (a folder or file to be) can be created or written: its nearest existing ancestor allows it."""
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            return False
        probe = probe.parent
    return probe.is_dir() and os.access(probe, os.W_OK | os.X_OK) if probe != path else os.access(path, os.W_OK)


def out_dir(text: str) -> Path:
    """An argparse type: an output folder that exists as a writable folder or can be created."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"expected a folder, got the file {text!r}")
    if not _writable(path):
        raise argparse.ArgumentTypeError(f"expected a folder that can be written, got {text!r}")
    return path


def out_file(text: str) -> Path:
    """An argparse type: an output file that can be written (its folder exists or can be created)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"expected a file, got the folder {text!r}")
    if not _writable(path):
        raise argparse.ArgumentTypeError(f"expected a file that can be written, got {text!r}")
    return path


def existing_file(text: str) -> Path:
    """An argparse type: a file that exists (``.zip`` may be left off, as SB3's ``load`` allows)."""
    path = Path(text)
    if path.is_file() or (path.suffix == "" and path.with_suffix(".zip").is_file()):
        return path
    raise argparse.ArgumentTypeError(f"expected an existing file, got {text!r}")


def require_dataset(path: str | os.PathLike) -> Path:
    """The Minari dataset of a collection folder (or the dataset itself), checked to open.

    :param path: ``slamirl collect``'s folder or its ``dataset``.
    :raises MissingArtifactError: no dataset there.
    :raises ArtifactError: a dataset that does not open.
    """
    from sb3_slamirl.artifacts import resolve_dataset
    from sb3_slamirl.data import read_metadata

    dataset = resolve_dataset(path)
    if not dataset.is_dir():
        raise MissingArtifactError(f"--data {path}: expected a collection folder or its dataset; run `slamirl collect`")
    try:
        read_metadata(dataset)
    except (OSError, ValueError, KeyError) as err:
        raise ArtifactError(f"--data {path}: the dataset {dataset} does not open ({err})") from err
    return dataset


def require_collection(path: str | os.PathLike) -> Path:
    """A collection folder whose ``config.json`` (the env settings every later stage reuses) reads.

    :param path: ``slamirl collect``'s folder, or the ``dataset`` folder inside it.
    :raises MissingArtifactError: no ``config.json`` there, so the env's settings are unknown.
    :raises ArtifactError: one that does not parse.
    """
    from sb3_slamirl.io import read_json

    path = Path(path)
    folder = path.parent if path.name == "dataset" else path
    read_json(folder / "config.json", f"--data {path}: the collection's settings (run slamirl collect)")
    return folder


def require_expert(path: str | os.PathLike) -> Path:
    """An expert folder holding a readable ``mu_expert.json``.

    :param path: ``slamirl expert``'s folder.
    :raises MissingArtifactError: no ``mu_expert.json`` there.
    :raises ArtifactError: one that does not parse.
    """
    from sb3_slamirl.io import read_json

    path = Path(path)
    read_json(path / "mu_expert.json", f"--expert {path}: the expert's feature expectations (run slamirl expert)")
    return path
