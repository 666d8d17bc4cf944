"""Waypoint following with the env's discrete actions, and the robot's own pose estimates.

Every action of ``Discrete(74)`` drives an arc of ``step_length`` forward or backward while the
heading turns by ``turn``. The follower predicts where each action would take the robot from its
believed pose and ranks the actions by how well they bring it onto the global path: distance to
a look-ahead point on the curve plus a heading term that prefers facing along the path, looking
two steps ahead. The same ranking serves the regular planner (take the best) and the SLAM-safe planner
(take the best that passes the Q check).
"""

from __future__ import annotations

import math

import numpy as np

from sb3_slamirl.envs.actions import ActionTable, predict_poses
from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.navigation.path import GlobalPath, inflate
from sb3_slamirl.slam.evaluation import Sim3

DISALLOWED_PENALTY = 1000.0
"""Cost of a look-ahead step outside the allowed actions: more than any path or wall cost."""

COLLISION_PENALTY = 100.0  # metres: ranks any wall-bound action after every free one
_CLEARANCE_PENALTY = 5.0  # metres: ranks an action that grazes a wall after those that keep clear
_BUMP_RADIUS = 0.3  # metres: a bump blocks similar motions started this close to it
_BUMP_COS = math.cos(math.radians(30.0))  # ... whose direction is within 30 degrees of the bumped one
_BUMP_MEMORY = 4  # only the latest bumps count: older ones were made under a different pose error


