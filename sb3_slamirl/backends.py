"""Where a stage's jobs run: worker processes on this machine, or Ray actors on a cluster.

Both backends have one contract, which :class:`sb3_slamirl.episodes.EpisodePool` fronts: ``map``
(every job, results in the jobs' order) and ``stream`` (jobs drawn while more are wanted). Each
worker, a process or an actor, lives as long as its pool and keeps the envs and models its jobs
cached (``cached_env``, ``cached_model``), so only the first episode on a map builds a world. The
jobs are seeded and independent, so the results do not depend on the backend.

The backend is chosen for a whole run with :func:`use_backend` (the ``slamirl`` commands'
``--backend``); every pool built inside the block uses it, so stage code names no backend::

    with use_backend(BackendSettings("ray"), workers=4):
        train_expert(config)  # its EpisodePool runs 4 Ray actors

With Ray, every argument object that the jobs share (a model, the env settings, the job function)
goes to the object store once per ``map`` or ``stream`` call, not once per job; a worker killed
mid-job is restarted and the job rerun (:data:`TASK_RETRIES`).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent import futures
from dataclasses import dataclass
from typing import Any, Protocol

from sb3_slamirl.errors import BackendError, ClusterUnreachableError, InvalidSettingError

BACKENDS = ("process", "ray")
"""The backends: ``process`` (this machine's processes, the default) and ``ray`` (a Ray cluster)."""

RAY_PORT = 6379
"""The port of a Ray head node (``ray start --head``'s default) when an address names none."""
RAY_CLIENT_PORT = 10001
"""The Ray Client server's default port, for ``ray://`` addresses."""
TASK_RETRIES = 3
"""Times a job is rerun after its Ray worker died; one more death fails the stage."""
LOCAL_OBJECT_STORE_BYTES = 512 * 2**20
"""Object store of a local Ray instance: the stages ship models of kilobytes and small results."""


@dataclass(frozen=True)
class BackendSettings:
    """Which backend runs the jobs, and how to reach it.

    :param name: one of :data:`BACKENDS`.
    :param address: a Ray cluster to join (``host:port``, ``ray://host:port`` or ``auto``); None
        starts a local Ray instance with as many CPUs as workers.
    :param verbose: let Ray log to the terminal (its workers' output included); quiet otherwise.
    :param connect_timeout: seconds to wait for the cluster's address to answer.
    """

    name: str = "process"
    address: str | None = None
    verbose: bool = False
    connect_timeout: float = 5.0

    def validate(self) -> None:
        """:raises InvalidSettingError: an unknown backend, or an address without the ray backend."""
        if self.name not in BACKENDS:
            raise InvalidSettingError(f"backend {self.name!r}: expected one of {list(BACKENDS)}")
        if self.address is not None and self.name != "ray":
            raise InvalidSettingError(f"a Ray address ({self.address}) needs the ray backend (--backend ray)")


class Backend(Protocol):
    """What :class:`~sb3_slamirl.episodes.EpisodePool` asks of a backend."""

    workers: int
    remote: bool
    """Whether jobs run in other processes (then models travel in :func:`~sb3_slamirl.episodes.portable` form)."""

    def map(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], on_result: Callable[[int, Any], None] | None = None
    ) -> list[Any]:
        """``[fn(*job) for job in jobs]``, in order; ``on_result(index, result)`` as each finishes."""
        ...

    def stream(
        self,
        fn: Callable[..., Any],
        jobs: Iterator[tuple],
        wanted: Callable[[int], bool],
        on_result: Callable[[Any], None],
    ) -> None:
        """``fn(*job)`` for jobs drawn while ``wanted(in_flight)`` holds, at most ``workers`` at a time."""
        ...

    def close(self, abort: bool = False) -> None:
        """Stop the workers; ``abort`` stops running jobs too."""
        ...


_CURRENT = BackendSettings()


def current_settings() -> BackendSettings:
    """The backend settings of the enclosing :func:`use_backend` block (the process backend outside any)."""
    return _CURRENT


@contextlib.contextmanager
def use_backend(settings: BackendSettings, workers: int = 1) -> Iterator[None]:
    """Run every pool built inside the block on ``settings``' backend.

    With Ray this connects first, so that a bad address fails before any work starts, and
    disconnects afterwards if it started the connection (a Ray instance started by the caller is
    left as it was).

    :param settings: the backend.
    :param workers: CPUs of the local Ray instance started when ``settings`` names no address.
    :raises InvalidSettingError: bad settings.
    :raises ClusterUnreachableError: no Ray cluster answers at the address.
    :raises BackendError: Ray is not installed.
    """
    global _CURRENT
    settings.validate()
    started = settings.name == "ray" and connect_ray(settings, workers)
    previous, _CURRENT = _CURRENT, settings
    try:
        yield
    finally:
        _CURRENT = previous
        if started:
            _ray().shutdown()


