"""The tracker on real pybullet renders: it tracks texture, and it fails for physical reasons only."""

import math

import numpy as np
import pytest

from sb3_slamirl.envs.world import CameraWorld
from sb3_slamirl.slam import MonocularTracker, TrackingResult, TrackingState


@pytest.fixture(scope="module")
def map1() -> CameraWorld:
    world = CameraWorld("map1", 160, 120)
    yield world
    world.close()


_START = (6.0, 4.5, math.pi / 2)
"""3.5 m in front of map1's textured north wall, facing it."""


def _forward(world: CameraWorld, n: int, step: float = 0.1) -> list[tuple[float, float, float]]:
    x, y, yaw = _START
    return [(x + i * step * math.cos(yaw), y + i * step * math.sin(yaw), yaw) for i in range(n)]


def _run(tracker: MonocularTracker, world: CameraWorld, poses: list) -> list[TrackingResult]:
    return [tracker.track(world.render(*p)) for p in poses]


def test_slow_forward_motion_over_texture_stays_ok() -> None:
    # 320×240: at 160×120 the first map, built facing a wall, is too small to keep every frame OK
    with CameraWorld("map1", 320, 240) as world:
        tracker = MonocularTracker(world.camera_matrix)
        results = []
        for pose in _forward(world, 20):
            results.append(tracker.track(world.render(*pose)))
            assert np.isin(results[-1].map_point_ids, tracker.map_point_ids).all()  # inliers are never culled
    states = [r.state for r in results]
    first_ok = states.index(TrackingState.OK)
    assert first_ok <= 12, states  # facing a wall, the initialiser waits out planar ambiguity
    assert all(s == TrackingState.OK for s in states[first_ok:]), states
    for prev, cur in zip(results[first_ok:], results[first_ok + 1 :]):
        assert cur.n_inliers >= 30 and cur.T_wc.shape == (4, 4)
        # ΔFOV is exactly the number of pose-inlier map points shared with the previous frame
        assert cur.overlap == len(np.intersect1d(prev.map_point_ids, cur.map_point_ids))
        assert cur.inliers.sum() == cur.n_inliers == len(cur.map_point_ids)
    assert tracker.map_points.shape == (results[-1].n_map_points, 3)
    assert tracker.map_colors.shape == tracker.map_points.shape and tracker.map_colors.dtype == np.uint8
    # the camera moved forward (+z of the first camera), with a monocular, arbitrary but positive scale
    assert results[-1].T_wc[2, 3] > 0.5 * np.linalg.norm(results[-1].T_wc[:3, 3])


def test_long_pure_rotation_onto_unmapped_views_ends_lost(map1: CameraWorld) -> None:
    tracker = MonocularTracker(map1.camera_matrix)
    poses = _forward(map1, 8, step=0.2)
    x, y, yaw = poses[-1]
    poses += [(x, y, yaw + math.radians(5.4) * k) for k in range(1, 40)]  # 210°, no translation
    states = [r.state for r in _run(tracker, map1, poses)]
    assert TrackingState.OK in states[:8], states
    assert states[-1] == TrackingState.LOST, states
    lost_at = states.index(TrackingState.LOST)
    assert all(s == TrackingState.LOST for s in states[lost_at:])  # LOST holds until reset()
    assert states[lost_at - 1] == TrackingState.POOR  # weak frames come first


def test_textureless_room_never_reaches_ok() -> None:
    with CameraWorld("textureless", 160, 120) as world:
        tracker = MonocularTracker(world.camera_matrix)
        x, y, yaw = world.map_spec.starts["S"]
        poses = [(x + 0.1 * i * math.cos(yaw), y + 0.1 * i * math.sin(yaw), yaw + 0.05 * i) for i in range(15)]
        states = {r.state for r in _run(tracker, world, poses)}
    assert TrackingState.OK not in states


