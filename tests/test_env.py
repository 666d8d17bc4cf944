"""ActiveSlamEnv with real pybullet rendering and the real tracker, at small resolutions."""

import json

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.env_checker import data_equivalence
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import sb3_slamirl
from sb3_slamirl import FEATURE_NAMES
from sb3_slamirl.envs import ActiveSlamEnv, decode_action, encode_action, make_map
from sb3_slamirl.errors import TrackerInitError
from sb3_slamirl.recording import Recorder

SMALL = {"width": 160, "height": 120, "frames_per_step": 2}


@pytest.mark.parametrize("map_name", ["map1", "map2", "map3", "map4", "random"])
def test_both_checkers_pass_on_every_map(map_name):
    # map3's and map4's starts look down 11 m lanes, where at 160x120 the first glide often fails (map3 took
    # 198 s at 160x120, 110 s at 320x240): they run at the env's own resolution; the others at 160x120, as
    # the checkers reset the env a dozen times, each an initialisation glide of some 30 frames.
    size = {} if map_name in ("map3", "map4") else {"width": 160, "height": 120}
    env = gymnasium.make(sb3_slamirl.ENV_ID, map_name=map_name, max_steps=10, frames_per_step=2, **size)
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)
    env.close()


def test_dict_observation_adds_the_image_and_passes_the_checkers():
    env = ActiveSlamEnv("map1", observation="dict", max_steps=5, render_mode="rgb_array", **SMALL)
    sb3_check_env(env)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (120, 160, 3) and obs["image"].dtype == np.uint8
    assert np.array_equal(obs["image"], env.render())
    env.close()


def _rollout(env, seed, actions):
    out = [env.reset(seed=seed)]
    for a in actions:
        out.append(env.step(a))
        if out[-1][2] or out[-1][3]:
            break
    return out


def test_same_seed_and_actions_give_identical_episodes():
    env = ActiveSlamEnv("map2", actuation_noise=0.1, **SMALL)
    actions = [18, 20, 55, 10, 18, 18]
    first, second = _rollout(env, 7, actions), _rollout(env, 7, actions)
    assert len(first) == len(second)
    for a, b in zip(first, second):
        assert data_equivalence(a, b, exact=True)
    env.close()


def test_step_info_follows_the_contract():
    env = ActiveSlamEnv("map1", **SMALL)
    assert env.feature_names == FEATURE_NAMES and env.camera_matrix.shape == (3, 3)
    env.reset(seed=1)
    _, reward, terminated, _, info = env.step(encode_action(1, 0.0))
    assert info["features"].shape == (5,) and info["features"].dtype == np.float64
    assert ((0 <= info["features"]) & (info["features"] <= 1)).all()
    assert info["direction"] == 1 and info["features"][1] == 1.0
    assert isinstance(info["delta_fov"], int) and info["delta_fov"] >= 0
    assert info["tracker_state"] in ("OK", "POOR", "LOST", "NOT_INITIALIZED")
    assert info["T_wc_gt"].shape == (4, 4) and info["T_wc_est"].shape == (4, 4)
    assert np.allclose(info["T_wc_gt"][:2, 3], info["pose_gt"][:2])
    assert reward == pytest.approx(sb3_slamirl.expert_reward(info["delta_fov"], info["delta_theta_deg"], terminated))
    env.close()


def test_actions_decode_to_direction_and_turn():
    assert decode_action(0) == (1, -27.0) and decode_action(18) == (1, 0.0) and decode_action(73) == (-1, 27.0)
    for a in range(74):
        assert encode_action(*decode_action(a)) == a


def test_a_wall_stops_the_robot_short():
    # Facing map1's north wall (y = 8) from 3.5 m: 2 m steps reach it.
    spec = make_map("map1")
    spec.starts["S"] = (6.0, 4.5, np.pi / 2)
    env = ActiveSlamEnv(map_spec=spec, step_length=2.0, **SMALL)
    env.reset(seed=0)
    collided = False
    for _ in range(3):
        _, _, terminated, _, info = env.step(encode_action(1, 0.0))
        x, y, _ = info["pose_gt"]
        assert env.map_spec.is_free(x, y)
        if info["collision"]:
            collided = True
            assert info["distance_m"] < 2.0 and y < 8.0
            break
        if terminated:
            break
    assert collided
    env.close()


