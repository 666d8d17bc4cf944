"""Trajectory accuracy with evo: Sim(3) alignment, ATE and RPE.

:class:`Sim3` is the one similarity alignment of the project: the recordings align the estimated
trajectory with it, and navigation maps the tracker's pose into the floor plan with it.

A monocular trajectory lives in its own frame and scale, so it is aligned to the ground truth with a similarity
transform (Umeyama with scale, done by evo) before any error is measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from evo.core import metrics
from evo.core.geometry import GeometryException, arc_len, umeyama_alignment
from evo.core.trajectory import PoseTrajectory3D

# Umeyama costs O(points) Python (evo loops over them); evenly spaced correspondences bound that
# cost and barely change the fitted transform.
_MAX_ALIGN_POINTS = 150


def to_trajectory(timestamps: np.ndarray, poses_wc: np.ndarray) -> PoseTrajectory3D:
    """An evo trajectory from timestamps and camera-to-world poses.

    :param timestamps: (F,) increasing times (frame indices will do).
    :param poses_wc: (F, 4, 4) camera-to-world poses.
    :return: the trajectory.
    :raises ValueError: when the lengths differ or a pose is not 4×4.
    """
    ts = np.asarray(timestamps, dtype=np.float64)
    poses = np.asarray(poses_wc, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) != len(ts):
        raise ValueError(f"need (F,) timestamps and (F, 4, 4) poses, got {ts.shape} and {poses.shape}")
    return PoseTrajectory3D(timestamps=ts, poses_se3=list(poses))


@dataclass
class TrajectoryErrors:
    """Errors of an estimated trajectory after Sim(3) alignment.

    :param ate_rmse: RMSE of the absolute translation error, ground-truth units.
    :param ate_percent: ``ate_rmse`` as a percentage of the ground-truth path length.
    :param rpe_rmse: RMSE of the frame-to-frame relative translation error, ground-truth units.
    :param path_length: ground-truth path length.
    :param scale: scale factor of the alignment (estimate units to ground-truth units).
    :param n_poses: poses compared.
    """

    ate_rmse: float
    ate_percent: float
    rpe_rmse: float
    path_length: float
    scale: float
    n_poses: int


def trajectory_errors(
    timestamps: np.ndarray, poses_est_wc: np.ndarray, poses_gt_wc: np.ndarray, rpe_delta: int = 1
) -> TrajectoryErrors:
    """ATE and RPE of an estimate against time-aligned ground truth, after Sim(3) alignment by evo.

    :param timestamps: (F,) times shared by both trajectories.
    :param poses_est_wc: (F, 4, 4) estimated camera-to-world poses.
    :param poses_gt_wc: (F, 4, 4) ground-truth camera-to-world poses.
    :param rpe_delta: frame gap of the relative pose error.
    :return: the errors.
    :raises ValueError: with fewer than 3 poses, where a similarity alignment is undetermined.
    """
    est = to_trajectory(timestamps, poses_est_wc)
    ref = to_trajectory(timestamps, poses_gt_wc)
    if est.num_poses < 3:
        raise ValueError(f"need at least 3 poses to align and compare, got {est.num_poses}")
    _, _, scale = est.align(ref, correct_scale=True)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    rpe = metrics.RPE(metrics.PoseRelation.translation_part, delta=rpe_delta, delta_unit=metrics.Unit.frames)
    rpe.process_data((ref, est))
    ate = float(ape.get_statistic(metrics.StatisticsType.rmse))
    length = float(ref.path_length)
    return TrajectoryErrors(
        ate_rmse=ate,
        ate_percent=100.0 * ate / length if length > 0 else float("nan"),
        rpe_rmse=float(rpe.get_statistic(metrics.StatisticsType.rmse)),
        path_length=length,
        scale=float(scale),
        n_poses=est.num_poses,
    )


@dataclass(frozen=True)
class Sim3:
    """A similarity transform ``x -> scale * rotation @ x + translation`` (tracker frame to world).

    :param rotation: 3×3 rotation.
    :param translation: (3,) translation.
    :param scale: scale factor.
    """

    rotation: np.ndarray
    translation: np.ndarray
    scale: float

    @classmethod
    def fit(cls, source: np.ndarray, target: np.ndarray) -> Sim3 | None:
        """Least-squares Sim(3) taking ``source`` points onto ``target`` (evo's Umeyama with scale).

        :param source: (N, 3) points, e.g. estimated camera positions in the tracker's frame.
        :param target: (N, 3) corresponding points, e.g. ground-truth positions.
        :return: the transform, or None with fewer than 3 points or a degenerate (collinear) set.
        """
        if len(source) < 3 or _collinear(target):
            return None
        if len(source) > _MAX_ALIGN_POINTS:
            keep = np.linspace(0, len(source) - 1, _MAX_ALIGN_POINTS).round().astype(int)
            source, target = source[keep], target[keep]
        try:
            rotation, translation, scale = umeyama_alignment(source.T, target.T, with_scale=True)
        except GeometryException:
            return None
        if not np.isfinite(scale) or scale <= 0:
            return None
        return cls(rotation, translation, float(scale))

    @classmethod
    def from_first_pose(
        cls, T_source: np.ndarray, T_target: np.ndarray, source: np.ndarray, target: np.ndarray
    ) -> Sim3 | None:
        """Sim(3) for a (nearly) straight trajectory, where Umeyama cannot fix the roll about the line.

        Rotation and anchor come from one pose pair, as evo's ``align_origin`` does
        (``T_target · T_source⁻¹``); the scale is the ratio of the path lengths (evo's ``arc_len``).

        :param T_source: 4×4 estimated pose of the first frame with an estimate.
        :param T_target: 4×4 ground-truth pose of the same frame.
        :param source: (N, 3) estimated positions from that frame on.
        :param target: (N, 3) corresponding ground-truth positions.
        :return: the transform, or None while the estimate has not moved.
        """
        length = arc_len(source)
        if len(source) < 2 or not length > 1e-9:
            return None
        scale = arc_len(target) / length
        rotation = T_target[:3, :3] @ T_source[:3, :3].T
        return cls(rotation, T_target[:3, 3] - scale * rotation @ T_source[:3, 3], float(scale))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform (N, 3) points.

        :param points: (N, 3) points in the source frame.
        """
        return self.scale * points @ self.rotation.T + self.translation


def _collinear(points: np.ndarray, tolerance_m: float = 0.05) -> bool:
    """Whether (N, 3) points lie within ``tolerance_m`` (RMS) of a line: Umeyama's roll about it is then noise."""
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False) / np.sqrt(len(points))
    return len(spread) < 2 or spread[1] < tolerance_m
