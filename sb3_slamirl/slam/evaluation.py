"""Trajectory accuracy with evo: Sim(3) alignment, ATE and RPE.

A monocular trajectory lives in its own frame and scale, so it is aligned to the ground truth with a similarity
transform (Umeyama with scale, done by evo) before any error is measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from evo.core import metrics
from evo.core.trajectory import PoseTrajectory3D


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
