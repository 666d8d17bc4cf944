"""Waypoint following with the env's discrete actions, and the robot's own pose estimates.

Every action of ``Discrete(74)`` turns the heading by ``turn`` and then moves one step of
``step_length`` forward or backward. The follower predicts where each action would take the
robot from its believed pose and ranks the actions by how well they bring it onto the global
path: distance to a look-ahead point on the curve plus a heading term that prefers facing along
the path. The same ranking serves the regular planner (take the best) and the SLAM-safe planner
(take the best that passes the Q check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from evo.core.geometry import umeyama_alignment

from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.navigation.path import GlobalPath, points_free

_COLLISION_PENALTY = 100.0  # metres: ranks any wall-bound action after every free one


@dataclass(frozen=True)
class ActionTable:
    """Direction and signed turn of each discrete env action.

    :param directions: ``+1`` forward or ``-1`` backward per action index.
    :param turns_deg: signed heading change in degrees per action index.
    """

    directions: np.ndarray
    turns_deg: np.ndarray

    @classmethod
    def from_env(cls, env: object) -> ActionTable:
        """Decode every action of the env's ``Discrete`` action space with its ``decode_action``.

        :param env: an ``ActiveSlamEnv`` or a wrapper around one.
        """
        unwrapped = getattr(env, "unwrapped", env)
        decoded = [unwrapped.decode_action(a) for a in range(unwrapped.action_space.n)]
        return cls(np.array([d for d, _ in decoded], dtype=float), np.array([t for _, t in decoded], dtype=float))

    def __len__(self) -> int:
        return len(self.directions)


def predict_poses(pose: np.ndarray, actions: ActionTable, step_length: float) -> np.ndarray:
    """Pose ``(x, y, yaw)`` after each action from ``pose``: turn first, then move one step.

    :param pose: ``(x, y, yaw_rad)``.
    :param actions: the action table.
    :param step_length: length of one step, metres.
    :return: shape ``(n_actions, 3)``.
    """
    yaw = pose[2] + np.radians(actions.turns_deg)
    dx = actions.directions * step_length * np.cos(yaw)
    dy = actions.directions * step_length * np.sin(yaw)
    return np.column_stack([pose[0] + dx, pose[1] + dy, yaw])


class WaypointFollower:
    """Ranks the discrete actions by how well they follow a global path.

    :param path: the global path.
    :param actions: direction and turn of each env action.
    :param step_length: the env's step length, metres.
    :param map_spec: floor plan, used to rank actions that would drive into a wall last.
    :param lookahead: distance along the path from the robot's projection to its target point;
        default one step, so the best action lands on the curve.
    :param heading_weight: weight of the heading term, in metres per unit of ``(1 - cos Δyaw) / 2``.
    """

    def __init__(
        self,
        path: GlobalPath,
        actions: ActionTable,
        step_length: float,
        map_spec: MapSpec,
        lookahead: float | None = None,
        heading_weight: float = 0.5,
    ) -> None:
        self.path = path
        self.actions = actions
        self.step_length = step_length
        self.map_spec = map_spec
        self.lookahead = step_length if lookahead is None else lookahead
        self.heading_weight = heading_weight
        self.progress = 0.0  # arc length reached so far; the projection only searches near it

    def _project(self, xy: np.ndarray) -> float:
        # A window around the progress so far keeps a path that passes near itself from skipping ahead.
        window = (self.path.arc_length >= self.progress - self.step_length) & (
            self.path.arc_length <= self.progress + 3.0 * self.step_length
        )
        d = np.hypot(self.path.points[:, 0] - xy[0], self.path.points[:, 1] - xy[1])
        d[~window] = np.inf
        s = float(self.path.arc_length[int(np.argmin(d))])
        self.progress = max(self.progress, s)
        return s

    def target(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The look-ahead point and the path's unit tangent there.

        :param pose: believed ``(x, y, yaw_rad)``.
        """
        return self.path.point_at(self._project(pose[:2]) + self.lookahead)

    def costs(self, pose: np.ndarray) -> np.ndarray:
        """Cost of each action from ``pose``: lower is better aligned with the path.

        :param pose: believed ``(x, y, yaw_rad)``.
        :return: shape ``(n_actions,)``.
        """
        point, tangent = self.target(pose)
        nxt = predict_poses(pose, self.actions, self.step_length)
        cost = np.hypot(nxt[:, 0] - point[0], nxt[:, 1] - point[1])
        misalignment = (1.0 - (np.cos(nxt[:, 2]) * tangent[0] + np.sin(nxt[:, 2]) * tangent[1])) / 2.0
        cost += self.heading_weight * misalignment
        # Sample each motion at a few points: one step is several grid cells long.
        blocked = np.zeros(len(nxt), dtype=bool)
        for w in (0.25, 0.5, 0.75, 1.0):
            mid = pose[:2] + w * (nxt[:, :2] - pose[:2])
            blocked |= ~points_free(self.map_spec, mid)
        return cost + _COLLISION_PENALTY * blocked

    def ranked(self, pose: np.ndarray) -> np.ndarray:
        """Action indices from best to worst aligned with the path.

        :param pose: believed ``(x, y, yaw_rad)``.
        """
        return np.argsort(self.costs(pose), kind="stable")

    def best(self, pose: np.ndarray) -> int:
        """The best-aligned action.

        :param pose: believed ``(x, y, yaw_rad)``.
        """
        return int(self.ranked(pose)[0])

    def distance_to_path(self, pose: np.ndarray) -> float:
        """Distance from the believed position to the nearest point of the path.

        :param pose: believed ``(x, y, yaw_rad)``.
        """
        return self.path.project(pose[:2])[1]


