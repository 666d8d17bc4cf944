"""Rerun recordings: a recorded run read back from its .rrd with rerun's own tooling."""

import os

# Before rerun is imported: deprecated or wrong rerun API calls raise, and no analytics leave the machine.
os.environ.setdefault("RERUN_STRICT", "1")
os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")

import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import rerun as rr
import rerun.chunk

import sb3_slamirl
from sb3_slamirl.envs.map_spec import MapSpec, Wall
from sb3_slamirl.recording import METRICS, Recorder
from sb3_slamirl.slam.evaluation import Sim3
from sb3_slamirl.slam.types import TrackingResult, TrackingState

# Deprecated rerun names called from the recorder fail the test, as RERUN_STRICT makes misuse fail.
pytestmark = [
    pytest.mark.filterwarnings("error::DeprecationWarning:sb3_slamirl.recording"),
    pytest.mark.filterwarnings("error::rerun.error_utils.RerunWarning"),
]

K = np.array([[80.0, 0.0, 48.0], [0.0, 80.0, 36.0], [0.0, 0.0, 1.0]])
# The tracker's frame: rotated, shifted and at half the world's scale, as a monocular map would be.
TRUE_ALIGNMENT = Sim3(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), np.array([1.0, 0.5, 0.0]), 2.0)


@pytest.fixture(autouse=True)
def strict_rerun():
    previous = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(previous)


