"""``slamirl collect``: log random-policy transitions on ActiveSlam, with the tracker in the loop.

The paper learns its Q table offline from about 13,500 transitions taken by a random policy with
PTAM running (section 4.1). Episode ``e`` runs on ``maps[e % len(maps)]``, is reset with seed
``seed + e`` and draws its actions from a generator seeded the same way, so a collection is
reproducible whatever the number of workers.

Resumable: each finished episode is written at once, atomically, to ``<out>/chunks/`` (a reset
the tracker could not initialise leaves a ``.skip.json`` marker instead). A restarted collection
with the same settings keeps every chunk and records only what is missing. When the first
episodes hold ``n_transitions`` steps, they are consolidated into the Minari dataset
``<out>/dataset`` (the last episode cut at exactly ``n_transitions``) and ``<out>/summary.json``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import multiprocessing
import os
import re
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_slamirl.data.dataset import INFO_FIELDS, EpisodeRecord, TransitionDataset, write_minari
from sb3_slamirl.io import read_json, write_json, write_npz

DEFAULT_MAPS: tuple[str, ...] = ("map1", "map2", "map3", "map4")
"""The four hand-made textured maps."""

DEFAULT_OUT = Path("logs/data/random")


class CollectionError(RuntimeError):
    """The collection cannot make progress (e.g. the tracker never initialises)."""


MAX_FAILED_RESETS = 20
"""Consecutive resets without tracker initialisation after which collection gives up."""

_CHUNK = re.compile(r"^ep_(\d{6})\.(npz|skip\.json)$")


@dataclass(frozen=True)
class CollectConfig:
    """Settings that decide what is recorded; a resumed collection must match them.

    :param maps: maps visited in turn.
    :param seed: seed of episode 0 (episode ``e`` uses ``seed + e``).
    :param width: image width, pixels.
    :param height: image height, pixels.
    :param max_steps: episode time limit.
    :param frames_per_step: frames tracked per MDP step.
    :param actuation_noise: σ of the env's actuation noise.
    """

    maps: tuple[str, ...] = DEFAULT_MAPS
    seed: int = 0
    width: int = 320
    height: int = 240
    max_steps: int = 200
    frames_per_step: int = 4
    actuation_noise: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {**self.__dict__, "maps": list(self.maps)}

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``ActiveSlamEnv`` (without the map)."""
        return {
            "width": self.width,
            "height": self.height,
            "max_steps": self.max_steps,
            "frames_per_step": self.frames_per_step,
            "actuation_noise": self.actuation_noise,
            "render_mode": None,
        }


# One env per map, per process: building a pybullet world takes seconds, an episode reuses it.
_ENVS: dict[str, Any] = {}
_ENV_KWARGS: dict[str, Any] = {}


def _init_worker(env_kwargs: dict[str, Any]) -> None:
    if env_kwargs != _ENV_KWARGS:  # envs built with other settings must not be reused
        for env in _ENVS.values():
            env.close()
        _ENVS.clear()
        _ENV_KWARGS.clear()
        _ENV_KWARGS.update(env_kwargs)
    # Workers share the machine's cores; each should not also spawn a thread per core.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)


def _env(map_name: str) -> Any:
    if map_name not in _ENVS:
        from sb3_slamirl.envs import ActiveSlamEnv

        _ENVS[map_name] = ActiveSlamEnv(map_name=map_name, **_ENV_KWARGS)
    return _ENVS[map_name]


def record_episode(env: Any, seed: int, map_name: str) -> EpisodeRecord:
    """Run one uniformly random episode and record everything the dataset holds.

    :param env: an ``ActiveSlamEnv`` (reset here with ``seed``).
    :param seed: seed of the reset and of the action draws.
    :param map_name: recorded with the episode.
    :raises RuntimeError: the env could not initialise the tracker at reset.
    """
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    observations, actions, rewards, terms, truncs = [obs], [], [], [], []
    infos: dict[str, list[Any]] = {k: [_info_value(k, info)] for k in INFO_FIELDS}
    while True:
        action = int(rng.integers(env.action_space.n))
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        terms.append(bool(terminated))
        truncs.append(bool(truncated))
        for k in INFO_FIELDS:
            infos[k].append(_info_value(k, info))
        if terminated or truncated:
            break
    return EpisodeRecord(
        observations=np.asarray(observations, dtype=np.float32),
        actions=np.asarray(actions, dtype=np.int64),
        rewards=np.asarray(rewards),
        terminations=np.asarray(terms),
        truncations=np.asarray(truncs),
        infos={k: np.asarray(v, dtype=INFO_FIELDS[k][1]) for k, v in infos.items()},
        seed=seed,
        map_name=map_name,
    )


def _info_value(key: str, info: dict[str, Any]) -> Any:
    """``info[key]`` in the dataset's dtype; reset infos lack the step quantities, which count as zero."""
    shape, dtype = INFO_FIELDS[key]
    if key not in info:
        return np.zeros(shape, dtype=dtype)
    value = info[key]
    if key == "tracker_state":
        from sb3_slamirl.slam.types import TrackingState

        value = TrackingState[value].value if isinstance(value, str) else int(value)
    return np.asarray(value, dtype=dtype)