class Odometry:
    """Dead reckoning of the commanded actions from the known start pose.

    The env perturbs the executed motion with its actuation noise and stops it short at walls, so
    this estimate drifts from the true pose just as wheel odometry does.

    :param start: start pose ``(x, y, yaw_rad)`` from the floor plan.
    :param actions: the action table.
    :param step_length: the env's step length, metres.
    """

    def __init__(self, start: np.ndarray, actions: ActionTable, step_length: float) -> None:
        self.pose = np.asarray(start, dtype=float).copy()
        self.actions = actions
        self.step_length = step_length

    def update(self, action: int) -> np.ndarray:
        """Integrate one commanded action and return the new pose estimate.

        :param action: the env action just executed.
        """
        one = ActionTable(self.actions.directions[[action]], self.actions.turns_deg[[action]])
        self.pose = predict_poses(self.pose, one, self.step_length)[0]
        self.pose[2] = math.remainder(self.pose[2], 2 * math.pi)
        return self.pose


class TrackerPose:
    """The tracker's camera pose, mapped into the floor plan's frame.

    A monocular tracker's world frame and scale are arbitrary, so its camera positions are
    aligned to the odometry positions of the same steps by a least-squares similarity (Umeyama).
    Until enough well-spread pairs exist, or while the tracker has no pose, odometry is used.

    :param min_pairs: pairs needed before the alignment is used.
    :param min_spread: spread (metres, RMS about the mean) the odometry positions must have.
    """

    def __init__(self, min_pairs: int = 4, min_spread: float = 0.5) -> None:
        self.min_pairs = min_pairs
        self.min_spread = min_spread
        self._camera: list[np.ndarray] = []
        self._odometry: list[np.ndarray] = []

    def update(self, T_wc_est: np.ndarray, odometry_pose: np.ndarray) -> np.ndarray:
        """Add one step's tracker pose and odometry pose; return the best pose estimate.

        :param T_wc_est: the tracker's 4×4 camera-to-world pose (NaN when unknown).
        :param odometry_pose: the odometry ``(x, y, yaw_rad)`` of the same step.
        """
        T = np.asarray(T_wc_est, dtype=float)
        if not np.isfinite(T).all():
            return np.asarray(odometry_pose, dtype=float)
        self._camera.append(T[:3, 3].copy())
        self._odometry.append(np.array([odometry_pose[0], odometry_pose[1], 0.0]))
        odo = np.array(self._odometry)
        if len(odo) < self.min_pairs or np.sqrt(((odo - odo.mean(0)) ** 2).sum(1).mean()) < self.min_spread:
            return np.asarray(odometry_pose, dtype=float)
        r, t, c = umeyama_alignment(np.array(self._camera).T, odo.T, with_scale=True)
        xy = c * r @ T[:3, 3] + t
        forward = r @ T[:3, 2]  # the camera looks along its z axis
        return np.array([xy[0], xy[1], math.atan2(forward[1], forward[0])])
