"""Local bundle adjustment over the keyframe window with scipy's sparse ``least_squares``.

The two oldest keyframes of the window stay fixed: that pins the gauge, the monocular scale included.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from sb3_slamirl.slam.geometry import pose_from_rvec, rvec_from_pose
from sb3_slamirl.slam.map import Keyframe, MapPoints


def rotate(rvecs: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Rotate each point by its own Rodrigues vector (vectorised Rodrigues formula).

    :param rvecs: (N, 3) rotation vectors.
    :param points: (N, 3) points.
    :return: (N, 3) rotated points.
    """
    theta = np.linalg.norm(rvecs, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(theta > 1e-12, rvecs / theta, 0.0)
    cos, sin = np.cos(theta), np.sin(theta)
    dot = np.sum(k * points, axis=1, keepdims=True)
    return points * cos + np.cross(k, points) * sin + k * dot * (1 - cos)


def local_bundle_adjustment(
    K: np.ndarray, keyframes: list[Keyframe], points: MapPoints, huber_px: float, max_evaluations: int
) -> int:
    """Jointly refine the window's keyframe poses and the points they observe, in place.

    :param K: 3×3 camera matrix.
    :param keyframes: the keyframe window, oldest first; the first two are held fixed.
    :param points: the map; points seen by at least two window keyframes are refined.
    :param huber_px: scale of the Huber loss, pixels.
    :param max_evaluations: most residual evaluations.
    :return: number of observations used (0 when there was nothing to adjust).
    """
    if len(keyframes) < 3:
        return 0
    kf_obs, pt_idx, uvs = [], [], []
    for j, kf in enumerate(keyframes):
        idx = points.index_of(kf.point_ids)
        ok = idx >= 0
        kf_obs.append(np.full(ok.sum(), j))
        pt_idx.append(idx[ok])
        uvs.append(kf.uv[ok])
    kf_obs, pt_idx, uvs = np.concatenate(kf_obs), np.concatenate(pt_idx), np.concatenate(uvs)
    counts = np.bincount(pt_idx, minlength=len(points))
    use = counts[pt_idx] >= 2
    kf_obs, pt_idx, uvs = kf_obs[use], pt_idx[use], uvs[use]
    if len(kf_obs) == 0:
        return 0
    local_pts, pt_local = np.unique(pt_idx, return_inverse=True)
    n_free = len(keyframes) - 2
    poses = np.array([np.concatenate([r.ravel(), t.ravel()]) for r, t in (rvec_from_pose(k.T_cw) for k in keyframes)])
    x0 = np.concatenate([poses[2:].ravel(), points.xyz[local_pts].ravel()])
    fixed = poses[:2]

    def residuals(x: np.ndarray) -> np.ndarray:
        cams = np.concatenate([fixed, x[: 6 * n_free].reshape(n_free, 6)])[kf_obs]
        pts = x[6 * n_free :].reshape(-1, 3)[pt_local]
        pc = rotate(cams[:, :3], pts) + cams[:, 3:]
        z = np.where(np.abs(pc[:, 2]) > 1e-9, pc[:, 2], 1e-9)
        u = K[0, 0] * pc[:, 0] / z + K[0, 2]
        v = K[1, 1] * pc[:, 1] / z + K[1, 2]
        return np.concatenate([u - uvs[:, 0], v - uvs[:, 1]])

    m = len(kf_obs)
    sparsity = lil_matrix((2 * m, len(x0)), dtype=np.int8)
    rows = np.arange(m)
    free = kf_obs >= 2
    for k in range(6):
        for off in (0, m):
            sparsity[off + rows[free], 6 * (kf_obs[free] - 2) + k] = 1
    for k in range(3):
        for off in (0, m):
            sparsity[off + rows, 6 * n_free + 3 * pt_local + k] = 1
    sol = least_squares(
        residuals,
        x0,
        jac_sparsity=sparsity,
        loss="huber",
        f_scale=huber_px,
        max_nfev=max_evaluations,
        x_scale="jac",
        method="trf",
    )
    if not np.all(np.isfinite(sol.x)):
        return 0
    cams = sol.x[: 6 * n_free].reshape(n_free, 6)
    for kf, cam in zip(keyframes[2:], cams):
        kf.T_cw = pose_from_rvec(cam[:3], cam[3:])
    points.xyz[local_pts] = sol.x[6 * n_free :].reshape(-1, 3)
    return m
