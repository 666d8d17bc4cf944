"""Episodes in parallel: a process pool whose workers keep their envs and models between jobs.

Every stage after the collection (μ_E, each IRL iteration's μ, Fig. 3, Table 3) runs many single
episodes with the tracker in the loop, each seeded on its own, so they are independent and their
results do not depend on which process ran them or in what order. Building a pybullet world takes
about a second and a model must be loaded once, so each worker keeps one env per (settings, map)
and the last models it was sent.

    with EpisodePool(workers=2) as pool:
        parts = pool.expectations(model, config, [("map1", 0), ("map2", 1)], gamma=0.9)

With ``workers=1`` every job runs in this process, on envs this pool keeps.
"""

from __future__ import annotations

import hashlib
import io
import json
import multiprocessing
import os
import pickle
from collections.abc import Callable, Sequence
from concurrent import futures
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

EnvFactory = Callable[[dict[str, Any], str], Any]
"""Builds an env from settings and a map name."""

_ENVS: dict[tuple[Any, str, str], Any] = {}
_MODELS: dict[str, Any] = {}
_MODEL_CACHE_SIZE = 4


def portable(model: Any) -> tuple[str, Any, Any]:
    """A form of ``model`` that pickles cheaply: an SB3 algorithm travels as its saved zip bytes.

    :param model: an SB3 ``BaseAlgorithm`` (``TabularQ``, ``DQN``), or any picklable object with
        ``predict`` (e.g. :class:`sb3_slamirl.irl.RandomPolicy`).
    :return: ``(key, class, payload)``; workers load each key once.
    """
    if isinstance(model, BaseAlgorithm):
        buffer = io.BytesIO()
        model.save(buffer)
        blob = buffer.getvalue()
        return hashlib.sha1(blob).hexdigest(), type(model), blob
    return hashlib.sha1(pickle.dumps(model)).hexdigest(), None, model


def spread(maps: Sequence[str], n_episodes: int, seed: int) -> list[tuple[str, int]]:
    """The episodes ``(map, seed)`` of every stage: episode ``e`` on ``maps[e % len(maps)]``, seed ``seed + e``."""
    if not maps:
        raise ValueError("no maps to spread episodes over")
    return [(maps[e % len(maps)], seed + e) for e in range(n_episodes)]


def cached_model(ref: tuple[str, Any, Any]) -> Any:
    """The model of a :func:`portable` reference, loaded once per process."""
    key, cls, payload = ref
    if key not in _MODELS:
        if len(_MODELS) >= _MODEL_CACHE_SIZE:
            _MODELS.pop(next(iter(_MODELS)))
        _MODELS[key] = payload if cls is None else cls.load(io.BytesIO(payload))
    return _MODELS[key]


def cached_env(config: dict[str, Any], map_name: str, env_factory: EnvFactory | None = None) -> Any:
    """``env_factory(config, map_name)``, built once per process.

    :param config: env settings, e.g. a collection's ``config.json``.
    :param map_name: the map.
    :param env_factory: a module-level function; None is :func:`sb3_slamirl.expert.make_env` (ActiveSlam).
    """
    if env_factory is None:
        from sb3_slamirl.expert import make_env as env_factory
    key = (env_factory, json.dumps(config, sort_keys=True, default=str), map_name)
    if key not in _ENVS:
        _ENVS[key] = env_factory(config, map_name)
    return _ENVS[key]


def close_envs() -> None:
    """Close this process's cached envs."""
    for env in _ENVS.values():
        env.close()
    _ENVS.clear()


def episode_expectations(
    ref: tuple[str, Any, Any],
    config: dict[str, Any],
    map_name: str,
    seed: int,
    gamma: float,
    deterministic: bool,
    env_factory: EnvFactory | None,
) -> Any:
    """μ of one episode of the referenced model on ``map_name``, reset with ``seed``."""
    from sb3_slamirl.irl import feature_expectations

    env = cached_env(config, map_name, env_factory)
    return feature_expectations(env, cached_model(ref), 1, gamma, seed=seed, deterministic=deterministic)


def _init_worker() -> None:
    # Workers share the machine's cores; each should not also spawn a thread per core.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)


class EpisodePool:
    """Run independent jobs, e.g. single episodes, over ``workers`` processes.

    :param workers: processes; 1 runs every job in this process.
    :param env_factory: builds the episodes' env from ``(config, map_name)``; a module-level function,
        so that workers can import it. None builds ActiveSlam envs (:func:`sb3_slamirl.expert.make_env`).
    """

    def __init__(self, workers: int = 1, env_factory: EnvFactory | None = None) -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers = workers
        self.env_factory = env_factory
        self._pool: futures.ProcessPoolExecutor | None = None
        if workers > 1:
            context = multiprocessing.get_context("spawn")  # a forked pybullet client is not safe to use
            self._pool = futures.ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker)

    def __enter__(self) -> EpisodePool:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Stop the workers, or close the in-process envs."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        else:
            close_envs()

    def map(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], on_result: Callable[[int, Any], None] | None = None
    ) -> list[Any]:
        """``[fn(*job) for job in jobs]``, in order, computed in parallel.

        :param fn: a module-level function (workers import it by name).
        :param jobs: argument tuples.
        :param on_result: called with ``(index, result)`` as each job finishes, e.g. for progress.
        """
        results: list[Any] = [None] * len(jobs)
        if self._pool is None:
            for i, job in enumerate(jobs):
                results[i] = fn(*job)
                if on_result is not None:
                    on_result(i, results[i])
            return results
        pending = {self._pool.submit(fn, *job): i for i, job in enumerate(jobs)}
        try:
            for done in futures.as_completed(pending):
                i = pending[done]
                results[i] = done.result()
                if on_result is not None:
                    on_result(i, results[i])
        except BaseException:
            for job in pending:
                job.cancel()
            raise
        return results

    def expectations(
        self,
        model: Any,
        config: dict[str, Any],
        episodes: Sequence[tuple[str, int]],
        gamma: float,
        deterministic: bool = False,
        on_result: Callable[[int, Any], None] | None = None,
    ) -> list[Any]:
        """μ of each single episode ``(map, seed)`` of ``model``, one :class:`FeatureExpectations` each, in order.

        :param model: anything with SB3's ``predict``; an SB3 algorithm is sent to the workers as its zip.
        :param config: env settings, e.g. the collection's ``config.json``.
        :param episodes: ``(map name, reset seed)`` of each episode.
        :param gamma: discount factor of μ.
        :param deterministic: greedy actions instead of the model's own exploration.
        :param on_result: called with ``(index, FeatureExpectations)`` as each episode finishes.
        """
        ref = portable(model) if self._pool is not None else (f"local-{id(model)}", None, model)
        jobs = [(ref, config, map_name, seed, gamma, deterministic, self.env_factory) for map_name, seed in episodes]
        try:
            return self.map(episode_expectations, jobs, on_result)
        finally:
            if self._pool is None:
                _MODELS.pop(ref[0], None)
