"""Episodes in parallel: a pool whose workers, processes or Ray actors, keep their envs and models between jobs.

Every stage (the collection, μ_E, each IRL iteration's μ, Fig. 3, Table 3) runs many single
episodes with the tracker in the loop, each seeded on its own, so they are independent and their
results do not depend on which process ran them or in what order. Building a pybullet world takes
about a second and a model must be loaded once, so a job fetches its env with :func:`cached_env`
(one per env factory, settings and map, per process) and its model with :func:`cached_model`.
The pool knows no stage: the caller passes the job function and the env factory; where the
workers run is the backend's business (:mod:`sb3_slamirl.backends`).

    with EpisodePool(workers=2, env_factory=make_env) as pool:
        parts = sb3_slamirl.irl.pool_expectations(pool, model, config, [("map1", 0), ("map2", 1)], gamma=0.9)

With the process backend and ``workers=1`` every job runs in this process, on envs this process keeps.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import pickle
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_slamirl.backends import Backend, BackendSettings, current_settings, make_backend

EnvFactory = Callable[[str, dict[str, Any]], Any]
"""Builds an env from a map name and settings, as :func:`sb3_slamirl.envs.make_env` does."""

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


def cached_env(config: dict[str, Any], map_name: str, env_factory: EnvFactory) -> Any:
    """``env_factory(map_name, config)``, built once per process.

    :param config: env settings, e.g. a collection's ``config.json``.
    :param map_name: the map.
    :param env_factory: a module-level function (workers import it by name), e.g.
        :func:`sb3_slamirl.envs.make_env`.
    """
    key = (env_factory, json.dumps(config, sort_keys=True, default=str), map_name)
    if key not in _ENVS:
        _ENVS[key] = env_factory(map_name, config)
    return _ENVS[key]


def close_envs() -> None:
    """Close this process's cached envs."""
    for env in _ENVS.values():
        env.close()
    _ENVS.clear()


class EpisodePool:
    """Run independent jobs, e.g. single episodes, over ``workers`` workers of a backend.

    A thin front over :mod:`sb3_slamirl.backends`: worker processes of this machine by default,
    Ray actors inside a :func:`~sb3_slamirl.backends.use_backend` block that chose Ray. Results
    come in the jobs' order whatever the backend.

    :param workers: workers; 1 with the process backend runs every job in this process.
    :param env_factory: builds the jobs' envs from ``(map_name, config)`` (see :func:`cached_env`); a
        module-level function, so that workers can import it. Jobs that build no env need none.
    :param backend: the backend's settings; None takes those of the enclosing ``use_backend`` block.
    """

    def __init__(
        self, workers: int = 1, env_factory: EnvFactory | None = None, backend: BackendSettings | None = None
    ) -> None:
        self.workers = workers
        self.env_factory = env_factory
        self.backend: Backend = make_backend(backend or current_settings(), workers)

    def __enter__(self) -> EpisodePool:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: Any) -> None:
        self.close(abort=exc_type is not None)

    def close(self, abort: bool = False) -> None:
        """Stop the workers, or close the in-process envs.

        :param abort: stop running jobs too (an error or Ctrl-C ends the run: waiting for episodes
            whose results nobody will read only delays the exit); jobs that finished are kept.
        """
        self.backend.close(abort)
        if not self.backend.remote:
            close_envs()

    def map(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], on_result: Callable[[int, Any], None] | None = None
    ) -> list[Any]:
        """``[fn(*job) for job in jobs]``, in order, computed in parallel.

        :param fn: a module-level function (workers import it by name).
        :param jobs: argument tuples.
        :param on_result: called with ``(index, result)`` as each job finishes, e.g. for progress.
        """
        return self.backend.map(fn, jobs, on_result)

    @contextlib.contextmanager
    def shared(self, model: Any) -> Iterator[tuple[str, Any, Any]]:
        """A reference to ``model`` that jobs resolve with :func:`cached_model`, for as long as the block runs.

        Workers get the :func:`portable` form (Ray ships it to the cluster once per ``map``); in this
        process the model itself is kept under a local key, dropped afterwards so that a later model
        cannot be confused with it.

        :param model: anything with SB3's ``predict``.
        """
        remote = self.backend.remote
        ref = portable(model) if remote else (f"local-{id(model)}", None, model)
        try:
            yield ref
        finally:
            if not remote:
                _MODELS.pop(ref[0], None)

    def stream(
        self,
        fn: Callable[..., Any],
        jobs: Iterator[tuple],
        wanted: Callable[[int], bool],
        on_result: Callable[[Any], None],
    ) -> None:
        """Run ``fn(*job)`` for jobs drawn from ``jobs`` for as long as ``wanted(in_flight)`` says more are needed.

        For work whose amount is known only as results come in (a collection records episodes
        until it holds enough transitions): a job is started only while ``wanted`` holds, at most
        ``workers`` at a time, and ``on_result`` sees every result, in the order they finish.

        :param fn: a module-level function (workers import it by name).
        :param jobs: argument tuples, drawn one at a time.
        :param wanted: given the number of jobs running, whether to start another.
        :param on_result: called with each result; an exception it raises stops the pool.
        """
        self.backend.stream(fn, jobs, wanted, on_result)