class WaypointFollower:
    """Ranks the discrete actions by how well they follow a global path.

    :param path: the global path.
    :param actions: direction and turn of each env action.
    :param step_length: the env's step length, metres.
    :param map_spec: floor plan, used to rank actions that would drive into a wall last.
    :param lookahead: distance along the path from the robot's projection to its target point;
        default one step, so the best action lands on the curve.
    :param heading_weight: weight of the heading term, in metres per unit of ``(1 - cos Δyaw) / 2``.
    :param goal_radius: an action that ends this close to the goal wins outright, metres.
    :param clearance: margin around the walls that the robot avoids where it can, metres: its pose
        estimate drifts, so an arc planned to graze a wall may hit it.
    :param bumps: where the robot bumped into a wall it did not expect, as ``(x, y, ux, uy)``
        (position and unit direction of the blocked motion); shared with the planner across replans.
    """

    def __init__(
        self,
        path: GlobalPath,
        actions: ActionTable,
        step_length: float,
        map_spec: MapSpec,
        lookahead: float | None = None,
        heading_weight: float = 0.5,
        goal_radius: float = 0.5,
        clearance: float = 0.2,
        bumps: list[tuple[float, float, float, float]] | None = None,
    ) -> None:
        if not heading_weight >= 0:
            raise ValueError(
                f"heading_weight must be >= 0 (look-ahead pruning needs non-negative costs), got {heading_weight}"
            )
        self.path = path
        self.actions = actions
        self.step_length = step_length
        self.map_spec = map_spec
        self.lookahead = step_length if lookahead is None else lookahead
        self.heading_weight = heading_weight
        self.goal_radius = goal_radius
        self._cautious = inflate(map_spec, clearance) if clearance > 0 else None
        # One lookup per arc sample gives both penalties: the clearance band contains every wall cell,
        # and off the floor is a wall. A border of wall cells takes every clipped index off the floor.
        assert map_spec.occupancy is not None
        wall = COLLISION_PENALTY + (_CLEARANCE_PENALTY if self._cautious is not None else 0.0)
        grazing = map_spec.occupancy if self._cautious is None else self._cautious.occupancy
        self._penalty_grid = np.pad(
            np.where(map_spec.occupancy, wall, np.where(grazing, _CLEARANCE_PENALTY, 0.0)), 1, constant_values=wall
        )
        self.bumps = [] if bumps is None else bumps
        self.progress = 0.0  # arc length reached so far; the projection only searches near it
        # Every arc, sampled every half cell, in the frame of its start pose: a look-ahead then costs
        # one rotation per start pose instead of trigonometry per (pose, action, sample).
        n = max(2, math.ceil(2 * step_length / map_spec.resolution))
        fractions = np.linspace(1.0 / n, 1.0, n)
        local = predict_poses(np.zeros(3), actions, step_length, fractions[:, None])  # (n, actions, 3)
        self._arc_offsets = np.ascontiguousarray(local[..., :2].transpose(1, 0, 2))  # (actions, n, 2)
        self._end_offsets = local[-1]  # (actions, 3)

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

    def target(self, pose: np.ndarray, steps: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """The look-ahead point ``steps`` look-aheads along the path, and the path's unit tangent there.

        :param pose: believed ``(x, y, yaw_rad)``.
        :param steps: how many look-ahead distances beyond the robot's projection onto the path.
        """
        return self.path.point_at(self._project(pose[:2]) + steps * self.lookahead)

    def _ends(self, start: np.ndarray, actions: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Poses after ``actions`` (indices, ``(..., k)``, or all) from each of ``start`` ``(..., 3)``."""
        local = self._end_offsets[actions]
        c, s = np.cos(start[..., 2])[..., None], np.sin(start[..., 2])[..., None]
        x = start[..., 0:1] + c * local[..., 0] - s * local[..., 1]
        y = start[..., 1:2] + s * local[..., 0] + c * local[..., 1]
        yaw = np.remainder(start[..., 2:3] + local[..., 2] + np.pi, 2 * np.pi) - np.pi
        return np.stack(np.broadcast_arrays(x, y, yaw), axis=-1)

    def _cheap_cost(self, ends: np.ndarray, point: np.ndarray, tangent: np.ndarray) -> np.ndarray:
        """Distance of each end pose to ``point`` plus its heading misalignment with ``tangent``."""
        misalignment = (1.0 - (np.cos(ends[..., 2]) * tangent[0] + np.sin(ends[..., 2]) * tangent[1])) / 2.0
        return np.hypot(ends[..., 0] - point[0], ends[..., 1] - point[1]) + self.heading_weight * misalignment

    def _wall_penalty(
        self, start: np.ndarray, ends: np.ndarray, actions: np.ndarray | slice = slice(None)
    ) -> np.ndarray:
        """:data:`COLLISION_PENALTY` for each arc that meets a wall (or repeats a bump), plus the clearance
        penalty for one that grazes it; ``start`` ``(..., 3)``, ``ends`` and ``actions`` ``(..., k)``."""
        offsets = self._arc_offsets[actions]  # (..., k, n, 2)
        c, s = np.cos(start[..., 2])[..., None, None], np.sin(start[..., 2])[..., None, None]
        x = start[..., 0, None, None] + c * offsets[..., 0] - s * offsets[..., 1]
        y = start[..., 1, None, None] + s * offsets[..., 0] + c * offsets[..., 1]
        xmin, _, ymin, _ = self.map_spec.bounds
        rows, cols = self._penalty_grid.shape
        row = np.clip(np.floor((y - ymin) / self.map_spec.resolution).astype(np.int64) + 1, 0, rows - 1)
        col = np.clip(np.floor((x - xmin) / self.map_spec.resolution).astype(np.int64) + 1, 0, cols - 1)
        penalty = self._penalty_grid[row, col].max(axis=-1)
        return penalty + COLLISION_PENALTY * (self._bumped(start, ends) & (penalty < COLLISION_PENALTY))

    def _step_cost(
        self,
        start: np.ndarray,
        point: np.ndarray,
        tangent: np.ndarray,
        actions: np.ndarray | slice = slice(None),
        weight: float = 1.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Poses after each of ``actions`` (default all) from ``start`` and their cost: distance to ``point`` and
        heading misalignment with ``tangent`` (``weight`` times), and a penalty for an arc that meets a wall."""
        ends = self._ends(start, actions)
        return ends, weight * self._cheap_cost(ends, point, tangent) + self._wall_penalty(start, ends, actions)

    def _goal_distance(self, ends: np.ndarray) -> np.ndarray:
        goal = self.path.goal
        return np.hypot(ends[..., 0] - goal[0], ends[..., 1] - goal[1])

    def _to_go(
        self, ends: np.ndarray, cost: np.ndarray, distance: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A step's cost with the goal counted: a step that ends within ``goal_radius``, clear of the walls,
        ends the run and costs its distance to the goal alone; any other costs one step of path more, the
        step still to go. Where no plan reaches the goal every plan pays the same steps, and the ranking is
        the path's; where one does, it costs less by the steps it saves, so a robot beside the goal sets up
        an approach instead of shuttling past it.

        :param ends: poses after the steps.
        :param cost: their :meth:`_step_cost`.
        :param distance: their :meth:`_goal_distance`, where already known.
        :return: the costs, and which steps reach the goal.
        """
        distance = self._goal_distance(ends) if distance is None else distance
        reached = (distance < self.goal_radius) & (cost < COLLISION_PENALTY)
        return np.where(reached, distance, cost + self.step_length), reached

    def _least_step_cost(
        self,
        starts: np.ndarray,
        point: np.ndarray,
        tangent: np.ndarray,
        extra: np.ndarray,
        keep: int = 6,
        remaining_weight: float = 1.0,
    ) -> np.ndarray:
        """``min`` over the actions of :meth:`_step_cost`, goal counted (:meth:`_to_go`), plus ``extra``
        ``(N, n_actions)`` from each of ``starts`` (N, 3), exactly; the step's distance and misalignment to
        ``point`` count ``remaining_weight`` times (:meth:`costs`).

        Wall checks dominate a look-ahead's cost, and penalties are never negative: the ``keep``
        actions of lowest cost without the walls' penalty are checked first, and a start whose best
        checked total does not exceed the ``keep``-th lowest unchecked cost has its minimum already.
        Only the other starts get every action checked.
        """
        ends = self._ends(starts)
        cheap = remaining_weight * self._cheap_cost(ends, point, tangent)
        distance = self._goal_distance(ends)
        # No wall can make a step cheaper: one within the goal radius costs at least its distance.
        bound = np.where(distance < self.goal_radius, distance, cheap + self.step_length) + extra
        if cheap.shape[1] <= keep:
            return (self._to_go(ends, cheap + self._wall_penalty(starts, ends), distance)[0] + extra).min(axis=1)
        order = np.argpartition(bound, keep - 1, axis=1)[:, :keep]
        rows = np.arange(len(starts))[:, None]
        checked = cheap[rows, order] + self._wall_penalty(starts, ends[rows, order], order)
        best = (self._to_go(ends[rows, order], checked, distance[rows, order])[0] + extra[rows, order]).min(axis=1)
        unsure = np.flatnonzero(best > bound[rows, order].max(axis=1))
        if len(unsure):
            # Near walls the cheapest few may all be blocked: check three times as many, exactly the same way.
            best[unsure] = self._least_step_cost(
                starts[unsure], point, tangent, extra[unsure], 3 * keep, remaining_weight
            )
        return best

    def _bumped(self, start: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """Which motions from ``start`` to ``nxt`` repeat a remembered bump."""
        hit = np.zeros(nxt.shape[:-1], dtype=bool)
        motion = nxt[..., :2] - np.asarray(start)[..., None, :2]
        motion /= np.maximum(np.linalg.norm(motion, axis=-1, keepdims=True), 1e-9)
        for bx, by, ux, uy in self.bumps[-_BUMP_MEMORY:]:
            near = np.hypot(start[..., 0] - bx, start[..., 1] - by) < _BUMP_RADIUS
            hit |= near[..., None] & (motion[..., 0] * ux + motion[..., 1] * uy > _BUMP_COS)
        return hit

    def note_bump(self, pose: np.ndarray, previous_pose: np.ndarray, action: int) -> None:
        """Remember that ``action`` from ``previous_pose`` hit a wall, leaving the robot at ``pose``.

        :param pose: believed pose now.
        :param previous_pose: believed pose before the action.
        :param action: the action that bumped.
        """
        end = predict_poses(previous_pose, self.actions, self.step_length)[action]
        u = end[:2] - np.asarray(previous_pose)[:2]
        u /= max(float(np.hypot(*u)), 1e-9)
        self.bumps.append((float(pose[0]), float(pose[1]), float(u[0]), float(u[1])))

    def costs(
        self,
        pose: np.ndarray,
        allowed: np.ndarray | None = None,
        horizon: int = 2,
        price: np.ndarray | None = None,
        remaining_weight: float = 1.0,
    ) -> np.ndarray:
        """Cost of each action from ``pose``: lower is better aligned with the path.

        The cost looks ``horizon`` steps ahead: this step's cost towards the look-ahead point plus,
        for each later step ``k``, the best continuation's cost towards the point ``k`` look-aheads
        along. With at most 27° of turn per metre, that is what lets the robot set up a sharp
        corner, or back up and turn, instead of driving greedily into the wall. An action that
        reaches the goal radius costs its distance to the goal alone.

        :param pose: believed ``(x, y, yaw_rad)``.
        :param allowed: the actions the later steps may take (default: all), e.g. the SLAM-safe
            ones, so that a detour is planned with the motions the robot will use: a boolean mask
            ``(n_actions,)``, or ``(n_actions, n_actions)`` where row ``a`` masks the step after
            action ``a`` (safety that depends on the last motion). A later step outside it costs
            :data:`DISALLOWED_PENALTY`, so a plan that needs one ranks after every plan that does not.
        :param horizon: steps looked ahead, at least 1.
        :param price: a cost added to each later step, shaped as ``allowed`` (e.g. its expected loss of the
            tracker, in metres of path); non-negative. None: none.
        :param remaining_weight: cost per metre of the path still to go after the last step (its distance and
            misalignment to its look-ahead point), at least 1. Where each step is priced by its expected loss,
            a metre beyond the look-ahead carries a price too: with ``price`` in metres at the rate that makes
            the safest step's loss cost one step of path, that metre costs 2, not 1.
        :return: shape ``(n_actions,)``.
        """
        if horizon < 1:
            raise ValueError(f"horizon must be at least 1, got {horizon}")
        if not (np.isfinite(remaining_weight) and remaining_weight >= 1.0):
            raise ValueError(f"remaining_weight must be a finite number >= 1, got {remaining_weight}")
        pose = np.asarray(pose, dtype=float)
        n = len(self.actions)
        mask = np.ones(n, dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
        if mask.shape not in ((n,), (n, n)):
            raise ValueError(f"allowed must have shape ({n},) or ({n}, {n}), got {mask.shape}")
        penalty = np.where(np.broadcast_to(mask, (n, n)), 0.0, DISALLOWED_PENALTY)
        if price is not None:
            price = np.asarray(price, dtype=float)
            if price.shape not in ((n,), (n, n)) or not (np.isfinite(price).all() and (price >= 0).all()):
                raise ValueError(f"price must be finite, non-negative and of shape ({n},) or ({n}, {n}), got "
                                 f"shape {price.shape}")  # fmt: skip
            penalty = penalty + price
        targets = [self.target(pose, float(k)) for k in range(1, horizon + 1)]
        first, cost1 = self._step_cost(pose, *targets[0], weight=remaining_weight if horizon == 1 else 1.0)
        cost, reached = self._to_go(first, cost1)
        if horizon > 1:
            later = self._continuation_cost(first, np.arange(n), targets[1:], penalty, 6, remaining_weight)
            cost = cost + np.where(reached, 0.0, later)
        return cost

    def _continuation_cost(
        self,
        poses: np.ndarray,
        previous: np.ndarray,
        targets: list,
        penalty: np.ndarray,
        keep: int = 6,
        remaining_weight: float = 1.0,
    ) -> np.ndarray:
        """Least cost of ``len(targets)`` further steps from each of ``poses`` (N, 3), reached by the
        actions ``previous`` (N,); ``penalty[a]`` is added to each step after action ``a``, and the last
        step's distance to its point counts ``remaining_weight`` times.

        Exact branch and bound, as every cost is non-negative: each start's ``keep`` cheapest first
        steps are continued first, and another first step only where it alone costs less than the
        best sequence found.
        """
        if len(targets) == 1:
            return self._least_step_cost(poses, *targets[0], penalty[previous], remaining_weight=remaining_weight)
        ends, cost = self._step_cost(poses, *targets[0])
        cost, reached = self._to_go(ends, cost)
        cost = cost + penalty[previous]
        order = np.argsort(cost, axis=1, kind="stable")
        rows = np.arange(len(poses))[:, None]
        first = order[:, :keep]
        later = self._continuation_cost(
            ends[rows, first].reshape(-1, 3), first.reshape(-1), targets[1:], penalty, keep, remaining_weight
        )
        best = (cost[rows, first] + np.where(reached[rows, first], 0.0, later.reshape(first.shape))).min(axis=1)
        rest = order[:, keep:]
        r, c = np.nonzero(cost[rows, rest] < best[:, None])
        if len(r):
            chosen = rest[r, c]
            later = self._continuation_cost(ends[r, chosen], chosen, targets[1:], penalty, keep, remaining_weight)
            np.minimum.at(best, r, cost[r, chosen] + np.where(reached[r, chosen], 0.0, later))
        return best

    def ranked(self, pose: np.ndarray, allowed: np.ndarray | None = None, horizon: int = 2) -> np.ndarray:
        """Action indices from best to worst aligned with the path.

        :param pose: believed ``(x, y, yaw_rad)``.
        :param allowed: see :meth:`costs`.
        :param horizon: see :meth:`costs`.
        """
        return np.argsort(self.costs(pose, allowed, horizon), kind="stable")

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


class TrackerPose:
    """The tracker's camera pose, mapped into the floor plan's frame.

    A monocular tracker's world frame and scale are arbitrary, so its camera positions are
    aligned to the odometry positions of the same steps by a least-squares similarity
    (:class:`sb3_slamirl.slam.evaluation.Sim3`, evo's Umeyama). Until enough well-spread pairs exist,
    while they lie along a line (where the roll about it is undetermined), or while the tracker has
    no pose, odometry is used.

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
        alignment = Sim3.fit(np.array(self._camera), odo)
        if alignment is None:  # odometry along a line: the roll about it is undetermined
            return np.asarray(odometry_pose, dtype=float)
        xy = alignment.apply(T[None, :3, 3])[0]
        forward = alignment.rotation @ T[:3, 2]  # the camera looks along its z axis
        return np.array([xy[0], xy[1], math.atan2(forward[1], forward[0])])
