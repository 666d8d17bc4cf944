"""Two-view map initialisation from the essential matrix or, for planar scenes like floors, a homography.

Both models are fitted with RANSAC and every motion hypothesis they yield is triangulated; the hypothesis with
the most points in front of both cameras, with low reprojection error and enough parallax, wins. The gates
(matches, triangulated points, parallax, a clear winner among homography decompositions) refuse to start a map
from a pure rotation or a too-short baseline, where depth is unobservable.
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


def _motion(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def initialize_two_view(
    K: np.ndarray,
    uv1: np.ndarray,
    uv2: np.ndarray,
    min_matches: int = 100,
    min_points: int = 50,
    min_parallax_deg: float = 1.0,
    max_reproj_px: float = 2.0,
    seed: int = 0,
) -> TwoViewResult | None:
    """Relative pose and initial map from matched pixels of two views.

    :param K: 3×3 camera matrix.
    :param uv1: (N, 2) pixels in the reference view.
    :param uv2: (N, 2) matching pixels in the current view.
    :param min_matches: fewest matches worth trying.
    :param min_points: fewest well-triangulated points accepted.
    :param min_parallax_deg: smallest per-point parallax kept, and smallest median parallax accepted.
    :param max_reproj_px: RANSAC and triangulation reprojection threshold, pixels.
    :param seed: seed of OpenCV's RNG, set before each RANSAC.
    :return: the initialisation, or None when the pair is degenerate or fails a gate.
    """
    n = len(uv1)
    if n < max(min_matches, 8):
        return None
    p1 = np.ascontiguousarray(uv1, dtype=np.float64)
    p2 = np.ascontiguousarray(uv2, dtype=np.float64)
    candidates: list[tuple[str, np.ndarray, np.ndarray]] = []  # (model, T_cw, RANSAC inlier mask)
    cv2.setRNGSeed(seed)
    try:  # OpenCV 5 raises on zero-motion pairs; that is a rejected pair, not an error
        E, mask_e = cv2.findEssentialMat(p1, p2, K, method=cv2.RANSAC, prob=0.999, threshold=max_reproj_px / 2)
        if E is not None and mask_e is not None and E.shape[0] >= 3:
            inl = mask_e.ravel() > 0
            for k in range(E.shape[0] // 3):
                _, R, t, _ = cv2.recoverPose(E[3 * k : 3 * k + 3], p1[inl], p2[inl], K)
                candidates.append(("essential", _motion(R, t), inl))
    except cv2.error:
        pass
    homography: list[tuple[str, np.ndarray, np.ndarray]] = []
    cv2.setRNGSeed(seed)
    try:
        H, mask_h = cv2.findHomography(p1, p2, cv2.RANSAC, max_reproj_px)
        if H is not None and mask_h is not None:
            inl = mask_h.ravel() > 0
            _, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
            homography = [("homography", _motion(R, t), inl) for R, t in zip(Rs, ts)]
    except cv2.error:
        pass
    scored = []
    for model, T, inl in [*candidates, *homography]:
        if np.linalg.norm(T[:3, 3]) < 1e-9:
            continue
        T = T.copy()
        T[:3, 3] /= np.linalg.norm(T[:3, 3])
        pts, ok = triangulate(K, np.eye(4), T, p1, p2, max_reproj_px, min_parallax_deg)
        ok &= inl
        scored.append((int(ok.sum()), model, T, pts, ok))
    if not scored:
        return None
    scored.sort(key=lambda s: s[0], reverse=True)
    n_good, model, T, pts, ok = scored[0]
    if n_good < min_points:
        return None
    # a homography decomposes into several motions; refuse when another explains almost as many points
    rivals = [s[0] for s in scored[1:] if s[1] == "homography" and model == "homography"]
    if rivals and rivals[0] > 0.75 * n_good and not any(s[1] == "essential" and s[0] > 0.9 * n_good for s in scored):
        return None
    c2 = invert_pose(T)[:3, 3]
    parallax = np.degrees(np.arccos(np.clip(parallax_cos(pts[ok], np.zeros(3), c2), -1.0, 1.0)))
    median_parallax = float(np.median(parallax))
    if median_parallax < min_parallax_deg:
        return None
    idx = np.flatnonzero(ok)
    median_depth = float(np.median(pts[idx, 2]))
    if not np.isfinite(median_depth) or median_depth <= 0:
        return None
    T[:3, 3] /= median_depth
    return TwoViewResult(T, pts[idx] / median_depth, idx, median_parallax, model)
