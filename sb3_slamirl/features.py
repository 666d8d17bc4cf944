"""The paper's per-step features φ(s, a, s') and its hand-crafted expert reward (Algorithm 2).

Both are functions of the same per-step quantities, so an env, a logged dataset and a planner
compute them identically:

- ``direction``: +1 for a forward step, -1 for a backward step;
- ``delta_theta_deg``: the heading change of the step, in degrees (sign ignored);
- ``delta_fov``: ΔFOV, the number of features the tracker has in common between the views before
  and after the step;
- ``slam_failed``: whether the tracker was LOST after the step.
"""

from __future__ import annotations

import numpy as np

FEATURE_NAMES: tuple[str, ...] = ("backward", "forward", "delta_theta", "delta_fov", "slam_failure")
"""Order of the entries of ``info["features"]`` and of every reward weight vector."""

FOV_CAP = 600
"""ΔFOV is capped at 600 common features (paper, section 3.1)."""

DELTA_THETA_RANGE_DEG = 30.0
"""Table 1 discretises |Δθ| over 0 to 30°; φ_Δθ is |Δθ| divided by this range."""

FAILURE_MODELS: tuple[str, ...] = ("absorbing", "terminal")
"""How SLAM failure is treated by the learners and every μ: ``absorbing`` (the default) or ``terminal``."""

ABSORBING_FAILURE_FEATURES = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
"""φ of the absorbing state after a SLAM failure under the ``absorbing`` failure model: no motion, failed.

``slamirl expert`` and ``slamirl irl`` use the same state for their learners and feature expectations."""


def step_features(direction: int, delta_theta_deg: float, delta_fov: float, slam_failed: bool) -> np.ndarray:
    """φ(s, a, s') in [0, 1]^5, ordered as :data:`FEATURE_NAMES`.

    :param direction: +1 (forward) or -1 (backward).
    :param delta_theta_deg: heading change of the step in degrees; its magnitude is used.
    :param delta_fov: features in common between subsequent views (capped at :data:`FOV_CAP`).
    :param slam_failed: True when tracking was lost by this step.
    :return: float64 array of shape (5,).
    """
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 (forward) or -1 (backward), got {direction!r}")
    if not np.isfinite(delta_theta_deg) or not np.isfinite(delta_fov):
        raise ValueError(f"non-finite step quantities: delta_theta_deg={delta_theta_deg}, delta_fov={delta_fov}")
    if delta_fov < 0:
        raise ValueError(f"delta_fov counts common features and cannot be negative, got {delta_fov}")
    return np.array(
        [
            float(direction == -1),
            float(direction == 1),
            min(abs(delta_theta_deg), DELTA_THETA_RANGE_DEG) / DELTA_THETA_RANGE_DEG,
            min(delta_fov, FOV_CAP) / FOV_CAP,
            float(slam_failed),
        ]
    )


def expert_reward(delta_fov: float, delta_theta_deg: float, slam_failed: bool) -> float:
    """The hand-crafted reward of the paper's Algorithm 2.

    The paper prints ``-10 + max(600, ΔFOV)/60``, which can never be negative and ignores
    overlap below 600. Section 3.1 caps ΔFOV at 600, so the intended term, used here, is
    ``-10 + min(600, ΔFOV)/60``: from -10 (no overlap) to 0 (600 or more common features).

    :param delta_fov: features in common between subsequent views.
    :param delta_theta_deg: heading change of the step in degrees.
    :param slam_failed: True when tracking was lost by this step (adds -10).
    :return: the scalar reward.
    """
    reward_fov = -10.0 + min(FOV_CAP, delta_fov) / 60.0
    reward_angle = -abs(delta_theta_deg) / 10.0
    reward_slam = -10.0 if slam_failed else 0.0
    return reward_fov + reward_angle + reward_slam


def expert_reward_from_features(features: np.ndarray) -> np.ndarray:
    """Algorithm 2's reward recomputed from φ arrays of shape (..., 5).

    Exact, since φ keeps ΔFOV (capped) and |Δθ| (within Table 1's range) linearly: the expert
    reward is affine in φ, ``-10 + 10 φ_ΔFOV - 3 φ_Δθ - 10 φ_fail``.
    """
    features = np.asarray(features, dtype=np.float64)
    if features.shape[-1] != len(FEATURE_NAMES):
        raise ValueError(f"features must have a last axis of {len(FEATURE_NAMES)}, got shape {features.shape}")
    return (
        -10.0
        + features[..., 3] * FOV_CAP / 60.0
        - features[..., 2] * DELTA_THETA_RANGE_DEG / 10.0
        - 10.0 * features[..., 4]
    )
