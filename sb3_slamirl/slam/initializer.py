"""Two-view map initialisation from the essential matrix or, for planar scenes like floors, a homography.

Both models are fitted with USAC; ORB-SLAM's score ratio picks one, and every motion hypothesis either yields is
triangulated. The chosen model's hypothesis with the most points in front of both cameras within the
reprojection threshold wins. The gates (matches, triangulated points with parallax, median parallax, no clearly
different motion with nearly as much support) refuse to start a map from a pure rotation, a too-short baseline
or an ambiguous near-planar view.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sb3_slamirl.slam.geometry import invert_pose, parallax_cos, triangulate


@dataclass
class TwoViewResult:
    """A successful initialisation: the first camera is the world frame.

    :param T_cw: 4×4 pose of the second view, scaled so the points' median depth in the first view is 1.
    :param points_w: (P, 3) triangulated points.
    :param match_index: (P,) indices into the input matches of the triangulated points.
    :param median_parallax_deg: median parallax of the points, degrees.
    :param model: ``"essential"`` or ``"homography"``.
    """

    T_cw: np.ndarray
    points_w: np.ndarray
    match_index: np.ndarray
    median_parallax_deg: float
    model: str


_CHI2_1DOF = 3.841  # 95 % quantiles of χ² with 1 and 2 degrees of freedom
_CHI2_2DOF = 5.991


def _motion(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def _different_motion(
    T_a: np.ndarray, T_b: np.ndarray, max_rotation_deg: float = 5.0, max_direction_deg: float = 25.0
) -> bool:
    """Whether two unit-baseline motions differ in rotation or in the direction of translation."""
    dR = cv2.Rodrigues(np.ascontiguousarray(T_a[:3, :3] @ T_b[:3, :3].T))[0]
    cos_t = float(np.clip(T_a[:3, 3] @ T_b[:3, 3], -1.0, 1.0))
    return bool(np.degrees(np.linalg.norm(dR)) > max_rotation_deg or np.degrees(np.arccos(cos_t)) > max_direction_deg)


def epipolar_score(F: np.ndarray, uv1: np.ndarray, uv2: np.ndarray, sigma: float) -> float:
    """ORB-SLAM's support score of a fundamental matrix: symmetric epipolar errors, χ² gated and summed.

    :param F: 3×3 fundamental matrix with ``x2ᵀ F x1 = 0``.
    :param uv1: (N, 2) pixels in view 1.
    :param uv2: (N, 2) pixels in view 2.
    :param sigma: pixel noise, pixels.
    :return: the score (higher is better).
    """
    x1 = np.c_[uv1, np.ones(len(uv1))]
    x2 = np.c_[uv2, np.ones(len(uv2))]
    score = 0.0
    for lines, pts in ((x1 @ F.T, x2), (x2 @ F, x1)):
        d2 = np.sum(lines * pts, axis=1) ** 2 / np.maximum(lines[:, 0] ** 2 + lines[:, 1] ** 2, 1e-12)
        chi = d2 / sigma**2
        score += float(np.sum(np.where(chi < _CHI2_1DOF, _CHI2_2DOF - chi, 0.0)))
    return score


def homography_score(H: np.ndarray, uv1: np.ndarray, uv2: np.ndarray, sigma: float) -> float:
    """ORB-SLAM's support score of a homography: symmetric transfer errors, χ² gated and summed.

    :param H: 3×3 homography mapping view 1 to view 2.
    :param uv1: (N, 2) pixels in view 1.
    :param uv2: (N, 2) pixels in view 2.
    :param sigma: pixel noise, pixels.
    :return: the score (higher is better).
    """
    score = 0.0
    for M, a, b in ((H, uv1, uv2), (np.linalg.inv(H), uv2, uv1)):
        q = np.c_[a, np.ones(len(a))] @ M.T
        q = q[:, :2] / np.where(np.abs(q[:, 2:]) > 1e-12, q[:, 2:], 1e-12)
        chi = np.sum((q - b) ** 2, axis=1) / sigma**2
        score += float(np.sum(np.where(chi < _CHI2_2DOF, _CHI2_2DOF - chi, 0.0)))
    return score


def initialize_two_view(
    K: np.ndarray,
    uv1: np.ndarray,
    uv2: np.ndarray,
    min_matches: int = 100,
    min_points: int = 50,
    min_parallax_deg: float = 1.0,
    min_median_parallax_deg: float = 1.0,
    max_reproj_px: float = 2.0,
    ambiguity_ratio: float = 0.75,
    seed: int = 0,
) -> TwoViewResult | None:
    """Relative pose and initial map from matched pixels of two views.

    :param K: 3×3 camera matrix.
    :param uv1: (N, 2) pixels in the reference view.
    :param uv2: (N, 2) matching pixels in the current view.
    :param min_matches: fewest matches worth trying.
    :param min_points: fewest well-triangulated points accepted.
    :param min_parallax_deg: smallest parallax of a kept point.
    :param min_median_parallax_deg: smallest median parallax of the kept points accepted; a longer baseline
        gives a better first map and less scale drift later.
    :param max_reproj_px: RANSAC and triangulation reprojection threshold, pixels.
    :param ambiguity_ratio: refuse when a clearly different motion has this fraction of the winner's points.
    :param seed: seed of OpenCV's RNG, set before each RANSAC.
    :return: the initialisation, or None when the pair is degenerate or fails a gate.
    """
    n = len(uv1)
    if n < max(min_matches, 8):
        return None
    p1 = np.ascontiguousarray(uv1, dtype=np.float64)
    p2 = np.ascontiguousarray(uv2, dtype=np.float64)
    sigma = max_reproj_px / 2
    essential: list[tuple[np.ndarray, np.ndarray]] = []  # (T_cw, RANSAC inliers)
    score_e = 0.0
    cv2.setRNGSeed(seed)
    try:  # OpenCV 5 raises on zero-motion pairs; that is a rejected pair, not an error
        E, mask_e = cv2.findEssentialMat(p1, p2, K, method=cv2.USAC_ACCURATE, prob=0.999, threshold=sigma)
        if E is not None and mask_e is not None and E.shape[0] >= 3:
            inl = mask_e.ravel() > 0
            Kinv = np.linalg.inv(K)
            for k in range(E.shape[0] // 3):
                Ek = E[3 * k : 3 * k + 3]
                score = epipolar_score(Kinv.T @ Ek @ Kinv, p1, p2, sigma)
                if score > score_e:
                    _, R, t, _ = cv2.recoverPose(Ek, p1[inl], p2[inl], K)
                    essential, score_e = [(_motion(R, t), inl)], score
    except cv2.error:
        pass
    homography: list[tuple[np.ndarray, np.ndarray]] = []
    score_h = 0.0
    cv2.setRNGSeed(seed)
    try:
        H, mask_h = cv2.findHomography(p1, p2, cv2.USAC_ACCURATE, max_reproj_px)
        if H is not None and mask_h is not None and abs(np.linalg.det(H)) > 1e-12:
            inl = mask_h.ravel() > 0
            score_h = homography_score(H, p1, p2, sigma)
            _, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
            homography = [(_motion(R, t), inl) for R, t in zip(Rs, ts)]
    except cv2.error:
        pass
    # ORB-SLAM's model choice: the homography only when it explains the matches about as well (planar or
    # low-parallax scenes); otherwise its spurious decompositions can out-triangulate the true motion
    if score_e + score_h <= 0:
        return None
    use_h = score_h / (score_h + score_e) > 0.45
    model = "homography" if use_h else "essential"
    # Hypotheses are ranked by the points they put in front of both cameras within the reprojection
    # threshold, parallax aside (as ORB-SLAM does): requiring parallax would favour a wrong sideways motion,
    # which manufactures parallax, over the true forward one.
    scored = []  # (supported points, is a homography hypothesis, T_cw, points, mask)
    for from_h, hypotheses in ((True, homography), (False, essential)):
        for T, inl in hypotheses:
            if np.linalg.norm(T[:3, 3]) < 1e-9:
                continue
            T = T.copy()
            T[:3, 3] /= np.linalg.norm(T[:3, 3])
            pts, ok = triangulate(K, np.eye(4), T, p1, p2, max_reproj_px, min_parallax_deg=0.0)
            ok &= inl
            scored.append((int(ok.sum()), from_h, T, pts, ok))
    best = max((s for s in scored if s[1] == use_h), key=lambda s: s[0], default=None)
    if best is None:
        return None
    n_good, _, T, pts, ok = best
    # Refuse an ambiguous pair: a clearly different motion, from either model, that explains almost as many
    # points. Near-planar views (a wall and the floor) and short baselines yield such twins; more motion, or
    # points off the plane, tell them apart.
    for n_other, _, T_other, _, _ in scored:
        if n_other > ambiguity_ratio * n_good and _different_motion(T, T_other):
            return None
    ok &= parallax_cos(pts, np.zeros(3), invert_pose(T)[:3, 3]) < np.cos(np.radians(min_parallax_deg))
    if ok.sum() < min_points:
        return None
    c2 = invert_pose(T)[:3, 3]
    parallax = np.degrees(np.arccos(np.clip(parallax_cos(pts[ok], np.zeros(3), c2), -1.0, 1.0)))
    median_parallax = float(np.median(parallax))
    if median_parallax < min_median_parallax_deg:
        return None
    idx = np.flatnonzero(ok)
    median_depth = float(np.median(pts[idx, 2]))
    if not np.isfinite(median_depth) or median_depth <= 0:
        return None
    T[:3, 3] /= median_depth
    return TwoViewResult(T, pts[idx] / median_depth, idx, median_parallax, model)