_KEPT: dict[int, ProcessBackend] = {}
"""Worker processes kept for the pools of a :func:`keep_workers` block, by their number."""
_KEEPING = False


@contextlib.contextmanager
def keep_workers() -> Iterator[None]:
    """Inside the block, the process backend's pools of one size run on the same worker processes.

    A stage's pool otherwise starts its workers (each imports torch and the package, seconds under
    load), builds its envs in them and stops them at its end; ``slamirl reproduce`` runs five stages in
    a row, and the workers' env and model caches carry over from one stage to the next. Every job is
    seeded and every env reset with its seed, so results do not depend on which process ran them.
    A pool closed by an error (``abort``) stops the kept workers; the next pool starts new ones.
    """
    global _KEEPING
    previous, _KEEPING = _KEEPING, True
    try:
        yield
    finally:
        _KEEPING = previous
        if not previous:
            for backend in _KEPT.values():
                backend.kept = False
                backend.close()
            _KEPT.clear()


def make_backend(settings: BackendSettings, workers: int) -> Backend:
    """A backend of ``workers`` workers as ``settings`` say (inside :func:`keep_workers`, kept processes).

    :raises InvalidSettingError: ``workers`` below 1, or bad settings.
    """
    if workers < 1:
        raise InvalidSettingError(f"workers must be at least 1, got {workers}")
    settings.validate()
    if settings.name == "ray":
        return RayBackend(workers, settings)
    if _KEEPING and workers > 1:
        kept = _KEPT.get(workers)
        if kept is None or not kept.usable:  # first use, or aborted or broken since
            if kept is not None:
                kept.close(abort=True)
            kept = _KEPT[workers] = ProcessBackend(workers)
            kept.kept = True
        return kept
    return ProcessBackend(workers)


def _limit_threads() -> None:
    # Workers share the machine's cores; each should not also spawn a thread per core.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2
    import torch
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    # The variable above comes too late for the BLAS libraries that numpy, scipy and torch loaded when
    # this process imported the job's module: each kept a thread per core, and the tracker's epipolar
    # search (an (N, 3) @ (3, M) product) woke them in every worker, so two workers ran four BLAS
    # threads on two cores (issue 15). Their thread count is set here instead, for the process's life.
    threadpool_limits(1)


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _init_worker(parent: int) -> None:
    _stop_with(parent)
    _limit_threads()