def test_blank_and_identical_frames_give_states_not_exceptions(map1: CameraWorld) -> None:
    K = map1.camera_matrix
    blank = [
        np.zeros((120, 160, 3), np.uint8),
        np.full((120, 160, 3), 255, np.uint8),
        np.full((120, 160), 128, np.uint8),
    ]
    tracker = MonocularTracker(K)
    for image in blank * 2:
        assert tracker.track(image).state == TrackingState.NOT_INITIALIZED
    # identical frames: zero motion, which OpenCV 5's findEssentialMat rejects by raising
    frame = map1.render(*_forward(map1, 1)[0])
    for _ in range(3):
        assert tracker.track(frame).state == TrackingState.NOT_INITIALIZED
    # once tracking, blank frames are weak, then LOST
    tracker.reset()
    for pose in _forward(map1, 12, step=0.15):
        if tracker.track(map1.render(*pose)).state == TrackingState.OK:
            break
    assert tracker.state == TrackingState.OK
    states = [tracker.track(blank[0]).state for _ in range(4)]
    assert states == [TrackingState.POOR, TrackingState.POOR, TrackingState.LOST, TrackingState.LOST]
    tracker.reset()
    assert tracker.track(blank[1]).state == TrackingState.NOT_INITIALIZED and len(tracker.map_points) == 0


def test_same_frames_same_results(map1: CameraWorld) -> None:
    frames = [map1.render(*p) for p in _forward(map1, 5, step=0.15)]
    runs = []
    for _ in range(2):
        tracker = MonocularTracker(map1.camera_matrix, seed=3)
        runs.append([tracker.track(f) for f in frames])
    for a, b in zip(*runs):
        assert a.state == b.state and a.n_inliers == b.n_inliers
        np.testing.assert_array_equal(a.map_point_ids, b.map_point_ids)
        assert (a.T_wc is None and b.T_wc is None) or np.array_equal(a.T_wc, b.T_wc)


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((120, 160, 3), np.float32), "uint8"),
        (np.zeros((120, 160, 4), np.uint8), "shape"),
        (np.zeros((120,), np.uint8), "shape"),
        ([[0, 1], [2, 3]], "numpy array"),
    ],
)
def test_bad_images_raise_value_error(image: object, message: str) -> None:
    tracker = MonocularTracker(np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]]))
    with pytest.raises(ValueError, match=message):
        tracker.track(image)


def test_frame_size_change_raises_value_error() -> None:
    tracker = MonocularTracker(np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]]))
    tracker.track(np.zeros((120, 160), np.uint8))
    with pytest.raises(ValueError, match="size changed"):
        tracker.track(np.zeros((240, 320), np.uint8))


@pytest.mark.parametrize("K", [np.eye(4), np.zeros((3, 3)), np.array([[1.0, 0, 0], [0, np.nan, 0], [0, 0, 1]])])
def test_bad_camera_matrix_raises_value_error(K: np.ndarray) -> None:
    with pytest.raises(ValueError, match="camera_matrix"):
        MonocularTracker(K)


def _window_pairs_reference(query_uv, kp_uv, radius):
    """window_pairs as a plain loop: rows of cells below, at and above each query, queries in turn,
    keypoints by cell then index, kept within ``radius`` in x and in y."""
    cell = max(radius, 1.0)
    kc = np.floor(kp_uv / cell).astype(int)
    origin = kc.min(axis=0)
    kc -= origin
    qc = np.floor(query_uv / cell).astype(int) - origin
    ncols = kc[:, 0].max() + 1
    by_cell = sorted(range(len(kp_uv)), key=lambda k: (kc[k, 1] * ncols + kc[k, 0], k))
    pairs = []
    for dy in (-1, 0, 1):
        for q in range(len(query_uv)):
            for k in by_cell:
                same_row = kc[k, 1] == qc[q, 1] + dy and abs(kc[k, 0] - qc[q, 0]) <= 1
                near = abs(query_uv[q, 0] - kp_uv[k, 0]) <= radius and abs(query_uv[q, 1] - kp_uv[k, 1]) <= radius
                if same_row and near:
                    pairs.append((q, k))
    return pairs


@pytest.mark.parametrize("radius", [0.5, 3.2, 16.0, 48.0])
def test_window_pairs_are_every_pair_within_the_window_in_their_order(radius):
    from sb3_slamirl.slam.matching import window_pairs

    rng = np.random.default_rng(int(radius * 10))
    kp = rng.uniform(-5, 120, size=(60, 2))
    query = np.concatenate([rng.uniform(-10, 130, size=(30, 2)), kp[:10] + radius])  # some exactly at the edge
    kp[:5] = np.floor(kp[:5] / max(radius, 1.0)) * max(radius, 1.0)  # on cell boundaries
    qi, ki = window_pairs(query, kp, radius)
    assert list(zip(qi.tolist(), ki.tolist())) == _window_pairs_reference(query, kp, radius)
    assert qi.dtype == ki.dtype == np.int64
    empty = window_pairs(query[:0], kp, radius)
    assert len(empty[0]) == len(empty[1]) == 0
