import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sb3_slamirl.envs.gridworld import FeatureGridWorld


def test_passes_gymnasium_env_checker():
    check_env(FeatureGridWorld(slip=0.1), skip_render_check=True)


def test_features_in_unit_cube_and_reward_linear_in_them():
    env = FeatureGridWorld(slip=0.3)
    env.reset(seed=1)
    for t in range(200):
        _, reward, terminated, truncated, info = env.step(int(env.np_random.integers(4)))
        phi = info["features"]
        assert phi.shape == (len(env.feature_names),)
        assert np.all((phi >= 0) & (phi <= 1))
        assert reward == pytest.approx(phi @ env.TRUE_WEIGHTS)
        if terminated or truncated:
            env.reset(seed=t)


def test_shortest_safe_path_reaches_goal_and_trap_terminates():
    env = FeatureGridWorld(size=5)
    env.reset(seed=0)
    # down to the open first cell of the trap row, down again, then right along the bottom
    for action in (1, 1, 1, 1, 3, 3, 3):
        _, _, terminated, _, info = env.step(action)
        assert not terminated
    _, _, terminated, _, info = env.step(3)
    assert terminated and info["features"][0] == 1.0
    env.reset(seed=0)
    env.step(3)
    env.step(1)
    _, _, terminated, _, info = env.step(1)
    assert terminated and info["features"][1] == 1.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="size"):
        FeatureGridWorld(size=2)
    with pytest.raises(ValueError, match="trap"):
        FeatureGridWorld(traps=[(0, 0)])
