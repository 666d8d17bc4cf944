"""Multi-view geometry on numpy arrays: projection, checked triangulation and PnP.

Poses are 4×4 ``T_cw`` (world to camera) internally; cameras follow OpenCV's convention (x right, y down,
z forward). Every function is vectorised over points.
"""

from __future__ import annotations

import cv2
import numpy as np


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4×4 transform.

    :param T: 4×4 rigid transform.
    :return: its inverse, computed from the rotation's transpose.
    """
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def pose_from_rvec(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """4×4 ``T_cw`` from OpenCV's Rodrigues vector and translation.

    :param rvec: (3,) or (3, 1) rotation vector.
    :param tvec: (3,) or (3, 1) translation.
    :return: 4×4 transform.
    """
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]
    T[:3, 3] = np.asarray(tvec, dtype=np.float64).reshape(3)
    return T


def rvec_from_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's ``(rvec, tvec)`` of a 4×4 ``T_cw``.

    :param T: 4×4 transform.
    :return: (3, 1) rotation vector and (3, 1) translation.
    """
    return cv2.Rodrigues(np.ascontiguousarray(T[:3, :3]))[0], T[:3, 3].reshape(3, 1).copy()


def project(K: np.ndarray, T_cw: np.ndarray, points_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points into a camera.

    :param K: 3×3 camera matrix.
    :param T_cw: 4×4 world-to-camera pose.
    :param points_w: (N, 3) world points.
    :return: (N, 2) pixel positions and (N,) depths; pixels of points at or behind the camera are not meaningful.
    """
    pc = points_w @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = pc[:, 2]
    zs = np.where(np.abs(z) > 1e-9, z, 1e-9)
    uv = np.empty((len(pc), 2))
    uv[:, 0] = K[0, 0] * pc[:, 0] / zs + K[0, 1] * pc[:, 1] / zs + K[0, 2]
    uv[:, 1] = K[1, 1] * pc[:, 1] / zs + K[1, 2]
    return uv, z


def parallax_cos(points_w: np.ndarray, center1: np.ndarray, center2: np.ndarray) -> np.ndarray:
    """Cosine of the angle each point subtends between two camera centres.

    :param points_w: (N, 3) world points.
    :param center1: (3,) first camera centre.
    :param center2: (3,) second camera centre.
    :return: (N,) cosines; 1 means no parallax.
    """
    r1 = points_w - center1
    r2 = points_w - center2
    n = np.linalg.norm(r1, axis=1) * np.linalg.norm(r2, axis=1)
    return np.einsum("ij,ij->i", r1, r2) / np.maximum(n, 1e-12)


def triangulate(
    K: np.ndarray,
    T_cw1: np.ndarray,
    T_cw2: np.ndarray,
    uv1: np.ndarray,
    uv2: np.ndarray,
    max_reproj_px: float = 2.0,
    min_parallax_deg: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Linear triangulation of pixel matches with cheirality, reprojection-error and parallax checks.

    :param K: 3×3 camera matrix.
    :param T_cw1: 4×4 pose of the first view.
    :param T_cw2: 4×4 pose of the second view.
    :param uv1: (N, 2) pixels in the first view.
    :param uv2: (N, 2) matching pixels in the second view.
    :param max_reproj_px: largest reprojection error accepted in either view, pixels.
    :param min_parallax_deg: smallest angle between the two viewing rays; below it depth is unreliable.
    :return: (N, 3) world points and an (N,) bool mask of those that passed every check.
    """
    n = len(uv1)
    if n == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    P1 = K @ T_cw1[:3]
    P2 = K @ T_cw2[:3]
    X = cv2.triangulatePoints(P1, P2, np.asarray(uv1, np.float64).T, np.asarray(uv2, np.float64).T)
    w = X[3]
    ok = np.abs(w) > 1e-12
    pts = (X[:3] / np.where(ok, w, 1.0)).T
    for T, uv in ((T_cw1, uv1), (T_cw2, uv2)):
        proj, z = project(K, T, pts)
        ok &= z > 0
        ok &= np.sum((proj - uv) ** 2, axis=1) <= max_reproj_px**2
    c1 = invert_pose(T_cw1)[:3, 3]
    c2 = invert_pose(T_cw2)[:3, 3]
    ok &= parallax_cos(pts, c1, c2) < np.cos(np.radians(min_parallax_deg))
    ok &= np.all(np.isfinite(pts), axis=1)
    return pts, ok


def reprojection_inliers(
    K: np.ndarray, T_cw: np.ndarray, points_w: np.ndarray, uv: np.ndarray, max_px: float
) -> np.ndarray:
    """Which correspondences reproject within ``max_px`` pixels, in front of the camera.

    :param K: 3×3 camera matrix.
    :param T_cw: 4×4 world-to-camera pose.
    :param points_w: (N, 3) world points.
    :param uv: (N, 2) observed pixels.
    :param max_px: reprojection-error threshold, pixels.
    :return: (N,) bool mask.
    """
    proj, z = project(K, T_cw, points_w)
    return (z > 0) & (np.sum((proj - uv) ** 2, axis=1) <= max_px**2)


def solve_pnp(
    K: np.ndarray,
    points_w: np.ndarray,
    uv: np.ndarray,
    T_cw_guess: np.ndarray | None = None,
    max_reproj_px: float = 3.0,
    iterations: int = 100,
    confidence: float = 0.99,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Camera pose from 3D-2D correspondences: RANSAC, then Levenberg-Marquardt refinement on the inliers.

    :param K: 3×3 camera matrix.
    :param points_w: (N, 3) world points.
    :param uv: (N, 2) observed pixels.
    :param T_cw_guess: 4×4 starting pose (the motion-model prediction), or None.
    :param max_reproj_px: inlier threshold, pixels.
    :param iterations: RANSAC iterations.
    :param confidence: RANSAC confidence.
    :param seed: seed of OpenCV's RNG, set just before RANSAC so the result is reproducible.
    :return: (4×4 ``T_cw``, (N,) bool inlier mask), or None when no pose is found (too few points or a
        degenerate configuration).
    """
    n = len(points_w)
    if n < 6:
        return None
    obj = np.ascontiguousarray(points_w, dtype=np.float64)
    img = np.ascontiguousarray(uv, dtype=np.float64)
    use_guess = T_cw_guess is not None
    rvec, tvec = rvec_from_pose(T_cw_guess) if use_guess else (np.zeros((3, 1)), np.zeros((3, 1)))
    cv2.setRNGSeed(seed)
    try:
        ok, rvec, tvec, idx = cv2.solvePnPRansac(
            obj,
            img,
            K,
            None,
            rvec,
            tvec,
            useExtrinsicGuess=use_guess,
            iterationsCount=iterations,
            reprojectionError=max_reproj_px,
            confidence=confidence,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
    except cv2.error:
        return None
    if not ok or idx is None or len(idx) < 6:
        return None
    T = pose_from_rvec(rvec, tvec)
    inl = reprojection_inliers(K, T, obj, img, max_reproj_px)
    if inl.sum() < 6:
        return None
    try:
        rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], K, None, *rvec_from_pose(T))
    except cv2.error:
        return None
    T = pose_from_rvec(rvec, tvec)
    if not np.all(np.isfinite(T)):
        return None
    return T, reprojection_inliers(K, T, obj, img, max_reproj_px)


def refine_pose(
    K: np.ndarray, points_w: np.ndarray, uv: np.ndarray, T_cw: np.ndarray, max_reproj_px: float = 3.0
) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt refinement of a pose on the correspondences within ``max_reproj_px``.

    :param K: 3×3 camera matrix.
    :param points_w: (N, 3) world points.
    :param uv: (N, 2) observed pixels.
    :param T_cw: 4×4 starting pose.
    :param max_reproj_px: inlier threshold, pixels, before and after refinement.
    :return: refined 4×4 ``T_cw`` (the start pose if refinement was impossible) and the (N,) bool inlier mask.
    """
    obj = np.ascontiguousarray(points_w, dtype=np.float64)
    img = np.ascontiguousarray(uv, dtype=np.float64)
    inl = reprojection_inliers(K, T_cw, obj, img, max_reproj_px)
    if inl.sum() < 6:
        return T_cw, inl
    try:
        rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], K, None, *rvec_from_pose(T_cw))
    except cv2.error:
        return T_cw, inl
    T = pose_from_rvec(rvec, tvec)
    if not np.all(np.isfinite(T)):
        return T_cw, inl
    return T, reprojection_inliers(K, T, obj, img, max_reproj_px)


