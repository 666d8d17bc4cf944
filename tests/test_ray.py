"""The ray backend: the process pool's results, a killed worker's episode rerun, a bad address refused fast.

One local Ray instance (2 CPUs) serves the module: starting one costs seconds.
"""

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from test_reproduce import TINY

from sb3_slamirl.backends import BackendSettings, RayBackend, ray_endpoint, use_backend
from sb3_slamirl.commands import main
from sb3_slamirl.envs import ActiveSlamEnv, make_env
from sb3_slamirl.episodes import EpisodePool, spread
from sb3_slamirl.errors import ClusterUnreachableError, InvalidSettingError
from sb3_slamirl.io import read_json
from sb3_slamirl.irl import pool_expectations
from sb3_slamirl.irl.expectations import episode_expectations
from sb3_slamirl.policies import TabularQ
from sb3_slamirl.report import write_report
from sb3_slamirl.reproduce import Reproduction

CONFIG = {"width": 160, "height": 120, "frames_per_step": 2, "max_steps": 6}
RAY = BackendSettings("ray")


@pytest.fixture(scope="module")
def ray_cluster():
    with use_backend(RAY, workers=2):
        yield


@pytest.fixture(scope="module")
def model():
    env = ActiveSlamEnv("map1", **CONFIG)
    # An untrained table explores with its own seeded RNG: the episodes depend on the model's zip alone.
    model = TabularQ("TabularPolicy", env, exploration_rate=0.5)
    env.close()
    return model


def process_episodes(model, episodes):
    with EpisodePool(1, env_factory=make_env) as pool:
        return pool_expectations(pool, model, CONFIG, episodes, gamma=0.9)


def assert_same_episodes(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.lengths, y.lengths)
        np.testing.assert_array_equal(x.episode_mus, y.episode_mus)


def closed_port() -> int:
    with socket.socket() as s:  # a port the kernel just handed out and nothing listens on
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ray_gives_the_process_pools_episodes_in_order(ray_cluster, model):
    episodes = spread(["map1", "map2"], 4, seed=5)
    finished = []
    with EpisodePool(2, env_factory=make_env) as pool:
        assert isinstance(pool.backend, RayBackend)
        on_ray = pool_expectations(pool, model, CONFIG, episodes, 0.9, on_result=lambda i, _: finished.append(i))
        # A job's own exception reaches the caller as it is, not wrapped by Ray.
        with pytest.raises(ValueError, match="unknown map"):
            pool.map(episode_expectations, [(None, CONFIG, "nowhere", 0, 0.9, False, make_env)])
        # The actors run as nice as this process, as the process pool's workers do (Ray's default adds 15).
        assert pool.map(os.nice, [(0,), (0,)]) == [os.nice(0)] * 2
    assert sorted(finished) == [0, 1, 2, 3]
    assert_same_episodes(process_episodes(model, episodes), on_ray)


def test_a_killed_worker_has_its_episode_rerun_with_the_same_result(ray_cluster, model):
    episodes = spread(["map1"], 3, seed=11)
    with EpisodePool(1, env_factory=make_env) as pool:
        [pid] = pool.backend.worker_pids()

        def kill(i, _):
            if i == 0:  # the actor has started episode 1, queued behind episode 0
                os.kill(pid, signal.SIGKILL)

        on_ray = pool_expectations(pool, model, CONFIG, episodes, 0.9, on_result=kill)
        assert pool.backend.worker_pids() != [pid], "the worker was not killed"
    assert_same_episodes(process_episodes(model, episodes), on_ray)


def test_reproduce_on_ray_gives_the_process_backends_report(ray_cluster, tmp_path):
    # The profile of tests/test_reproduce.py, every stage on each backend, with the ladder rows that navigate
    # with a learnt model: a table's Q (paper) and a Q over cells (learnt).
    reports, profile = {}, replace(TINY, ladder=("paper", "learnt"))
    for backend in ("process", "ray"):  # 1 worker: a process's episodes in this one, a Ray actor's in its own
        with use_backend(BackendSettings(backend)):
            run = Reproduction(tmp_path / backend, profile, workers=1, label="tiny", certify_dir=None)
            write_report(run, run.run())
        report = read_json(tmp_path / backend / "report.json")
        # When it ran and for how long differ between two runs of the same thing; nothing else may.
        del report["stage_seconds"], report["provenance"]["started"], report["provenance"]["finished"]
        reports[backend] = report
    assert reports["ray"] == reports["process"]
    assert reports["ray"]["table3"] and reports["ray"]["fig3"]["agents"]


def test_an_unreachable_address_fails_fast_with_one_line(tmp_path, capsys):
    address = f"127.0.0.1:{closed_port()}"
    start = time.perf_counter()
    with pytest.raises(ClusterUnreachableError, match=f"no Ray cluster answers at {address}"):
        with use_backend(BackendSettings("ray", address)):
            pass
    argv = ["collect", "-n", "5", "--out", str(tmp_path / "data"), "--backend", "ray", "--ray-address", address]
    assert main(argv) == 2
    assert time.perf_counter() - start < 20
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"slamirl collect: error: no Ray cluster answers at {address}")
    assert not (tmp_path / "data").exists(), "nothing is written before the cluster answers"


def test_backend_settings_are_checked(capsys):
    assert ray_endpoint("10.0.0.5") == ("10.0.0.5", 6379)
    assert ray_endpoint("ray://head:10002") == ("head", 10002)
    assert ray_endpoint("auto") is None
    with pytest.raises(InvalidSettingError, match="expected host:port"):
        ray_endpoint("head:port")
    assert main(["expert", "--ray-address", "127.0.0.1:1"]) == 2
    assert "needs the ray backend (--backend ray)" in capsys.readouterr().err


def test_navigate_runs_on_ray_as_on_the_process_backend(ray_cluster, tmp_path):
    runs = {}
    for backend in ("process", "ray"):
        out = tmp_path / f"{backend}.json"
        argv = ["navigate", "--map", "map2", "--runs", "2", "--workers", "2", "--backend", backend, "--json", str(out)]
        assert main([*argv, "--width", "160", "--height", "120"]) == 0
        timings = ("wall_time_s", "decision_time_s")
        runs[backend] = [{k: v for k, v in run.items() if k not in timings} for run in read_json(out)]
    assert [run["seed"] for run in runs["ray"]] == [0, 1]
    assert runs["ray"] == runs["process"]


def test_sigterm_stops_a_ray_run_like_ctrl_c(tmp_path):
    # ray.init installs a SIGTERM handler that aborts the process; the command's own must survive it.
    out = tmp_path / "data"
    argv = ["collect", "--out", str(out), "-n", "400", "--maps", "map1", "--backend", "ray", "--no-progress"]
    run = subprocess.Popen([sys.executable, "-m", "sb3_slamirl.commands", *argv], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "config.json").exists():  # written once Ray is up, before the first episode
            assert time.monotonic() < deadline and run.poll() is None, "the collection did not start"
            time.sleep(0.2)
        run.send_signal(signal.SIGTERM)
        assert run.wait(timeout=60) == 130
        assert "stopped; what had finished is kept" in run.stderr.read()
    finally:
        if run.poll() is None:
            run.kill()
