"""Monocular ORB tracker after PTAM and ORB-SLAM: two-view initialisation, guided map tracking, keyframes.

Per frame: ORB features; a constant-velocity prediction of the pose; every map point projected with it and
matched only inside a window around its projection; PnP RANSAC, then a second, narrower guided pass and a
Levenberg-Marquardt refinement. Keyframes triangulate new points against the previous keyframes along
epipolar lines. Tracking fails for physical reasons only (see :class:`TrackerConfig` and docs/tracker.md).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from sb3_slamirl.slam.bundle_adjustment import local_bundle_adjustment
from sb3_slamirl.slam.geometry import (
    dlt_normal_equations,
    invert_pose,
    pose_from_rvec,
    project,
    refine_pose,
    reprojection_inliers,
    rvec_from_pose,
    solve_normal_equations,
    solve_pnp,
    triangulate,
)
from sb3_slamirl.slam.initializer import initialize_two_view
from sb3_slamirl.slam.map import Keyframe, MapPoints
from sb3_slamirl.slam.matching import fundamental_from_poses, match_epipolar, match_in_windows
from sb3_slamirl.slam.types import TrackingResult, TrackingState


@dataclass
class TrackerConfig:
    """Thresholds of the tracker; defaults follow ORB-SLAM and PTAM where those define them.

    Pixel sizes are fractions of the image width, so one config serves every resolution.

    :param scale_factor: ORB pyramid scale between levels (ORB-SLAM: 1.2).
    :param n_levels: ORB pyramid levels (ORB-SLAM: 8).
    :param fast_threshold: FAST corner threshold of the ORB detector.
    :param edge_threshold: border, pixels, where ORB detects no features (also its patch size).
    :param init_min_matches: fewest reference-to-current matches to attempt (and keep) a two-view
        initialisation (ORB-SLAM: 100).
    :param init_min_points: fewest triangulated points for the initial map (ORB-SLAM: 50).
    :param init_min_parallax_deg: smallest median parallax of the initial map (ORB-SLAM: 1°; more here, where
        keypoints are noisier, to limit the scale drift a short first baseline causes).
    :param init_window: search radius for initialisation matches around their last position, × width.
    :param track_window: search radius around projected map points, × width.
    :param wide_window: search radius of the retry when the first pass finds too few matches, × width.
    :param refine_window: search radius of the second pass, after the first pose, × width.
    :param max_descriptor_distance: largest Hamming distance of a tracking match (ORB-SLAM: 50 to 100).
    :param match_ratio: Lowe's ratio inside a search window (ORB-SLAM: 0.9 for projection search).
    :param pnp_reproj_px: PnP inlier threshold at 320 px width, scaled with width (≈ ORB-SLAM's χ² 5.99 at σ=1).
    :param pnp_iterations: RANSAC iterations of PnP.
    :param min_inliers: a frame tracks well with at least this many PnP inliers (ORB-SLAM: 30).
    :param lost_after_frames: consecutive frames under ``min_inliers`` after which tracking is LOST (PTAM: 3);
        the frames before are POOR. LOST holds until :meth:`MonocularTracker.reset`.
    :param min_pose_inliers: fewest inliers for a POOR frame's pose to be reported and used.
    :param max_view_angle_deg: a map point is predicted visible only within this angle of its mean viewing
        direction (ORB-SLAM: 60°).
    :param kf_tracked_ratio: insert a keyframe when inliers fall under this fraction of the last keyframe's
        (ORB-SLAM: 0.9).
    :param kf_urgent_ratio: insert a keyframe regardless of baseline under this fraction.
    :param kf_min_baseline: smallest distance from the last keyframe, × median depth of the tracked points, for a
        keyframe under ``kf_tracked_ratio`` (PTAM uses a minimum distance scaled by scene depth).
    :param kf_max_interval: insert a keyframe at least every this many frames.
    :param kf_min_inliers: no keyframe from a frame with fewer inliers (ORB-SLAM: 15).
    :param kf_neighbours: previous keyframes a new keyframe triangulates against.
    :param kf_window: keyframes kept for triangulation and bundle adjustment (older ones are dropped; the map
        points stay).
    :param tri_reproj_px: triangulation reprojection threshold at 320 px width, scaled with width.
    :param tri_min_parallax_deg: smallest parallax of a new map point.
    :param tri_epipolar_px: epipolar search band at 320 px width, scaled with width.
    :param tri_max_descriptor_distance: largest Hamming distance of a triangulation match (ORB-SLAM: 50).
    :param tri_ratio: Lowe's ratio of triangulation matches.
    :param cull_min_found_ratio: cull a point found in fewer than this fraction of the frames predicting it
        (ORB-SLAM: 0.25) ...
    :param cull_min_visible: ... once it has been predicted in at least this many frames.
    :param local_ba: run local bundle adjustment over the keyframe window at each keyframe.
    :param ba_iterations: function evaluations of the local bundle adjustment.
    """

    scale_factor: float = 1.2
    n_levels: int = 8
    fast_threshold: int = 12
    edge_threshold: int = 19
    init_min_matches: int = 100
    init_min_points: int = 50
    init_min_parallax_deg: float = 2.0
    init_window: float = 0.15
    track_window: float = 0.05
    wide_window: float = 0.2
    refine_window: float = 0.01
    max_descriptor_distance: int = 64
    match_ratio: float = 0.9
    pnp_reproj_px: float = 2.5
    pnp_iterations: int = 100
    min_inliers: int = 30
    lost_after_frames: int = 3
    min_pose_inliers: int = 12
    max_view_angle_deg: float = 60.0
    kf_tracked_ratio: float = 0.9
    kf_urgent_ratio: float = 0.5
    kf_min_baseline: float = 0.05
    kf_max_interval: int = 20
    kf_min_inliers: int = 20
    kf_neighbours: int = 2
    kf_window: int = 8
    tri_reproj_px: float = 2.0
    tri_min_parallax_deg: float = 1.0
    tri_epipolar_px: float = 2.0
    tri_max_descriptor_distance: int = 50
    tri_ratio: float = 0.8
    cull_min_found_ratio: float = 0.25
    cull_min_visible: int = 5
    local_ba: bool = False
    ba_iterations: int = 20


def _check_camera_matrix(camera_matrix: np.ndarray) -> np.ndarray:
    K = np.asarray(camera_matrix, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"camera_matrix must be 3×3, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError(f"camera_matrix must be finite, got {K.tolist()}")
    if abs(np.linalg.det(K)) < 1e-12 or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera_matrix must be invertible with positive focal lengths, got {K.tolist()}")
    return K


class MonocularTracker:
    """Monocular visual tracker: feed it frames with :meth:`track`, read pose, state and map.

    The world frame is the first camera of the initialisation, with the initial map's median depth as unit
    length (a monocular tracker cannot observe metric scale).

    :param camera_matrix: 3×3 pinhole camera matrix of the (undistorted) images.
    :param n_features: ORB features per frame.
    :param config: thresholds; defaults when None.
    :param seed: seed of OpenCV's RNG, set before every RANSAC, so equal inputs give equal outputs.
    """

    def __init__(
        self,
        camera_matrix: np.ndarray,
        n_features: int = 1000,
        config: TrackerConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.K = _check_camera_matrix(camera_matrix)
        if int(n_features) < 1:
            raise ValueError(f"n_features must be positive, got {n_features}")
        self.n_features = int(n_features)
        self.config = config if config is not None else TrackerConfig()
        self.seed = int(seed)
        c = self.config
        self._orb = cv2.ORB_create(
            nfeatures=self.n_features,
            scaleFactor=c.scale_factor,
            nlevels=c.n_levels,
            edgeThreshold=c.edge_threshold,
            patchSize=c.edge_threshold,
            fastThreshold=c.fast_threshold,
        )
        self.reset()

    # ------------------------------------------------------------------ public API

    def reset(self) -> None:
        """Forget the map, the keyframes and the trajectory; the next frame starts a new initialisation."""
        self.state = TrackingState.NOT_INITIALIZED
        self.points = MapPoints()
        self.keyframes: list[Keyframe] = []
        self._n_keyframes = 0
        self._image_shape: tuple[int, int] | None = None
        self._frame_index = -1
        self._ref: dict[str, np.ndarray] | None = None
        self._T_cw: np.ndarray | None = None
        self._velocity = np.eye(4)
        self._bad_streak = 0
        self._frames_since_kf = 0
        self._kf_inliers = 0
        self._last_ids = np.zeros(0, dtype=np.int64)
        self._trajectory: list[tuple[int, np.ndarray]] = []

    def snapshot(self) -> dict[str, Any]:
        """Everything :meth:`track` changes (map, keyframes, motion model, counters), as an independent copy.

        Tracking is deterministic (RANSAC is seeded), so restoring a snapshot and feeding the same
        frames reproduces the same results: what a look-ahead planner needs to try a motion and undo it.
        """
        # The ORB detector is configuration, not state (and OpenCV objects cannot be deep-copied).
        return copy.deepcopy({k: v for k, v in vars(self).items() if k != "_orb"})

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Put the tracker back into the state of :meth:`snapshot` (which stays reusable).

        :param snapshot: a value returned by :meth:`snapshot` of this tracker.
        :raises ValueError: when ``snapshot`` is not one.
        """
        expected = set(vars(self)) - {"_orb"}
        if not isinstance(snapshot, dict) or set(snapshot) != expected:
            raise ValueError("not a MonocularTracker snapshot: expected the dict returned by snapshot()")
        vars(self).update(copy.deepcopy(snapshot))

    @property
    def map_points(self) -> np.ndarray:
        """(N, 3) map point positions in the world frame."""
        return self.points.xyz.copy()

    @property
    def map_colors(self) -> np.ndarray:
        """(N, 3) uint8 RGB colour of each map point, sampled where it was first seen."""
        return self.points.colors.copy()

    @property
    def map_point_ids(self) -> np.ndarray:
        """(N,) int64 ids of the map points, row-aligned with :attr:`map_points`."""
        return self.points.ids.copy()

    @property
    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Frame indices (since the last reset) and (F, 4, 4) ``T_wc`` of every frame with a reported pose."""
        if not self._trajectory:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 4, 4))
        idx, poses = zip(*self._trajectory)
        return np.asarray(idx, dtype=np.int64), np.stack(poses)

    def track(self, image: np.ndarray) -> TrackingResult:
        """Process one frame.

        :param image: RGB ``uint8`` H×W×3 or grey ``uint8`` H×W; every frame after a reset must have the same size.
        :return: state, pose and statistics of this frame.
        :raises ValueError: for a wrong dtype, shape or a frame size change.
        """
        gray, rgb = self._check_image(image)
        self._frame_index += 1
        uv, desc, colors = self._detect(gray, rgb)
        if self.state == TrackingState.LOST:
            return TrackingResult(TrackingState.LOST, None, keypoints=uv.astype(np.float32), **self._no_match(uv))
        if self.state == TrackingState.NOT_INITIALIZED:
            return self._initialize(uv, desc, colors)
        return self._track_map(uv, desc, colors)

    # ------------------------------------------------------------------ frames

    def _check_image(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(image, np.ndarray):
            raise ValueError(f"image must be a numpy array, got {type(image).__name__}")
        if image.dtype != np.uint8:
            raise ValueError(f"image must be uint8, got dtype {image.dtype}")
        if image.ndim == 2:
            gray = image
            rgb = np.repeat(image[:, :, None], 3, axis=2)
        elif image.ndim == 3 and image.shape[2] == 3:
            rgb = image
            gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        else:
            raise ValueError(f"image must be H×W (grey) or H×W×3 (RGB), got shape {image.shape}")
        if min(gray.shape) < 16:
            raise ValueError(f"image must be at least 16×16 pixels, got shape {image.shape}")
        if self._image_shape is None:
            self._image_shape = gray.shape
        elif gray.shape != self._image_shape:
            raise ValueError(f"image size changed from {self._image_shape} to {gray.shape}; call reset() first")
        return np.ascontiguousarray(gray), rgb

    def _detect(self, gray: np.ndarray, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        kps, desc = self._orb.detectAndCompute(gray, None)
        if desc is None or len(kps) == 0:
            return np.zeros((0, 2)), np.zeros((0, 32), dtype=np.uint8), np.zeros((0, 3), dtype=np.uint8)
        uv = cv2.KeyPoint_convert(kps).astype(np.float64)
        h, w = gray.shape
        px = np.clip(np.rint(uv).astype(np.int64), 0, [w - 1, h - 1])
        return uv, desc, rgb[px[:, 1], px[:, 0]]

    @property
    def _width(self) -> int:
        return self._image_shape[1]

    def _px(self, fraction: float) -> float:
        return fraction * self._width

    def _px320(self, pixels: float) -> float:
        return pixels * self._width / 320.0

    @staticmethod
    def _no_match(uv: np.ndarray) -> dict[str, np.ndarray]:
        return {"matched": np.zeros(len(uv), dtype=bool), "inliers": np.zeros(len(uv), dtype=bool)}

    # ------------------------------------------------------------------ initialisation

    def _set_reference(self, uv: np.ndarray, desc: np.ndarray, colors: np.ndarray) -> None:
        if len(uv) >= self.config.init_min_matches:
            self._ref = {"uv": uv, "desc": desc, "colors": colors, "last_uv": uv.copy(), "frame": self._frame_index}
        else:
            self._ref = None

    def _initialize(self, uv: np.ndarray, desc: np.ndarray, colors: np.ndarray) -> TrackingResult:
        c = self.config
        result = TrackingResult(TrackingState.NOT_INITIALIZED, None, keypoints=uv.astype(np.float32))
        result.matched, result.inliers = self._no_match(uv).values()
        if self._ref is None:
            self._set_reference(uv, desc, colors)
            return result
        ref = self._ref
        # ORB-SLAM's initialiser: search around where each reference feature was last matched
        qi, ki = match_in_windows(ref["last_uv"], ref["desc"], uv, desc, self._px(c.init_window), 50, c.match_ratio)
        result.n_matches = result.overlap = len(qi)
        result.matched[ki] = True
        if len(qi) < c.init_min_matches:
            self._set_reference(uv, desc, colors)
            return result
        ref["last_uv"][qi] = uv[ki]
        init = initialize_two_view(
            self.K,
            ref["uv"][qi],
            uv[ki],
            min_matches=c.init_min_matches,
            min_points=c.init_min_points,
            min_parallax_deg=c.tri_min_parallax_deg,
            min_median_parallax_deg=c.init_min_parallax_deg,
            max_reproj_px=self._px320(c.tri_reproj_px),
            seed=self.seed,
        )
        if init is None:
            return result
        qi, ki = qi[init.match_index], ki[init.match_index]
        kf0 = self._add_keyframe(np.eye(4), ref["uv"], ref["desc"], ref["colors"])
        kf1 = self._add_keyframe(init.T_cw, uv, desc, colors)
        normals = self._normals(init.points_w, [kf0.T_cw, kf1.T_cw])
        P = init.points_w
        M = dlt_normal_equations(self.K, kf0.T_cw, ref["uv"][qi], P) + dlt_normal_equations(self.K, kf1.T_cw, uv[ki], P)
        ids = self.points.add(init.points_w, desc[ki], colors[ki], normals, kf1.index, M)
        kf0.point_ids[qi] = ids
        kf1.point_ids[ki] = ids
        # the motion happened over several frames: spread it evenly for the constant-velocity model
        steps = max(self._frame_index - int(ref["frame"]), 1)
        rvec, tvec = rvec_from_pose(init.T_cw)
        self._velocity = pose_from_rvec(rvec / steps, tvec / steps)
        self._T_cw = init.T_cw
        self._ref = None
        self._kf_inliers = len(ids)
        self._frames_since_kf = 0
        self.state = TrackingState.OK
        self._last_ids = np.sort(ids)
        self._trajectory.append((self._frame_index, invert_pose(init.T_cw)))
        result.state = TrackingState.OK
        result.T_wc = invert_pose(init.T_cw)
        result.n_inliers = len(ids)
        result.inliers[ki] = True
        result.n_map_points = len(self.points)
        result.is_keyframe = True
        result.map_point_ids = self._last_ids.copy()
        return result

    # ------------------------------------------------------------------ tracking

    def _visible(self, T_cw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices and projections of map points predicted in view from ``T_cw``."""
        uv, z = project(self.K, T_cw, self.points.xyz)
        h, w = self._image_shape
        ok = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        center = invert_pose(T_cw)[:3, 3]
        ray = self.points.xyz - center
        cos = np.einsum("ij,ij->i", ray, self.points.normals) / np.maximum(np.linalg.norm(ray, axis=1), 1e-12)
        ok &= cos >= np.cos(np.radians(self.config.max_view_angle_deg))
        idx = np.flatnonzero(ok)
        return idx, uv[idx]

    def _guided_match(
        self, T_cw: np.ndarray, uv: np.ndarray, desc: np.ndarray, radius: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(visible point indices, matched point indices, matched keypoint indices) around projections."""
        vis, proj = self._visible(T_cw)
        c = self.config
        qi, ki = match_in_windows(
            proj, self.points.desc[vis], uv, desc, radius, c.max_descriptor_distance, c.match_ratio
        )
        return vis, vis[qi], ki

    def _estimate_pose(
        self, uv: np.ndarray, desc: np.ndarray, T_pred: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Guided matching and PnP: (T_cw or None, visible, matched point idx, matched kp idx, inlier mask)."""
        c = self.config
        reproj = self._px320(c.pnp_reproj_px)
        vis, pi, ki = self._guided_match(T_pred, uv, desc, self._px(c.track_window))
        if len(pi) < 2 * c.min_inliers:
            # a sudden change of motion leaves the prediction far off: search wider before giving up
            for T_try in (T_pred, self._T_cw):
                wide = self._guided_match(T_try, uv, desc, self._px(c.wide_window))
                if len(wide[1]) > len(pi):
                    vis, pi, ki = wide
        pnp = solve_pnp(self.K, self.points.xyz[pi], uv[ki], T_pred, reproj, c.pnp_iterations, seed=self.seed)
        if pnp is None:
            return None, vis, pi, ki, np.zeros(len(pi), dtype=bool)
        T, _ = pnp
        # second pass: the first pose predicts projections to a few pixels, so every visible point can be sought
        vis, pi, ki = self._guided_match(T, uv, desc, self._px(c.refine_window))
        T, inl = refine_pose(self.K, self.points.xyz[pi], uv[ki], T, reproj)
        return T, vis, pi, ki, inl

    def _track_map(self, uv: np.ndarray, desc: np.ndarray, colors: np.ndarray) -> TrackingResult:
        c = self.config
        T_pred = self._velocity @ self._T_cw
        T, vis, pi, ki, inl = self._estimate_pose(uv, desc, T_pred)
        n_inl = int(inl.sum())
        self.points.n_visible[vis] += 1
        self.points.n_found[pi[inl]] += 1
        if T is not None and n_inl >= c.min_inliers:
            self._bad_streak = 0
            state = TrackingState.OK
        else:
            self._bad_streak += 1
            state = TrackingState.LOST if self._bad_streak >= c.lost_after_frames else TrackingState.POOR
        if T is None or n_inl < c.min_pose_inliers:
            T = None
            T_next = T_pred  # coast on the motion model
        else:
            T_next = T
        self._velocity = T_next @ invert_pose(self._T_cw)
        self._T_cw = T_next
        self.state = state
        ids = np.sort(self.points.ids[pi[inl]]) if T is not None else np.zeros(0, dtype=np.int64)
        overlap = len(np.intersect1d(ids, self._last_ids, assume_unique=True))
        self._last_ids = ids
        self._frames_since_kf += 1
        is_kf = False
        if (
            state != TrackingState.LOST
            and T is not None
            and n_inl >= c.kf_min_inliers
            and self._needs_keyframe(T, pi[inl])
        ):
            point_ids = np.full(len(uv), -1, dtype=np.int64)
            point_ids[ki[inl]] = self.points.ids[pi[inl]]
            self.points.desc[pi[inl]] = desc[ki[inl]]  # the latest view matches the next frames best
            self._kf_inliers = n_inl + self._insert_keyframe(T, uv, desc, colors, point_ids, pi[inl])
            self._frames_since_kf = 0
            is_kf = True
        matched = np.zeros(len(uv), dtype=bool)
        matched[ki] = True
        inliers = np.zeros(len(uv), dtype=bool)
        if T is not None:
            inliers[ki[inl]] = True
            self._trajectory.append((self._frame_index, invert_pose(T)))
        return TrackingResult(
            state=state,
            T_wc=invert_pose(T) if T is not None else None,
            n_matches=len(pi),
            n_inliers=n_inl if T is not None else 0,
            overlap=overlap,
            keypoints=uv.astype(np.float32),
            matched=matched,
            inliers=inliers,
            n_map_points=len(self.points),
            is_keyframe=is_kf,
            map_point_ids=ids,
        )

    # ------------------------------------------------------------------ mapping

    def _needs_keyframe(self, T_cw: np.ndarray, tracked: np.ndarray) -> bool:
        """PTAM's baseline rule combined with ORB-SLAM's tracked-fraction rule.

        A keyframe is due when the map the last keyframe saw is fading (inliers under ``kf_tracked_ratio`` of
        what it observed) and the camera moved far enough for new points to have parallax (``kf_min_baseline``
        × median scene depth); or at once when the map is nearly gone (``kf_urgent_ratio``); or every
        ``kf_max_interval`` frames.
        """
        c = self.config
        n = len(tracked)
        if n < c.kf_urgent_ratio * self._kf_inliers or self._frames_since_kf >= c.kf_max_interval:
            return True
        if n >= c.kf_tracked_ratio * self._kf_inliers:
            return False
        depth = np.median(project(self.K, T_cw, self.points.xyz[tracked])[1])
        baseline = np.linalg.norm(invert_pose(T_cw)[:3, 3] - invert_pose(self.keyframes[-1].T_cw)[:3, 3])
        return bool(baseline >= c.kf_min_baseline * depth)

    def _add_keyframe(self, T_cw: np.ndarray, uv: np.ndarray, desc: np.ndarray, colors: np.ndarray) -> Keyframe:
        kf = Keyframe(self._n_keyframes, T_cw.copy(), uv, desc, colors, np.full(len(uv), -1, dtype=np.int64))
        self._n_keyframes += 1
        self.keyframes.append(kf)
        del self.keyframes[: -self.config.kf_window]
        return kf

    @staticmethod
    def _normals(points_w: np.ndarray, poses: list[np.ndarray]) -> np.ndarray:
        n = np.zeros_like(points_w)
        for T in poses:
            ray = points_w - invert_pose(T)[:3, 3]
            n += ray / np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    def _insert_keyframe(
        self,
        T_cw: np.ndarray,
        uv: np.ndarray,
        desc: np.ndarray,
        colors: np.ndarray,
        point_ids: np.ndarray,
        tracked: np.ndarray,
    ) -> int:
        """Add a keyframe, refine the points it sees, triangulate new ones; return how many were created."""
        c = self.config
        neighbours = self.keyframes[-c.kf_neighbours :][::-1]
        created = 0
        kf = self._add_keyframe(T_cw, uv, desc, colors)
        kf.point_ids = point_ids
        self._refine_points(kf)
        for nb in neighbours:
            free_new = np.flatnonzero(kf.point_ids < 0)
            free_nb = np.flatnonzero(self.points.index_of(nb.point_ids) < 0)
            F = fundamental_from_poses(self.K, nb.T_cw, kf.T_cw)
            i1, i2 = match_epipolar(
                F,
                nb.uv[free_nb],
                nb.desc[free_nb],
                uv[free_new],
                desc[free_new],
                self._px320(c.tri_epipolar_px),
                c.tri_max_descriptor_distance,
                c.tri_ratio,
            )
            i1, i2 = free_nb[i1], free_new[i2]
            pts, ok = self._triangulate_pair(nb, kf, i1, i2)
            if not ok.any():
                continue
            i1, i2, pts = i1[ok], i2[ok], pts[ok]
            M = dlt_normal_equations(self.K, nb.T_cw, nb.uv[i1], pts) + dlt_normal_equations(
                self.K, kf.T_cw, uv[i2], pts
            )
            ids = self.points.add(pts, desc[i2], colors[i2], self._normals(pts, [nb.T_cw, kf.T_cw]), kf.index, M)
            nb.point_ids[i1] = ids
            kf.point_ids[i2] = ids
            created += len(ids)
        self._cull(tracked)
        if c.local_ba:
            local_bundle_adjustment(self.K, self.keyframes, self.points, self._px320(c.pnp_reproj_px), c.ba_iterations)
            self._T_cw = self.keyframes[-1].T_cw.copy()
        return created

    def _refine_points(self, kf: Keyframe) -> None:
        """Re-triangulate the points a new keyframe observes from all their keyframe observations.

        Two-view depths from short baselines are poor; the least-squares point over every keyframe that saw it
        improves as the baseline grows, at the cost of one 4×4 eigen-decomposition per point.
        """
        p = self.points
        kp = np.flatnonzero(kf.point_ids >= 0)
        idx = p.index_of(kf.point_ids[kp])
        kp, idx = kp[idx >= 0], idx[idx >= 0]
        p.normal_eq[idx] += dlt_normal_equations(self.K, kf.T_cw, kf.uv[kp], p.xyz[idx])
        pts, ok = solve_normal_equations(p.normal_eq[idx])
        ok &= reprojection_inliers(self.K, kf.T_cw, pts, kf.uv[kp], self._px320(self.config.tri_reproj_px))
        p.xyz[idx[ok]] = pts[ok]

    def _triangulate_pair(
        self, kf1: Keyframe, kf2: Keyframe, i1: np.ndarray, i2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        return triangulate(
            self.K,
            kf1.T_cw,
            kf2.T_cw,
            kf1.uv[i1],
            kf2.uv[i2],
            self._px320(c.tri_reproj_px),
            c.tri_min_parallax_deg,
        )

    def _cull(self, tracked: np.ndarray) -> None:
        """Drop points rarely found where predicted, except ``tracked`` (indices of this frame's inliers)."""
        c = self.config
        p = self.points
        ratio = p.n_found / np.maximum(p.n_visible, 1)
        keep = ~((p.n_visible >= c.cull_min_visible) & (ratio < c.cull_min_found_ratio))
        keep[tracked] = True
        if not keep.all():
            p.keep(keep)
