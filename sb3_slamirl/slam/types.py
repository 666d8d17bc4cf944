"""Data types of the monocular tracker's interface: images and a camera matrix in, a result out."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class TrackingState(enum.IntEnum):
    """Tracker state after a frame, after ORB-SLAM's Tracking states plus PTAM's 'poor' quality."""

    NOT_INITIALIZED = 0
    OK = 1
    POOR = 2
    LOST = 3


@dataclass
class TrackingResult:
    """What the tracker reports for one frame.

    :param state: the tracker's state after this frame.
    :param T_wc: 4×4 estimated camera-to-world pose, or None when no pose is known.
    :param n_matches: features matched to the map (or to the reference frame while initialising).
    :param n_inliers: matches consistent with the estimated pose (PnP or two-view RANSAC inliers).
    :param overlap: ΔFOV, features or map points in common with the previous view.
    :param keypoints: (N, 2) pixel positions of the frame's detected keypoints.
    :param matched: (N,) bool, keypoints matched to the map or reference.
    :param inliers: (N,) bool, keypoints that are pose inliers.
    :param n_map_points: size of the map after this frame.
    :param is_keyframe: whether this frame was inserted as a keyframe.
    :param map_point_ids: (M,) int64 ids of the map points that are pose inliers in this frame.
    """

    state: TrackingState
    T_wc: np.ndarray | None
    n_matches: int = 0
    n_inliers: int = 0
    overlap: int = 0
    keypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.float32))
    matched: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    n_map_points: int = 0
    is_keyframe: bool = False
    map_point_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
