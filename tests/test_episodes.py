import multiprocessing
import time

import numpy as np
import pytest

from sb3_slamirl.backends import keep_workers
from sb3_slamirl.envs import ActiveSlamEnv, make_env
from sb3_slamirl.episodes import EpisodePool, portable, spread
from sb3_slamirl.irl import pool_expectations
from sb3_slamirl.policies import TabularQ

CONFIG = {"width": 160, "height": 120, "frames_per_step": 2, "max_steps": 3}


def test_spread_cycles_maps_with_consecutive_seeds():
    assert spread(["a", "b"], 3, seed=7) == [("a", 7), ("b", 8), ("a", 9)]
    with pytest.raises(ValueError, match="no maps"):
        spread([], 1, 0)
    with pytest.raises(ValueError, match="workers must be at least 1, got 0"):
        EpisodePool(0)


def _exploring_model_and_its_local_episodes() -> tuple[TabularQ, list, list]:
    """An untrained table, two seeded episodes, and their expectations played in this process."""
    env = ActiveSlamEnv("map1", **CONFIG)
    # An untrained table explores with its own seeded RNG: the zip sent to workers must carry everything.
    model = TabularQ("TabularPolicy", env, exploration_rate=0.5)
    env.close()
    episodes = spread(["map1", "map2"], 2, seed=5)
    with EpisodePool(1, env_factory=make_env) as pool:
        local = pool_expectations(pool, model, CONFIG, episodes, gamma=0.9)
    return model, episodes, local


def test_two_workers_give_the_episodes_of_one_process():
    model, episodes, local = _exploring_model_and_its_local_episodes()
    finished = []
    with EpisodePool(2, env_factory=make_env) as pool:
        parallel = pool_expectations(pool, model, CONFIG, episodes, 0.9, on_result=lambda i, _: finished.append(i))
    assert sorted(finished) == [0, 1]
    for a, b in zip(local, parallel):
        np.testing.assert_array_equal(a.lengths, b.lengths)
        np.testing.assert_allclose(a.episode_mus, b.episode_mus)
    assert portable(model)[0] == portable(model)[0], "equal models must share a cache key"


def _children_left(before: set[int], seconds: float = 30.0) -> set[int]:
    """This process's child processes not in ``before``, once they are gone or ``seconds`` have passed
    (a loaded machine takes a while to reap a terminated worker)."""
    deadline = time.monotonic() + seconds
    while (left := {p.pid for p in multiprocessing.active_children()} - before) and time.monotonic() < deadline:
        time.sleep(0.2)
    return left


def test_pools_inside_keep_workers_run_on_the_same_processes_and_give_the_same_episodes():
    model, episodes, local = _exploring_model_and_its_local_episodes()
    before = {p.pid for p in multiprocessing.active_children()}
    with keep_workers():
        runs = []
        for _ in range(2):  # the second pool's episodes run on envs the first pool's episodes used
            with EpisodePool(2, env_factory=make_env) as pool:
                runs.append(pool_expectations(pool, model, CONFIG, episodes, gamma=0.9))
            runs.append({p.pid for p in multiprocessing.active_children()} - before)
        assert runs[1] and runs[1] == runs[3], "the second pool started processes of its own"
        with pytest.raises(RuntimeError, match="a stage failed"), EpisodePool(2, env_factory=make_env):
            raise RuntimeError("a stage failed")
        assert not _children_left(before), "an aborted pool left its workers"
        with EpisodePool(2, env_factory=make_env) as pool:  # new workers after the abort
            runs.append(pool_expectations(pool, model, CONFIG, episodes, gamma=0.9))
    assert not _children_left(before), "the block left its workers running"
    for parallel in (runs[0], runs[2], runs[4]):
        for a, b in zip(local, parallel):
            np.testing.assert_array_equal(a.lengths, b.lengths)
            np.testing.assert_array_equal(a.episode_mus, b.episode_mus)