def _stop_with(parent: int) -> None:
    """End this worker as soon as process ``parent`` is gone, so that a killed run writes nothing more.

    A parent killed with SIGKILL runs no cleanup, and a worker blocked on its job queue would live on.
    On Linux the kernel kills the worker with its parent (``PR_SET_PDEATHSIG``); a watcher thread
    covers other systems and a parent that died before this ran (the worker is then re-parented).
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=watch, name="stop-with-parent", daemon=True).start()


class ProcessBackend:
    """Jobs over ``workers`` spawned processes of this machine; with 1 worker, in this process.

    :param workers: processes; 1 runs every job in this process.
    """

    def __init__(self, workers: int = 1) -> None:
        self.workers = workers
        self.remote = workers > 1
        self.kept = False  # inside keep_workers: a plain close leaves the workers for the next pool
        self._pool: futures.ProcessPoolExecutor | None = None
        if self.remote:
            context = multiprocessing.get_context("spawn")  # a forked pybullet client is not safe to use
            self._pool = futures.ProcessPoolExecutor(
                workers, mp_context=context, initializer=_init_worker, initargs=(os.getpid(),)
            )

    @property
    def usable(self) -> bool:
        """Whether jobs can still be submitted: not closed, and no worker died (which breaks the executor)."""
        return self._pool is not None and not getattr(self._pool, "_broken", False)

    def close(self, abort: bool = False) -> None:
        """Stop the worker processes.

        :param abort: stop running jobs too (an error or Ctrl-C ends the run: waiting for episodes
            whose results nobody will read only delays the exit); jobs that finished are kept. Kept
            workers (:func:`keep_workers`) stop only on ``abort``.
        """
        if self._pool is None or (self.kept and not abort):
            return
        processes = list((self._pool._processes or {}).values())  # the executor has no public handle
        self._pool.shutdown(wait=not abort, cancel_futures=True)
        if abort:
            for process in processes:
                process.terminate()
            for process in processes:
                process.join(timeout=5)
        self._pool = None

    def map(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], on_result: Callable[[int, Any], None] | None = None
    ) -> list[Any]:
        """See :meth:`Backend.map`."""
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

    def stream(
        self,
        fn: Callable[..., Any],
        jobs: Iterator[tuple],
        wanted: Callable[[int], bool],
        on_result: Callable[[Any], None],
    ) -> None:
        """See :meth:`Backend.stream`."""
        if self._pool is None:
            while wanted(0):
                on_result(fn(*next(jobs)))
            return
        in_flight: set[futures.Future] = set()
        try:
            while True:
                while len(in_flight) < self.workers and wanted(len(in_flight)):
                    in_flight.add(self._pool.submit(fn, *next(jobs)))
                if not in_flight:
                    return
                finished, in_flight = futures.wait(in_flight, return_when=futures.FIRST_COMPLETED)
                for done in finished:
                    on_result(done.result())
        except BaseException:
            for job in in_flight:
                job.cancel()
            raise


def _ray() -> Any:
    """The ``ray`` module, imported only when the ray backend is used (it is an optional extra)."""
    # Nothing leaves the cluster: no usage statistics (set before Ray reads it, at import).
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError as err:
        raise BackendError(f"the ray backend needs Ray: pip install 'sb3-slamirl[ray]' ({err})") from err
    return ray


def ray_endpoint(address: str) -> tuple[str, int] | None:
    """The ``(host, port)`` a Ray address connects to; None for ``auto`` (the cluster this node belongs to).

    :param address: ``host``, ``host:port`` (a head node, port :data:`RAY_PORT` if none) or
        ``ray://host[:port]`` (a Ray Client server, port :data:`RAY_CLIENT_PORT` if none).
    :raises InvalidSettingError: an address of another form.
    """
    if address == "auto":
        return None
    client = address.startswith("ray://")
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":") if ":" in rest else (rest, "", "")
    if not sep:
        host, port = rest, str(RAY_CLIENT_PORT if client else RAY_PORT)
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InvalidSettingError(
            f"Ray address {address!r}: expected host:port, ray://host:port or auto (e.g. 10.0.0.5:{RAY_PORT})"
        )
    return host.strip("[]"), int(port)


def connect_ray(settings: BackendSettings, workers: int) -> bool:
    """Connect this process to Ray, unless it already is; return whether this call connected it.

    The address is always tried first with a plain TCP connection and ``settings.connect_timeout``,
    since Ray itself retries an unreachable address for minutes. Without an address, a local
    instance starts with ``workers`` CPUs.

    :raises ClusterUnreachableError: nothing answers at the address, or it is no Ray cluster.
    :raises BackendError: Ray is not installed.
    """
    ray = _ray()
    endpoint = None if settings.address is None else ray_endpoint(settings.address)
    if endpoint is not None:
        try:
            socket.create_connection(endpoint, timeout=settings.connect_timeout).close()
        except OSError as err:
            raise ClusterUnreachableError(
                f"no Ray cluster answers at {settings.address} ({err}); start one with `ray start --head` "
                "or check --ray-address"
            ) from err
    if ray.is_initialized():
        return False
    quiet = {
        "log_to_driver": settings.verbose,
        "logging_level": logging.INFO if settings.verbose else logging.ERROR,
        "configure_logging": True,
    }
    # ray.init installs a SIGTERM handler that aborts the process; the slamirl commands' own unwinds
    # like Ctrl-C and keeps what finished, so it is put back (only the main thread sets handlers).
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    try:
        if settings.address is None:
            # Ray runs its workers 15 nicer than itself by default: on a shared machine they starved
            # behind everything else, where the process pool's workers run as the command does.
            os.environ.setdefault("RAY_worker_niceness", "0")
            # "local" starts a new instance even where RAY_ADDRESS is set or a `ray start` cluster runs here.
            ray.init(
                address="local",
                num_cpus=workers,
                object_store_memory=LOCAL_OBJECT_STORE_BYTES,
                include_dashboard=False,
                **quiet,
            )
        else:
            try:
                ray.init(address=settings.address, **quiet)
            except (ConnectionError, RuntimeError) as err:
                raise ClusterUnreachableError(
                    f"could not join the Ray cluster at {settings.address}: {err}; a cluster with token "
                    "authentication (ray start's default since Ray 2.59) also needs RAY_AUTH_MODE=token here "
                    "and its token (`ray get-auth-token` on the head, in ~/.ray/auth_token or RAY_AUTH_TOKEN)"
                ) from err
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return True


class _Worker:
    """A Ray actor that runs jobs one after another in its own process, which keeps its caches."""

    def __init__(self) -> None:
        _limit_threads()

    def pid(self) -> int:
        """The actor's process id."""
        return os.getpid()

    def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)``; Ray resolves the object-store references among the arguments first."""
        return fn(*args)


_WORKER_CLASS: Any = None


def _worker_class() -> Any:
    global _WORKER_CLASS
    if _WORKER_CLASS is None:
        _WORKER_CLASS = _ray().remote(num_cpus=1, max_restarts=-1, max_task_retries=TASK_RETRIES)(_Worker)
    return _WORKER_CLASS


_INLINE = (type(None), bool, int, float, str)


class _Shipper:
    """Puts every non-scalar job argument in the object store once, however many jobs take it."""

    def __init__(self, ray: Any) -> None:
        self._ray = ray
        self._refs: dict[int, tuple[Any, Any]] = {}  # id → (the object, kept alive so ids stay unique; its ref)

    def __call__(self, value: Any) -> Any:
        if isinstance(value, _INLINE):
            return value
        if id(value) not in self._refs:
            self._refs[id(value)] = (value, self._ray.put(value))
        return self._refs[id(value)][1]


class RayBackend:
    """Jobs over ``workers`` Ray actors (one CPU each), on the cluster this process is connected to.

    Each actor runs one job at a time and keeps its process, so its cached envs and models, for the
    pool's life. Up to two jobs per actor are queued, so that an actor never waits for the next.

    :param workers: actors.
    :param settings: how to reach the cluster, when this process is not connected yet.
    """

    remote = True
    _QUEUED_PER_WORKER = 2

    def __init__(self, workers: int, settings: BackendSettings | None = None) -> None:
        self._ray = _ray()
        connect_ray(settings or BackendSettings("ray"), workers)
        self.workers = workers
        self._actors = [_worker_class().remote() for _ in range(workers)]

    def worker_pids(self) -> list[int]:
        """The process id of each actor (waits until every actor is up)."""
        return self._ray.get([actor.pid.remote() for actor in self._actors])

    def close(self, abort: bool = False) -> None:
        """Stop the actors, and any job still running on them (``map`` and ``stream`` leave none but
        after an error, so ``abort`` needs nothing more)."""
        for actor in self._actors:
            self._ray.kill(actor, no_restart=True)
        self._actors = []

    def _result(self, ref: Any) -> Any:
        try:
            return self._ray.get(ref)
        except self._ray.exceptions.RayTaskError as err:  # the job's own exception, as a process pool raises it
            raise err.cause from None
        except self._ray.exceptions.RayActorError as err:
            raise BackendError(f"a Ray worker died {TASK_RETRIES + 1} times running one job: {err}") from err

    def _cancel(self, refs: Iterator[Any]) -> None:
        for ref in refs:
            with contextlib.suppress(Exception):  # a job that already finished cannot be cancelled
                self._ray.cancel(ref)

    def map(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], on_result: Callable[[int, Any], None] | None = None
    ) -> list[Any]:
        """See :meth:`Backend.map`."""
        ship = _Shipper(self._ray)
        fn_ref = ship(fn)
        results: list[Any] = [None] * len(jobs)
        todo = iter(range(len(jobs)))
        running: dict[Any, tuple[int, Any]] = {}

        def submit(actor: Any) -> None:
            i = next(todo, None)
            if i is not None:
                running[actor.run.remote(fn_ref, *map(ship, jobs[i]))] = (i, actor)

        try:
            for _ in range(self._QUEUED_PER_WORKER):
                for actor in self._actors:
                    submit(actor)
            while running:
                [done], _ = self._ray.wait(list(running), num_returns=1)
                i, actor = running.pop(done)
                results[i] = self._result(done)
                if on_result is not None:
                    on_result(i, results[i])
                submit(actor)
        except BaseException:
            self._cancel(iter(running))
            raise
        return results

    def stream(
        self,
        fn: Callable[..., Any],
        jobs: Iterator[tuple],
        wanted: Callable[[int], bool],
        on_result: Callable[[Any], None],
    ) -> None:
        """See :meth:`Backend.stream`."""
        ship = _Shipper(self._ray)
        fn_ref = ship(fn)
        idle = list(self._actors)
        running: dict[Any, Any] = {}
        try:
            while True:
                while idle and wanted(len(running)):
                    actor = idle.pop()
                    running[actor.run.remote(fn_ref, *map(ship, next(jobs)))] = actor
                if not running:
                    return
                [done], _ = self._ray.wait(list(running), num_returns=1)
                idle.append(running.pop(done))
                on_result(self._result(done))
        except BaseException:
            self._cancel(iter(running))
            raise
