"""Tracker geometry on synthetic points and poses: exact recovery, and degenerate input handled."""

import numpy as np
import pytest

from sb3_slamirl.slam.evaluation import trajectory_errors
from sb3_slamirl.slam.geometry import pose_from_rvec, project, solve_pnp, triangulate
from sb3_slamirl.slam.initializer import initialize_two_view
from sb3_slamirl.slam.map import MapPoints
from sb3_slamirl.slam.matching import fundamental_from_poses, match_epipolar, match_in_windows, select_matches

K = np.array([[277.0, 0.0, 160.0], [0.0, 277.0, 119.0], [0.0, 0.0, 1.0]])


def _scene(n: int = 300, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-2, 2, n), rng.uniform(-1, 1, n), rng.uniform(3, 6, n)]


def _pose(rx: float, ry: float, rz: float, tx: float, ty: float, tz: float) -> np.ndarray:
    return pose_from_rvec(np.array([rx, ry, rz]), np.array([tx, ty, tz]))


def test_triangulation_recovers_points_exactly() -> None:
    X = _scene()
    T1, T2 = np.eye(4), _pose(0.0, 0.05, 0.0, -0.5, 0.0, 0.1)
    pts, ok = triangulate(K, T1, T2, project(K, T1, X)[0], project(K, T2, X)[0])
    assert ok.all()
    np.testing.assert_allclose(pts, X, atol=1e-8)


def test_triangulation_rejects_points_without_parallax_or_behind() -> None:
    X = _scene()
    T2 = _pose(0.0, 0.1, 0.0, 0.0, 0.0, 0.0)  # pure rotation: no depth information
    _, ok = triangulate(K, np.eye(4), T2, project(K, np.eye(4), X)[0], project(K, T2, X)[0])
    assert not ok.any()
    T2 = _pose(0.0, 0.0, 0.0, -0.5, 0.0, 0.0)
    behind = X * np.array([1.0, 1.0, -1.0])
    _, ok = triangulate(K, np.eye(4), T2, project(K, np.eye(4), behind)[0], project(K, T2, behind)[0])
    assert not ok.any()


def test_pnp_recovers_pose_exactly_despite_outliers() -> None:
    X = _scene()
    T = _pose(0.02, -0.2, 0.01, 0.3, -0.05, 0.4)
    uv = project(K, T, X)[0]
    rng = np.random.default_rng(1)
    uv[:60] = rng.uniform([0, 0], [320, 240], (60, 2))  # 20 % gross outliers
    T_est, inliers = solve_pnp(K, X, uv, T_cw_guess=np.eye(4), seed=0)
    np.testing.assert_allclose(T_est, T, atol=1e-6)
    assert inliers[60:].all() and inliers[:60].sum() < 3


def test_pnp_degenerate_input_gives_none() -> None:
    assert solve_pnp(K, np.zeros((4, 3)), np.zeros((4, 2))) is None
    assert solve_pnp(K, np.zeros((50, 3)), np.zeros((50, 2))) is None  # all points on the camera centre


def test_two_view_initialisation_recovers_motion_up_to_scale() -> None:
    X = _scene(400)
    T2 = _pose(0.0, 0.03, 0.0, -0.3, 0.0, -0.2)
    uv1, uv2 = project(K, np.eye(4), X)[0], project(K, T2, X)[0]
    init = initialize_two_view(K, uv1, uv2, seed=0)
    assert init is not None and len(init.match_index) > 350
    scale = np.linalg.norm(init.T_cw[:3, 3]) / np.linalg.norm(T2[:3, 3])
    # exact up to USAC's final estimate from noise-free points
    np.testing.assert_allclose(init.T_cw[:3, :3], T2[:3, :3], atol=1e-5)
    np.testing.assert_allclose(init.T_cw[:3, 3] / scale, T2[:3, 3], atol=1e-5)
    np.testing.assert_allclose(init.points_w / scale, X[init.match_index], atol=1e-4)


def test_two_view_initialisation_refuses_degenerate_pairs() -> None:
    X = _scene(400)
    uv = project(K, np.eye(4), X)[0]
    assert initialize_two_view(K, uv, uv) is None  # identical views: OpenCV 5 raises inside, we return None
    T_rot = _pose(0.0, 0.1, 0.0, 0.0, 0.0, 0.0)
    assert initialize_two_view(K, uv, project(K, T_rot, X)[0]) is None  # pure rotation
    assert initialize_two_view(K, uv[:20], uv[:20]) is None  # too few matches


def test_window_matching_only_matches_inside_the_window() -> None:
    rng = np.random.default_rng(0)
    desc = rng.integers(0, 256, (200, 32), dtype=np.uint8)
    uv = rng.uniform([0, 0], [320, 240], (200, 2))
    qi, ki = match_in_windows(uv + 3.0, desc, uv, desc, radius=5.0)
    np.testing.assert_array_equal(np.sort(qi), np.arange(200))
    np.testing.assert_array_equal(qi, ki)
    qi, _ = match_in_windows(uv + 30.0, desc, uv, desc, radius=5.0)
    assert len(qi) == 0  # the identical descriptor lies outside every window


def test_select_matches_is_one_to_one_with_ratio_test() -> None:
    qi = np.array([0, 0, 1, 1, 2])
    ki = np.array([5, 6, 5, 7, 8])
    dist = np.array([10, 40, 12, 13, 20])
    q, k, _ = select_matches(qi, ki, dist, max_distance=64, ratio=0.9)
    # query 1 fails the ratio test (12 vs 13); query 0 keeps keypoint 5; query 2 has a single candidate
    assert dict(zip(q.tolist(), k.tolist())) == {0: 5, 2: 8}


def test_epipolar_matching_finds_true_correspondences() -> None:
    rng = np.random.default_rng(0)
    X = _scene(150)
    T2 = _pose(0.0, 0.05, 0.0, -0.5, 0.0, 0.0)
    desc = rng.integers(0, 256, (150, 32), dtype=np.uint8)
    uv1, uv2 = project(K, np.eye(4), X)[0], project(K, T2, X)[0]
    perm = rng.permutation(150)
    i1, i2 = match_epipolar(fundamental_from_poses(K, np.eye(4), T2), uv1, desc, uv2[perm], desc[perm])
    assert len(i1) == 150
    np.testing.assert_array_equal(perm[i2], i1)


def test_map_point_ids_survive_culling() -> None:
    points = MapPoints()
    zeros = np.zeros((5, 3))
    ids = points.add(zeros, np.zeros((5, 32), np.uint8), zeros.astype(np.uint8), zeros, 0, np.zeros((5, 4, 4)))
    points.keep(np.array([True, False, True, False, True]))
    np.testing.assert_array_equal(points.index_of(ids), [0, -1, 1, -1, 2])


def test_evaluation_is_zero_for_a_similar_trajectory() -> None:
    t = np.arange(10.0)
    gt = np.stack([_pose(0.0, 0.1 * i, 0.0, 0.2 * i, 0.0, 0.05 * i * i) for i in range(10)])
    # the same trajectory in another frame and at scale 0.5, as a monocular tracker would report it
    S = _pose(0.3, -0.2, 0.1, 1.0, 2.0, 3.0)
    est = np.stack([S @ T for T in gt])
    est[:, :3, 3] *= 0.5
    err = trajectory_errors(t, est, gt)
    assert err.ate_rmse < 1e-9 and err.rpe_rmse < 1e-9
    assert err.scale == pytest.approx(2.0)