def test_a_motion_stopped_at_once_renders_its_pose_once_and_tracks_every_frame():
    # Backing into map1's north wall (y = 8), the camera facing the room.
    spec = make_map("map1")
    spec.starts["S"] = (6.0, 7.0, -np.pi / 2)  # a step from the wall: the tracker starts in 8 frames
    env = ActiveSlamEnv(map_spec=spec, render_mode="rgb_array", **SMALL)
    env.reset(seed=0)
    renders = []
    render = env.world.render
    env.world.render = lambda *pose: renders.append(pose) or render(*pose)
    for _ in range(3):  # up to the wall
        _, _, terminated, _, info = env.step(encode_action(-1, 0.0))
        if info["collision"] or terminated:
            break
    assert info["collision"] and not terminated
    renders.clear()
    frames = env.tracker._frame_index
    _, _, _, _, info = env.step(encode_action(-1, 0.0))  # into the wall: no motion at all
    assert info["collision"] and info["distance_m"] == 0.0
    assert len(renders) <= 1 and env.tracker._frame_index == frames + env.frames_per_step
    np.testing.assert_array_equal(env.render(), render(*info["pose_gt"]))
    env.close()


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"map_name": "map9"}, r"map9.*valid choices.*map1"),
        ({"width": 8}, r"impossible resolution 8x120.*\[32, 1920\]"),
        ({"observation": "pixels"}, r"pixels.*vector.*dict"),
        ({"start": "nowhere"}, r"nowhere.*'S'"),
    ],
)
def test_bad_construction_names_the_value_and_the_choices(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ActiveSlamEnv(**{**SMALL, **kwargs})


def test_actions_outside_the_space_are_rejected():
    env = ActiveSlamEnv("map1", **SMALL)
    env.reset(seed=0)
    for bad in (74, -1, 2.5, True):
        with pytest.raises(ValueError, match=r"outside the action space Discrete\(74\).*0\.\.73"):
            env.step(bad)
    env.close()


def test_a_textureless_room_cannot_initialise_and_says_why():
    # A map of one's own is run to its reset, which says why it failed; by name the env refuses it at once.
    env = ActiveSlamEnv(map_spec=make_map("textureless"), init_max_frames=8, **SMALL)
    with pytest.raises(TrackerInitError, match=r"could not initialise on textureless .* in 8 placements.*textured"):
        env.reset(seed=0)
    env.close()


def test_recorder_hooks_are_called(tmp_path):
    with Recorder(tmp_path / "run.rrd") as recorder:
        env = ActiveSlamEnv("map1", recorder=recorder, **SMALL)
        env.reset(seed=0)
        env.step(18)
        env.close()
    assert recorder.map_spec is env.map_spec
    assert (tmp_path / "run.rrd").stat().st_size > 0


def test_runs_under_subproc_vec_env():
    def make():
        return ActiveSlamEnv("map1", **SMALL)

    vec = SubprocVecEnv([make, make], start_method="fork")
    vec.seed(3)
    obs = vec.reset()
    assert obs.shape == (2, 14)
    obs, rewards, _, infos = vec.step(np.array([18, 55]))
    assert rewards.shape == (2,) and len(infos) == 2 and "features" in infos[0]
    vec.close()


def test_snapshot_and_restore_are_exact():
    env = ActiveSlamEnv("map1", actuation_noise=0.1, **SMALL)
    env.reset(seed=3)
    env.step(encode_action(+1, 6.0))
    snapshot = env.snapshot()
    first = [env.step(a) for a in (encode_action(+1, 13.5), encode_action(-1, -9.0))]
    env.restore(snapshot)
    again = [env.step(a) for a in (encode_action(+1, 13.5), encode_action(-1, -9.0))]
    for a, b in zip(first, again):
        assert data_equivalence(a, b, exact=True)
    # The snapshot stays reusable, and a different action from it gives a different outcome.
    env.restore(snapshot)
    other = env.step(encode_action(+1, -13.5))
    assert not np.array_equal(other[4]["pose_gt"], first[0][4]["pose_gt"])
    with pytest.raises(ValueError, match="not an ActiveSlamEnv snapshot"):
        env.restore({"pose": np.zeros(3)})
    env.close()


def test_seeds_jitter_the_start_within_its_bounds():
    env = ActiveSlamEnv("map1", start_jitter=(0.3, 10.0), **SMALL)
    start = np.array(env.map_spec.starts["S"])
    poses = [env.reset(seed=seed)[1]["start_pose"] for seed in range(3)]
    assert len({tuple(np.round(p, 6)) for p in poses}) == 3
    for pose in poses:
        assert np.all(np.abs(pose[:2] - start[:2]) <= 0.3 + 1e-9)
        assert abs(np.degrees(pose[2] - start[2])) <= 10.0 + 1e-9
    assert np.allclose(ActiveSlamEnv("map1", **SMALL).reset(seed=0)[1]["start_pose"], start)
    with pytest.raises(ValueError, match="start_jitter"):
        ActiveSlamEnv("map1", start_jitter=(-1.0, 0.0), **SMALL)
    env.close()


def test_a_users_own_map_spec_runs_through_the_env(tmp_path):
    spec = make_map("map1")
    spec.name = "my_hall"
    path = tmp_path / "my_hall.json"
    path.write_text(json.dumps(spec.to_dict()))
    env = gymnasium.make(sb3_slamirl.ENV_ID, map_spec=path, max_steps=3, **SMALL)
    _, info = env.reset(seed=0)
    assert env.unwrapped.map_name == "my_hall" and info["tracker_state"] == "OK"
    assert env.step(encode_action(+1, 0.0))[4]["tracker_state"] in {"OK", "POOR", "LOST"}
    env.close()