def _record_chunk(episode: int, seed: int, map_name: str, chunk_dir: str) -> tuple[int, int, str]:
    """Record episode ``episode`` into its chunk file; return (episode, steps, error); steps 0 when skipped."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            record = record_episode(_env(map_name), seed, map_name)
        except RuntimeError as err:  # the tracker did not initialise: skip this seed for good
            write_json(
                Path(chunk_dir) / f"ep_{episode:06d}.skip.json", {"seed": seed, "map": map_name, "error": str(err)}
            )
            return episode, 0, str(err)
    write_npz(Path(chunk_dir) / f"ep_{episode:06d}.npz", **record.to_arrays())
    return episode, len(record), ""


def scan_chunks(chunk_dir: Path) -> dict[int, int]:
    """Steps of each recorded episode (0 for skipped ones); unreadable chunks are removed to be redone.

    :param chunk_dir: the chunk folder.
    """
    lengths: dict[int, int] = {}
    if not chunk_dir.is_dir():
        return lengths
    for path in sorted(chunk_dir.iterdir()):
        match = _CHUNK.match(path.name)
        if match is None:
            continue
        episode = int(match.group(1))
        if match.group(2) != "npz":
            lengths[episode] = 0
            continue
        try:
            with np.load(path) as chunk:
                lengths[episode] = int(chunk["actions"].shape[0])
        except (OSError, ValueError, KeyError) as err:
            warnings.warn(f"removing unreadable chunk {path} ({err}); its episode is recorded again", stacklevel=2)
            path.unlink()
    return lengths


def contiguous_steps(lengths: dict[int, int]) -> tuple[int, int]:
    """Steps in episodes ``0..k-1`` with none missing, and ``k``."""
    total, k = 0, 0
    while k in lengths:
        total += lengths[k]
        k += 1
    return total, k


def collect(
    out: str | os.PathLike = DEFAULT_OUT,
    n_transitions: int = 13_500,
    config: CollectConfig | None = None,
    workers: int = 1,
    progress_bar: bool = True,
) -> dict[str, Any]:
    """Record (or resume recording) ``n_transitions`` random-policy transitions, then write the dataset.

    :param out: output folder; holds ``config.json``, ``chunks/``, ``dataset/`` and ``summary.json``.
    :param n_transitions: transitions in the dataset.
    :param config: what to record; None uses the defaults, or the settings of the collection being resumed.
    :param workers: processes recording episodes in parallel.
    :param progress_bar: show a tqdm bar.
    :return: the summary also written to ``summary.json``.
    :raises ValueError: ``out`` holds a collection made with other settings.
    """
    if n_transitions < 1 or workers < 1:
        raise ValueError(f"n_transitions and workers must be at least 1, got {n_transitions} and {workers}")
    out = Path(out)
    chunk_dir = out / "chunks"
    config_path = out / "config.json"
    if config_path.exists():
        saved = _read_config(config_path)
        if config is not None and config != saved:
            raise ValueError(
                f"{out} holds a collection made with other settings ({saved.to_dict()}); "
                "resume it with the same settings or use another --out"
            )
        config = saved
    config = config or CollectConfig()
    from sb3_slamirl.envs import MAP_NAMES

    unknown = [m for m in config.maps if m not in MAP_NAMES]
    if unknown or not config.maps:
        raise ValueError(f"unknown maps {unknown or config.maps}; valid choices: {list(MAP_NAMES)}")
    write_json(config_path, config.to_dict())
    chunk_dir.mkdir(parents=True, exist_ok=True)

    lengths = scan_chunks(chunk_dir)
    resumed_steps = contiguous_steps(lengths)[0]
    start = time.perf_counter()
    recorded_now = 0
    skipped: list[str] = []
    failed_resets = 0
    bar = _progress(progress_bar, n_transitions, min(resumed_steps, n_transitions))

    def todo():
        episode = 0
        while True:
            if episode not in lengths:
                yield episode
            episode += 1

    def submit_more() -> bool:
        done, _ = contiguous_steps(lengths)
        recorded = [v for v in lengths.values() if v > 0]
        mean_len = float(np.mean(recorded)) if recorded else 1.0
        return done + mean_len * len(in_flight) < n_transitions

    def record_result(episode: int, steps: int, error: str) -> None:
        nonlocal recorded_now, failed_resets
        lengths[episode] = steps
        recorded_now += steps
        failed_resets = failed_resets + 1 if error else 0
        if error:
            skipped.append(f"episode {episode}: {error}")
        if failed_resets >= MAX_FAILED_RESETS:
            raise CollectionError(
                f"the tracker failed to initialise in {failed_resets} episodes in a row (last: {error}); "
                "try other --maps or image sizes"
            )
        bar.update(max(0, min(contiguous_steps(lengths)[0], n_transitions) - bar.n))

    episodes = todo()
    in_flight: dict[Any, int] = {}
    try:
        if workers == 1:
            _init_worker(config.env_kwargs())
            while contiguous_steps(lengths)[0] < n_transitions:
                e = next(episodes)
                record_result(*_record_chunk(e, config.seed + e, config.maps[e % len(config.maps)], str(chunk_dir)))
        else:
            context = multiprocessing.get_context("spawn")
            with futures.ProcessPoolExecutor(
                workers, mp_context=context, initializer=_init_worker, initargs=(config.env_kwargs(),)
            ) as pool:
                try:
                    while contiguous_steps(lengths)[0] < n_transitions or in_flight:
                        while len(in_flight) < workers and submit_more():
                            e = next(episodes)
                            job = pool.submit(
                                _record_chunk, e, config.seed + e, config.maps[e % len(config.maps)], str(chunk_dir)
                            )
                            in_flight[job] = e
                        if not in_flight:
                            continue
                        finished, _ = futures.wait(in_flight, return_when=futures.FIRST_COMPLETED)
                        for job in finished:
                            del in_flight[job]
                            record_result(*job.result())
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    dataset = consolidate(out, n_transitions)
    summary = {
        "config": config.to_dict(),
        "n_transitions": n_transitions,
        "workers": workers,
        "resumed_from_transitions": int(min(resumed_steps, n_transitions)),
        "recorded_this_run": recorded_now,
        "seconds_this_run": seconds,
        "transitions_per_second": recorded_now / seconds if recorded_now else None,
        "skipped_resets": skipped,
        "dataset": str(out / "dataset"),
        **dataset.summary(),
    }
    write_json(out / "summary.json", summary)
    return summary


def consolidate(out: str | os.PathLike, n_transitions: int) -> TransitionDataset:
    """Write ``<out>/dataset`` from the first chunks holding ``n_transitions`` steps.

    :param out: the collection folder.
    :param n_transitions: transitions to keep; the last episode is cut to fit.
    :return: the transitions written.
    """
    from sb3_slamirl.envs import ActiveSlamEnv

    out = Path(out)
    config = _read_config(out / "config.json")
    lengths = scan_chunks(out / "chunks")
    total, k = contiguous_steps(lengths)
    if total < n_transitions:
        raise ValueError(f"{out} holds {total} contiguous transitions, fewer than {n_transitions}: collect more")
    episodes, kept = [], 0
    for e in range(k):
        if kept >= n_transitions:
            break
        if lengths[e] == 0:
            continue
        path = out / "chunks" / f"ep_{e:06d}.npz"
        with np.load(path) as chunk:
            record = EpisodeRecord.from_arrays(chunk, source=str(path))
        record = record.truncated_to(n_transitions - kept)
        episodes.append(record)
        kept += len(record)
    # The dataset stores the env's exact spaces, so build one env to read them.
    env = ActiveSlamEnv(map_name=config.maps[0], **config.env_kwargs())
    try:
        observation_space, action_space = env.observation_space, env.action_space
    finally:
        env.close()
    write_minari(out / "dataset", episodes, observation_space, action_space, {"collect": config.to_dict()})
    return TransitionDataset.from_episodes(episodes)


def collection_config(path: str | os.PathLike) -> dict[str, Any]:
    """The settings in a collection's ``config.json``, or {} when it has none.

    :param path: ``slamirl collect``'s folder, or the ``dataset`` folder inside it.
    """
    path = Path(path)
    config = (path.parent if path.name == "dataset" else path) / "config.json"
    return read_json(config, "collection config") if config.is_file() else {}


def _read_config(path: Path) -> CollectConfig:
    raw = read_json(path, "collection config")
    try:
        return CollectConfig(**{**raw, "maps": tuple(raw["maps"])})
    except (TypeError, KeyError) as err:
        raise ValueError(f"collection config {path} is not of this version: {err}") from err


def _progress(enabled: bool, total: int, initial: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", desc="collect", disable=not enabled, smoothing=0.05)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl collect``."""
    parser.add_argument("-n", "--n-transitions", type=int, default=13_500, help="transitions to record")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="collection folder (resumed if it exists)")
    parser.add_argument("--maps", nargs="+", default=list(DEFAULT_MAPS), help="maps visited in turn")
    parser.add_argument("--seed", type=int, default=0, help="seed of episode 0 (episode e uses seed + e)")
    parser.add_argument("--workers", type=int, default=1, help="processes recording in parallel")
    parser.add_argument("--width", type=int, default=320, help="image width, pixels")
    parser.add_argument("--height", type=int, default=240, help="image height, pixels")
    parser.add_argument("--max-steps", type=int, default=200, help="episode time limit")
    parser.add_argument("--frames-per-step", type=int, default=4, help="frames tracked per step")
    parser.add_argument("--actuation-noise", type=float, default=0.0, help="sigma of the actuation noise")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl collect``."""
    config = CollectConfig(
        maps=tuple(args.maps),
        seed=args.seed,
        width=args.width,
        height=args.height,
        max_steps=args.max_steps,
        frames_per_step=args.frames_per_step,
        actuation_noise=args.actuation_noise,
    )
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
