"""Resets initialise on every built-in map at every resolution the env accepts; the others are refused up front."""

import json
import math
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

import sb3_slamirl.envs.active_slam as active_slam
from sb3_slamirl.data.collect import CollectConfig
from sb3_slamirl.envs import (
    DIAGNOSTIC_MAPS,
    EPISODE_MAPS,
    MAP_NAMES,
    MIN_TRACKING_RESOLUTION,
    ActiveSlamEnv,
    make_map,
    min_tracking_height,
)
from sb3_slamirl.errors import InvalidSettingError, TrackerInitError
from sb3_slamirl.provenance import git_state

W, H = MIN_TRACKING_RESOLUTION
CHEAP = {"frames_per_step": 1, "max_steps": 1}


def test_episode_maps_are_the_built_in_names_less_the_diagnostic_ones():
    assert set(EPISODE_MAPS) | set(DIAGNOSTIC_MAPS) == set(MAP_NAMES) and "textureless" in DIAGNOSTIC_MAPS
    assert {"map1", "map2", "map3", "map4", "random"} <= set(EPISODE_MAPS)


@pytest.mark.parametrize(
    "size,need",
    [
        ((128, 96), "needs at least 160 pixels of width"),
        ((159, 120), "needs at least 160 pixels of width"),
        ((160, 119), "160 pixels wide needs at least 120 rows"),
        ((213, 120), "213 pixels wide needs at least 139 rows"),  # 16:9 at 120 rows: the near floor is out of view
        ((1920, 1079), "1920 pixels wide needs at least 1080 rows"),  # wider than 16:9
    ],
)
def test_a_resolution_too_small_is_refused_naming_the_smallest_working_one(size, need):
    for map_name in EPISODE_MAPS:
        with pytest.raises(InvalidSettingError, match=rf"{size[0]}x{size[1]}.*{map_name}") as refused:
            ActiveSlamEnv(map_name, width=size[0], height=size[1])
        assert f"the smallest working resolution is {W}x{H}" in str(refused.value) and need in str(refused.value)
    # A collection is refused before it writes anything, with the same words.
    with pytest.raises(InvalidSettingError, match=f"smallest working resolution is {W}x{H}"):
        CollectConfig(maps=("map3",), width=size[0], height=size[1]).validate()


def test_the_rule_accepts_the_smallest_resolution_and_wider_images_with_enough_rows():
    assert min_tracking_height(W) == H
    assert min_tracking_height(284) == 160 and min_tracking_height(1920) == 1080  # 16:9 from 284x160 on
    for width, height in [(W, H), (284, 160), (640, 360), (1920, 1080), (160, 1920)]:
        ActiveSlamEnv("map3", width=width, height=height, **CHEAP).close()  # built, never reset: cheap


def test_a_bad_setting_is_refused_before_anything_is_built_or_rendered(monkeypatch):
    def no_world(*args, **kwargs):
        raise AssertionError("the env built its world before refusing a bad setting")

    monkeypatch.setattr(active_slam, "CameraWorld", no_world)
    for kwargs, match in [
        ({"map_name": "map3", "width": 128, "height": 96}, "smallest working resolution"),
        ({"map_name": "textureless"}, r"diagnostic map: the tracker could not initialise there"),
        ({"map_name": "map1", "width": 8}, r"impossible resolution 8x240"),
    ]:
        with pytest.raises(InvalidSettingError, match=match):
            ActiveSlamEnv(**kwargs)


@pytest.mark.parametrize("map_name", EPISODE_MAPS)
def test_every_built_in_map_resets_at_the_smallest_resolution(map_name):
    # The named start exactly (what gym.make does; at 160x120 map3's first glide always fails), and
    # seeded noisy glides (at 160x120 map1's seed 2 failed its first).
    exact = ActiveSlamEnv(map_name, width=W, height=H, **CHEAP)
    noisy = ActiveSlamEnv(map_name, width=W, height=H, actuation_noise=0.05, **CHEAP)
    for env, seed in [(exact, 0), (noisy, 1), (noisy, 2)]:
        _, info = env.reset(seed=seed)
        assert info["tracker_state"] == "OK" and 1 <= info["init_placements"] <= 8, (map_name, seed, info)
        assert info["init_frames"] >= env.init_settle_frames
        if map_name == "map3" and env is exact:
            assert info["init_placements"] > 1  # its first glide never initialises: the nudge is what works
        if map_name != "random":
            # A nudged start moves by at most 5 cm and 2 degrees, and the robot is told where it is.
            told, named = np.asarray(info["start_pose"]), np.asarray(env.map_spec.starts["S"])
            assert np.all(np.abs(told[:2] - named[:2]) <= 0.05 + 1e-9)
            assert abs(math.remainder(told[2] - named[2], math.tau)) <= math.radians(2.0) + 1e-9
            assert (info["init_placements"] == 1) == np.array_equal(told, named)
            assert np.array_equal(info["start_pose_gt"], told)
        env.step(18)
    exact.close()
    noisy.close()


def test_at_320x240_a_reset_that_initialised_at_once_is_unchanged():
    # The full reproduction's data and the certified maps rest on these resets: one placement, the named start,
    # the glide of 31 frames it always took on map1.
    env = ActiveSlamEnv("map1", **CHEAP)
    _, info = env.reset(seed=0)
    env.close()
    assert info["init_placements"] == 1 and info["init_frames"] == 31
    assert np.array_equal(info["start_pose"], env.map_spec.starts["S"])


def test_below_the_smallest_resolution_a_map_of_ones_own_fails_its_reset_and_says_why():
    # What the refusal protects against: at 128x96 map3, run as one's own map, does not initialise (glides of
    # 20 frames keep the test short; with the default 60 it does not either).
    env = ActiveSlamEnv(map_spec=make_map("map3"), width=128, height=96, init_max_frames=20, **CHEAP)
    with pytest.raises(TrackerInitError, match=rf"in 8 placements.*At 128x96 no built-in map.*{W}x{H}"):
        env.reset(seed=0)
    env.close()


def test_the_soak_benchmark_runs_and_writes_its_figures(tmp_path, monkeypatch, capsys):
    out = tmp_path / "soak.json"
    argv = ["bench_soak.py", "--episodes", "2", "--max-steps", "1", "--workers", "1", "--resolutions", f"{W}x{H}"]
    monkeypatch.setattr(sys, "argv", [*argv, "--out", str(out)])
    runpy.run_path(str(Path(__file__).resolve().parent.parent / "scripts" / "bench_soak.py"), run_name="__main__")
    saved = json.loads(out.read_text())
    total = saved["summary"][-1]
    assert (total["map"], total["episodes"], total["exceptions"]) == ("all", 2, 0)
    assert [e["map"] for e in saved["episodes"]] == list(EPISODE_MAPS[:2])
    assert saved["made_by"] == [git_state()]  # the checkout that ran it
    assert "| all | all | 2 | 0 |" in capsys.readouterr().out