def _tiny_map() -> MapSpec:
    walls = [Wall((0.0, 0.0), (4.0, 0.0), "brick0"), Wall((4.0, 0.0), (4.0, 3.0), None)]
    return MapSpec("tiny", walls, (0.0, 4.0, 0.0, 3.0), starts={"start": (1.0, 1.0, 0.3)}, goals={"goal": (3.0, 2.0)})


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    """Camera-to-world pose with OpenCV camera axes of a robot at (x, y, yaw), camera 0.45 m up."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([(s, -c, 0.0), (0.0, 0.0, -1.0), (c, s, 0.0)])
    T[:3, 3] = (x, y, 0.45)
    return T


def _to_tracker_frame(T_wc: np.ndarray) -> np.ndarray:
    """The pose a tracker whose map is ``TRUE_ALIGNMENT`` (tracker to world) away would report."""
    R, t, s = TRUE_ALIGNMENT.rotation, TRUE_ALIGNMENT.translation, TRUE_ALIGNMENT.scale
    T = np.eye(4)
    T[:3, :3] = R.T @ T_wc[:3, :3]
    T[:3, 3] = R.T @ (T_wc[:3, 3] - t) / s
    return T


def _record_episode(
    rec: Recorder, rng: np.random.Generator, n_steps: int, n_init_frames: int = 2, straight: bool = False
) -> None:
    """One synthetic episode: initialisation frames without a pose, then one frame and one step per step.

    ``straight`` drives along a line at a constant heading (Umeyama's degenerate case).
    """
    spec = _tiny_map()
    rec.log_map(spec, K)
    rec.log_path(np.column_stack([np.linspace(1.0, 3.0, 25), np.linspace(1.0, 2.0, 25)]))
    world_points = np.column_stack([rng.uniform(0, 4, 60), np.full(60, 2.9), rng.uniform(0, 2.5, 60)])
    colors = rng.integers(0, 255, (60, 3), dtype=np.uint8)
    for frame in range(n_init_frames + n_steps):
        step = frame - n_init_frames
        x, y, yaw = 1.0 + 0.05 * frame, 1.0 + 0.02 * frame + 0.05 * np.sin(frame), 0.3 + 0.05 * np.cos(frame)
        if straight:
            x, y, yaw = 1.0 + 0.05 * frame * np.cos(0.3), 1.0 + 0.05 * frame * np.sin(0.3), 0.3
        T_gt = _pose(x, y, yaw)
        T_est = np.full((4, 4), np.nan) if step < 0 else _to_tracker_frame(T_gt)
        keypoints = rng.uniform((0, 0), (96, 72), (40, 2)).astype(np.float32)
        matched = rng.random(40) < 0.7
        inliers = matched & (rng.random(40) < 0.8)
        result = TrackingResult(
            TrackingState.NOT_INITIALIZED if step < 0 else TrackingState.OK,
            None if step < 0 else T_est,
            n_matches=int(matched.sum()),
            n_inliers=int(inliers.sum()),
            keypoints=keypoints,
            matched=matched,
            inliers=inliers,
        )
        image = rng.integers(0, 255, (72, 96, 3), dtype=np.uint8)
        map_points = (world_points - TRUE_ALIGNMENT.translation) @ TRUE_ALIGNMENT.rotation / TRUE_ALIGNMENT.scale
        rec.log_frame(frame, image, result, T_gt, T_est, map_points, colors)
        if step < 0:
            continue
        state = "LOST" if step == n_steps - 1 else "OK"
        info = {
            "delta_fov": 120 - step,
            "n_inliers": result.n_inliers,
            "n_matches": result.n_matches,
            "tracker_state": state,
            "collision": False,
            "pose_gt": (x, y, yaw),
        }
        rec.log_decision(step, (x, y), safe=step % 3 != 0, reason="" if step % 3 else "Q below threshold")
        rec.log_step(step, info, reward=-1.0, q_value=0.5 - 0.01 * step)


def _read_back(path: Path) -> tuple[dict[str, int], dict[str, int], dict[str, list[int]]]:
    """Static rows, temporal rows and ``step`` times per entity path, read with rerun's RrdReader."""
    static, temporal, steps = defaultdict(int), defaultdict(int), defaultdict(list)
    for chunk in rerun.chunk.RrdReader(path).stream():
        if chunk.is_static:
            static[chunk.entity_path] += chunk.num_rows
        else:
            temporal[chunk.entity_path] += chunk.num_rows
            if "step" in chunk.timeline_names:
                steps[chunk.entity_path] += chunk.to_record_batch().column("step").to_pylist()
    return static, temporal, steps


def test_real_env_run_is_recorded_with_every_frame_and_step(tmp_path):
    path = tmp_path / "env.rrd"
    with Recorder(path, recording_name="map1 seed 0") as rec:
        env = gym.make(sb3_slamirl.ENV_ID, map_name="map1", width=160, height=120, recorder=rec)
        env.reset(seed=0)
        n_steps = 0
        for turn in (0.0, 3.0, -3.0):
            _, _, terminated, truncated, _ = env.step(env.unwrapped.encode_action(1, turn))
            n_steps += 1
            if terminated or truncated:
                break
        frames_per_step = env.unwrapped.frames_per_step
        env.close()
    _, temporal, steps = _read_back(path)

    n_frames = len(rec.episodes[0].gt)
    assert n_frames > n_steps * frames_per_step  # reset's initialisation frames come first
    for entity in ("/world/camera", "/world/camera/image/keypoints", "/world/gt_trajectory"):
        assert temporal[entity] == n_frames, entity
    assert temporal["/world/camera/image"] == n_frames + 1  # the images and one Pinhole
    assert temporal["/world/est_trajectory"] == n_frames
    assert temporal["/world/map"] > 0
    assert temporal["/world/tracking_lost"] == (1 if terminated else 0)
    for entity in ("walls", "occupancy", "starts", "goals"):
        assert temporal[f"/world/floor_plan/{entity}"] == 1
    for name in ("delta_fov", "n_inliers", "n_matches", "tracker_state", "reward", "collision"):
        times = steps[f"/metrics/{name}"]
        assert len(times) == n_steps and times == sorted(set(times)), name
    assert len(rerun.chunk.RrdReader(path).blueprints()) == 1


def test_recorded_run_holds_entities_with_one_row_per_frame_and_step(tmp_path):
    path = tmp_path / "run.rrd"
    n_steps, n_init = 12, 2
    with Recorder(path, recording_name="synthetic") as rec:
        _record_episode(rec, np.random.default_rng(0), n_steps, n_init)
    static, temporal, steps = _read_back(path)

    assert static["/world"] == 1  # z-up view coordinates
    assert static["/world/camera/image/keypoints"] == 1  # the keypoint classes' AnnotationContext
    for entity in ("walls", "occupancy", "starts", "goals"):
        assert temporal[f"/world/floor_plan/{entity}"] == 1
    n_frames = n_init + n_steps
    assert temporal["/world/camera/image"] == n_frames + 1  # the images and one Pinhole
    for entity in ("/world/camera", "/world/camera/image/keypoints", "/world/gt_trajectory"):
        assert temporal[entity] == n_frames, entity
    assert temporal["/world/est_trajectory"] == n_frames
    assert 0 < temporal["/world/map"] <= n_frames
    for name in METRICS:
        assert sorted(steps[f"/metrics/{name}"]) == list(range(n_steps)), name
    assert temporal["/world/plan/decisions"] == n_steps
    assert temporal["/world/plan/path"] == 1
    assert temporal["/world/tracking_lost"] == 1
    assert len(rerun.chunk.RrdReader(path).blueprints()) == 1


@pytest.mark.parametrize("straight", [False, True])
def test_estimate_is_sim3_aligned_to_ground_truth(tmp_path, straight):
    with Recorder(tmp_path / "run.rrd") as rec:
        _record_episode(rec, np.random.default_rng(1), n_steps=10, straight=straight)
    episode = rec.episodes[-1]
    aligned, gt = episode.aligned_est(), np.asarray(episode.gt)
    known = np.all(np.isfinite(aligned), axis=1)
    assert known.sum() == 10  # the two initialisation frames have no estimate
    np.testing.assert_allclose(aligned[known], gt[known], atol=1e-6)
    assert episode.alignment.scale == pytest.approx(TRUE_ALIGNMENT.scale)


def test_restarted_counters_keep_timelines_increasing(tmp_path):
    path = tmp_path / "two_episodes.rrd"
    with Recorder(path) as rec:
        rng = np.random.default_rng(2)
        _record_episode(rec, rng, n_steps=5)
        _record_episode(rec, rng, n_steps=4)  # the env's counters restart at 0
    _, temporal, steps = _read_back(path)
    assert sorted(steps["/metrics/reward"]) == list(range(9))
    assert temporal["/world/camera"] == (2 + 5) + (2 + 4)
    assert len(rec.episodes) == 2
    assert temporal["/world/floor_plan/walls"] == 2  # each episode's map (a new MapSpec each time here)


def test_planner_decisions_carry_their_q_value(tmp_path):
    path = tmp_path / "decisions.rrd"
    with Recorder(path) as rec:
        rec.log_map(_tiny_map(), K)
        for step in (1, 2, 3):
            rec.log_decision(step, (1.0 + step, 1.0), safe=step != 2, reason="Q below threshold", q_value=-step)
    _, temporal, steps = _read_back(path)
    assert steps["/metrics/q_value"] == [1, 2, 3]
    assert temporal["/world/plan/decisions"] == 3
    assert [safe for _, _, _, safe, _ in rec.decisions] == [True, False, True]


def test_rerun_cli_verifies_the_file_and_topdown_png_is_written(tmp_path):
    path = tmp_path / "run.rrd"
    rec = Recorder(path)
    _record_episode(rec, np.random.default_rng(3), n_steps=6)
    rec.close()
    rerun_cli = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"
    subprocess.run([rerun_cli, "rrd", "verify", str(path)], check=True, capture_output=True, timeout=60)

    png = rec.save_topdown(tmp_path / "topdown.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(RuntimeError, match="closed"):
        rec.log_path(np.zeros((2, 2)))