def dlt_normal_equations(K: np.ndarray, T_cw: np.ndarray, uv: np.ndarray, points_w: np.ndarray) -> np.ndarray:
    """Each observation's contribution ``AᵀA`` to a point's multi-view linear (DLT) triangulation.

    Summing these over the views that see a point and taking the eigenvector of the smallest eigenvalue gives
    its least-squares position over all views, at constant memory per point. Rows are divided by the point's
    current depth in the view, so the algebraic error approximates the angular reprojection error instead of
    overweighting distant views.

    :param K: 3×3 camera matrix.
    :param T_cw: 4×4 pose of the view.
    :param uv: (N, 2) pixels of the points in this view.
    :param points_w: (N, 3) current estimates of the points, for the weights.
    :return: (N, 4, 4) symmetric matrices.
    """
    x = np.c_[uv, np.ones(len(uv))] @ np.linalg.inv(K).T
    P = T_cw[:3]
    rows = np.stack([x[:, 0:1] * P[2] - P[0], x[:, 1:2] * P[2] - P[1]], axis=1)  # (N, 2, 4)
    depth = points_w @ T_cw[2, :3] + T_cw[2, 3]
    rows /= np.maximum(np.abs(depth), 1e-6)[:, None, None]
    return np.einsum("nki,nkj->nij", rows, rows)


def solve_normal_equations(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points from accumulated DLT normal equations (see :func:`dlt_normal_equations`).

    :param M: (N, 4, 4) summed ``AᵀA``.
    :return: (N, 3) points and an (N,) bool mask of finite, non-degenerate solutions.
    """
    _, vecs = np.linalg.eigh(M)
    X = vecs[:, :, 0]
    ok = np.abs(X[:, 3]) > 1e-12
    pts = X[:, :3] / np.where(ok, X[:, 3], 1.0)[:, None]
    return pts, ok & np.all(np.isfinite(pts), axis=1)
