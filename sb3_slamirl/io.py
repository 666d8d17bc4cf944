"""Atomic artefact writing: a file is either the old one or the complete new one, never half."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_slamirl.errors import ArtifactError, MissingArtifactError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    :param path: the final destination. Its parent folder is created if missing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + "".join(path.suffixes), dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp creates 0600; artefacts get the usual mode
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def remove_atomic_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Delete the temporaries that :func:`atomic_path` writes killed mid-way left in ``folder`` and below.

    Only for a folder that one run writes at a time (a resumed run's own): a live write's temporary
    looks the same.

    :param folder: the folder; nothing happens when it does not exist.
    :return: the paths removed.
    """
    # atomic_path's names: "." + the file's name + mkstemp's random part + ".tmp" + the file's suffixes
    stale = [path for path in Path(folder).rglob(".*.tmp*") if path.is_file()]
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def write_together(
    folder: str | os.PathLike, writers: Mapping[str, Callable[[Path], None]], remove: Sequence[str] = ()
) -> None:
    """Write files that belong together (a model and its μ) into ``folder`` only once all are complete.

    Each writer fills its file in a staging folder beside ``folder``; a writer that raises leaves
    ``folder`` as it was. Then the files are renamed into place, and the files named in ``remove``,
    which would no longer match them, are deleted.

    :param folder: the destination, created if missing.
    :param writers: file name → function writing that file at the path it is given.
    :param remove: names of files in ``folder`` that the new ones make stale.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        for name, write in writers.items():
            write(staging / name)
        folder.mkdir(exist_ok=True)
        for name in writers:
            os.chmod(staging / name, 0o666 & ~_umask())
            os.replace(staging / name, folder / name)
        for name in remove:
            (folder / name).unlink(missing_ok=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")


def read_json(path: str | os.PathLike, what: str = "file") -> Any:
    """Read JSON, raising a clear error when the file is missing or corrupt.

    :param what: a description used in error messages, e.g. ``"IRL checkpoint"``.
    :raises MissingArtifactError: no file there.
    :raises ArtifactError: a file that is not JSON (e.g. truncated by a kill).
    """
    path = Path(path)
    if not path.is_file():
        raise MissingArtifactError(f"{what} not found: {path}")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ArtifactError(f"{what} {path} is corrupt (not valid JSON): {err}") from err


def readable(*paths: str | os.PathLike) -> bool:
    """True when every path exists and every JSON among them parses: an artefact a later run can reuse."""
    for path in map(Path, paths):
        if not path.is_file():
            return False
        if path.suffix == ".json":
            try:
                read_json(path)
            except ValueError:
                return False
    return True


def write_npz(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """Write arrays to a compressed ``.npz``, atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot serialise {type(value).__name__} to JSON")
