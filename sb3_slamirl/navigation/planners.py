"""Regular, SLAM-safe and oracle planners: follow the global path, optionally gated by the learned Q.

All follow the same smoothed global path with the same :class:`WaypointFollower`. The
SLAM-safe planner looks up Q(current state, action) for the path-following action; below the
threshold the action is unsafe, so the robot stops (does not execute it) and instead executes the
safe action best aligned with the global path, backward moves included. When that detour takes
it more than ``replan_distance`` from the path, it replans from where it believes it is.

The :class:`OraclePlanner` is the upper bound of Table 3, never a robot's planner: it reads the
true pose and simulates candidate motions on snapshots of the env, tracker included.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sb3_slamirl.envs.actions import ODOM_TURN_SCALE_DEG
from sb3_slamirl.envs.active_slam import OBSERVATION_NAMES, observation_vector
from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.features import FOV_CAP
from sb3_slamirl.navigation.covisibility import CovisibilityPredictor
from sb3_slamirl.navigation.follower import COLLISION_PENALTY, ActionTable, WaypointFollower, predict_poses
from sb3_slamirl.navigation.path import GlobalPath, UnreachableGoalError, plan_path

ARRIVAL_RADIUS = 0.25
"""A robot on its pose estimate aims this close to the goal, metres: half the 0.5 m success radius,
so that up to 0.25 m of odometry drift still ends inside it. Aiming for the success radius itself
left the truth outside it in 2–5 of 20 runs per map for the regular planner, and up to 9 for the
SLAM-safe ones (``believed at goal``, issue 14)."""

MIN_OVERLAP = 35
"""A SLAM-safe planner refuses an action predicted to keep fewer of the tracker's pose inliers in view:
a margin over the 30 the tracker needs, since the prediction does not see the features a motion sweeps
past. 45 (the oracle's ``min_inliers``) while the prediction counted features in ORB's image border;
with the border excluded, 35. Chosen on seeds 100–139, not the evaluation's 0–19 (docs/navigation.md)."""

MAX_TURN_CHANGE_DEG = 15.0
"""A SLAM-safe planner refuses an action whose turn differs from the last step's by more than this, degrees.
The tracker predicts each frame's pose by constant velocity, so a step that turns Δ° more than the last
puts the first frame's prediction Δ/4° off (4 frames a step): beyond 13° that is more than its 16 px
search window at 320 px. In the full profile's logged transitions, with at least 100 inliers before the
step, a change of turn under 15° lost the tracker in at most 0.8 % of the steps of each 5° bin, 15–20°
in 4.7 %, 20–30° in 22 %. 15 was checked on seeds 100–139, not the evaluation's 0–19 (docs/navigation.md)."""

RISK_WEIGHT = 1.0
"""Metres of path a SLAM-safe decision gives up to take the safest safe action instead of the riskiest
(:meth:`SlamSafePlanner.risk`); chosen with :data:`MIN_OVERLAP`."""

_BUMPED = OBSERVATION_NAMES.index("bumped")
_LAST_DIRECTION, _LAST_TURN = OBSERVATION_NAMES.index("odom_direction"), OBSERVATION_NAMES.index("odom_turn")
_DELTA_FOV = OBSERVATION_NAMES.index("delta_fov")
# What an action sets in the next observation, known before it is taken (the last-motion fields).
_MOTION = [OBSERVATION_NAMES.index(name) for name in ("odom_direction", "odom_turn", "odom_distance", "bumped")]
_REVISIT_M = 0.35  # a decision this close to an earlier one, ...
_REVISIT_YAW = math.radians(20.0)  # ... and this close in heading, is made from the same place
_SIMILAR_TURN_DEG = 4.5  # moves in the same direction whose turns differ this little count as the same move
_REPEAT_PENALTY_M = 2.0  # metres of path cost per earlier visit: more than look-ahead costs usually differ


class QModel(Protocol):
    """What the SLAM-safe planner needs of a learned model (e.g. ``TabularQ``)."""

    def q_values(self, observation: np.ndarray) -> np.ndarray:
        """The Q row of a state (or the rows of a batch of states), one value per tabular action."""
        ...


class ActionDiscretizer(Protocol):
    """What the SLAM-safe planner needs of the Table 1 discretiser."""

    def state(self, observation: np.ndarray) -> int:
        """The tabular state (Q row) of an env observation."""
        ...

    def action(self, env_action: int) -> int:
        """The tabular action (Q column) of an env action."""
        ...


@dataclass(frozen=True)
class Decision:
    """One planner decision.

    :param action: the env action to execute.
    :param preferred: the path-following action before any safety check.
    :param safe: whether the preferred action passed the check (always True for the regular planner).
    :param reason: a short human-readable account of the decision.
    :param q_value: Q of the executed action, where a model was consulted.
    :param replanned: whether the global path was replanned before this decision.
    """

    action: int
    preferred: int
    safe: bool
    reason: str
    q_value: float | None = None
    replanned: bool = False


class RegularPlanner:
    """Follows the global path without any safety check.

    :param map_spec: the floor plan.
    :param goal: goal position ``(x, y)``.
    :param actions: direction and turn of each env action.
    :param step_length: the env's step length, metres.
    :param waypoint_spacing: distance between waypoints on the path, metres.
    :param heading_weight: see :class:`WaypointFollower`.
    :param arrival_radius: an action that ends this close to the goal, by the pose estimate, wins
        outright (:data:`ARRIVAL_RADIUS`): the run stops there.
    """

    name = "regular"

    def __init__(
        self,
        map_spec: MapSpec,
        goal: tuple[float, float],
        actions: ActionTable,
        step_length: float,
        waypoint_spacing: float = 0.5,
        heading_weight: float = 0.5,
        arrival_radius: float = ARRIVAL_RADIUS,
    ) -> None:
        self.map_spec = map_spec
        self.arrival_radius = float(arrival_radius)
        self.goal = (float(goal[0]), float(goal[1]))
        self.actions = actions
        self.step_length = step_length
        self.waypoint_spacing = waypoint_spacing
        self.heading_weight = heading_weight
        self.follower: WaypointFollower | None = None
        self.n_replans = 0
        self.bumps: list[tuple[float, float, float, float]] = []
        self._last: tuple[np.ndarray, int] | None = None
        self._moves: list[tuple[float, float, float, int]] = []  # (x, y, yaw, action) of every decision

    @property
    def path(self) -> GlobalPath:
        """The current global path (after :meth:`plan`)."""
        if self.follower is None:
            raise RuntimeError("call plan(start) before using the planner")
        return self.follower.path

    def plan(self, pose: np.ndarray) -> GlobalPath:
        """Plan the global path from ``pose`` to the goal.

        :param pose: believed ``(x, y, yaw_rad)``.
        :raises UnreachableGoalError: when no collision-free path exists.
        """
        path = plan_path(self.map_spec, (float(pose[0]), float(pose[1])), self.goal, self.waypoint_spacing)
        self.follower = WaypointFollower(
            path,
            self.actions,
            self.step_length,
            self.map_spec,
            heading_weight=self.heading_weight,
            goal_radius=self.arrival_radius,
            bumps=self.bumps,
        )
        return path

    def observe(self, observation: np.ndarray, pose: np.ndarray) -> None:
        """Take in the outcome of the last action: a bump the floor plan did not predict is remembered.

        The env's ``bumped`` flag says the last motion met a wall; the pose estimate put the robot
        elsewhere, so that motion is blocked near here whatever the floor plan says.

        :param observation: the env's observation after the last action.
        :param pose: believed ``(x, y, yaw_rad)`` now.
        """
        if self._last is not None and self.follower is not None and observation_vector(observation)[_BUMPED] > 0.5:
            self.follower.note_bump(pose, *self._last)

    def _repeat_penalty(self, pose: np.ndarray) -> np.ndarray:
        """Cost added to moves already made from about here (and to moves like them), once per earlier visit.

        Back at a pose it left before, the robot is in a loop: with the look-ahead's ranking unchanged
        it would shuttle between the same two poses until the run counts as stuck. Penalising the
        moves that closed the loop makes it try the next-best safe plan instead.
        """
        penalty = np.zeros(len(self.actions))
        for x, y, yaw, action in self._moves:
            if (
                math.hypot(pose[0] - x, pose[1] - y) > _REVISIT_M
                or abs(math.remainder(pose[2] - yaw, math.tau)) > _REVISIT_YAW
            ):
                continue
            similar = (self.actions.directions == self.actions.directions[action]) & (
                np.abs(self.actions.turns_deg - self.actions.turns_deg[action]) <= _SIMILAR_TURN_DEG
            )
            penalty[similar] += _REPEAT_PENALTY_M
        return penalty

    def _remember(self, pose: np.ndarray, action: int) -> None:
        self._last = (np.asarray(pose, dtype=float).copy(), action)
        self._moves.append((*self._last[0], action))

    def act(self, observation: np.ndarray, pose: np.ndarray) -> Decision:
        """The action to take now: the best-aligned with the path.

        :param observation: the env's current observation (its ``bumped`` flag is used).
        :param pose: believed ``(x, y, yaw_rad)``.
        """
        self.observe(observation, pose)
        if self.follower is None:
            self.plan(pose)
        assert self.follower is not None
        action = self.follower.best(pose)
        self._last = (np.asarray(pose, dtype=float).copy(), action)
        return Decision(action=action, preferred=action, safe=True, reason="follow path")


class SlamSafePlanner(RegularPlanner):
    """Path following gated by ``Q(s, a) >= threshold`` from a learned model.

    :param map_spec: the floor plan.
    :param goal: goal position ``(x, y)``.
    :param actions: direction and turn of each env action.
    :param step_length: the env's step length, metres.
    :param model: a model with ``q_values(observation)`` (TabularQ of the expert or of IRL).
    :param discretizer: maps env observations to the model's Q rows and env actions to its columns
        (``env.unwrapped.tabular_discretizer``).
    :param threshold: Q below this is unsafe; choose it with :func:`choose_threshold`.
    :param replan_distance: after a detour, replan when the robot believes it is farther than this from the path.
    :param name: planner label, e.g. ``"rl"`` or ``"irl"``.
    :param waypoint_spacing: distance between waypoints on the path, metres.
    :param heading_weight: see :class:`WaypointFollower`.
    :param detour_horizon: steps a detour looks ahead, every one of them a safe action.
    :param covisibility: predicts each action's ΔFOV from the tracker's inliers, the floor plan and
        the pose estimate (:class:`~sb3_slamirl.navigation.covisibility.CovisibilityPredictor`);
        None predicts nothing, and the next state keeps this one's ΔFOV.
    :param min_overlap: an action predicted to keep fewer features than this is unsafe
        (:data:`MIN_OVERLAP`: a margin over the 30 pose inliers the tracker needs).
    :param arrival_radius: see :class:`RegularPlanner`.
    :param risk_weight: metres of path a decision gives up to take the safest safe action instead of
        the riskiest (:meth:`risk`): Q ranks the safe actions too, not only gates them. 0 uses Q as a
        gate alone.
    :param max_turn_change: an action whose turn differs from the last step's by more than this many
        degrees is unsafe, and so is such a pair of steps in the look-ahead (:data:`MAX_TURN_CHANGE_DEG`);
        54 (twice the largest turn) allows any.
    """

    def __init__(
        self,
        map_spec: MapSpec,
        goal: tuple[float, float],
        actions: ActionTable,
        step_length: float,
        model: QModel,
        discretizer: ActionDiscretizer,
        threshold: float,
        replan_distance: float = 1.0,
        name: str = "slam-safe",
        waypoint_spacing: float = 0.5,
        heading_weight: float = 0.5,
        detour_horizon: int = 3,
        covisibility: CovisibilityPredictor | None = None,
        min_overlap: int = MIN_OVERLAP,
        arrival_radius: float = ARRIVAL_RADIUS,
        risk_weight: float = RISK_WEIGHT,
        max_turn_change: float = MAX_TURN_CHANGE_DEG,
    ) -> None:
        super().__init__(map_spec, goal, actions, step_length, waypoint_spacing, heading_weight, arrival_radius)
        if not np.isfinite(threshold):
            raise ValueError(f"threshold must be finite, got {threshold}")
        if not (np.isfinite(risk_weight) and risk_weight >= 0):
            raise ValueError(f"risk_weight must be a non-negative number of metres, got {risk_weight}")
        if not (math.isfinite(max_turn_change) and max_turn_change > 0):
            raise ValueError(f"max_turn_change must be a finite number of degrees > 0, got {max_turn_change}")
        self.risk_weight = float(risk_weight)
        self.max_turn_change = float(max_turn_change)
        # Which action may follow which: their turns differ by at most max_turn_change.
        self._smooth_pairs = np.abs(actions.turns_deg[None, :] - actions.turns_deg[:, None]) <= self.max_turn_change
        self.covisibility = covisibility
        self.min_overlap = int(min_overlap)
        self.model = model
        self.threshold = float(threshold)
        self.replan_distance = replan_distance
        self.detour_horizon = detour_horizon
        self.name = name
        self.discretizer = discretizer
        self._columns = np.array([discretizer.action(a) for a in range(len(actions))], dtype=int)
        # The last-motion fields each action leaves in the observation: direction, turn, a full step, no bump.
        self._motion = np.column_stack(
            [actions.directions, actions.turns_deg / ODOM_TURN_SCALE_DEG, np.ones(len(actions)), np.zeros(len(actions))]
        )
        self._detoured = False

    def action_q(self, observation: np.ndarray) -> np.ndarray:
        """Q(current state, a) for every env action ``a``.

        :param observation: the env's current observation.
        """
        # The tabular state, not the raw observation: a model loaded without an env only knows its table.
        row = self.model.q_values(self.discretizer.state(observation))
        return np.asarray(row, dtype=float).ravel()[self._columns]

    def predicted_overlap(self, pose: np.ndarray, keypoints: np.ndarray | None) -> np.ndarray | None:
        """ΔFOV each action is predicted to keep, from the believed ``pose`` and the tracker's inlier
        ``keypoints`` ``(N, 2)``; None without a predictor or keypoints."""
        if self.covisibility is None or keypoints is None:
            return None
        ends = predict_poses(np.asarray(pose, dtype=float), self.actions, self.step_length)
        return self.covisibility.predict(pose, keypoints, ends)

    def risk(self, q: np.ndarray) -> np.ndarray:
        """How far each action's Q falls short of the best in its state, as a fraction of the best's
        margin over the threshold: 0 for the best action, 1 at the threshold (clipped to [0, 1]).

        :param q: Q of one state over the env actions, ``(n_actions,)`` (:meth:`action_q`).
        """
        q = np.asarray(q, dtype=float)
        best = q.max()
        margin = max(best - self.threshold, 1e-9)  # a state with no safe action has no safe action to rank
        return np.clip((best - q) / margin, 0.0, 1.0)

    def next_safe(self, observation: np.ndarray, overlap: np.ndarray | None = None) -> np.ndarray:
        """Which actions are safe after each action: ``(n_actions, n_actions)``, row ``a`` for the step after ``a``.

        The state after an action is predicted from what the robot knows: the action sets the
        last-motion fields of the observation (direction, turn, a full step, no bump), and its ΔFOV
        is ``overlap`` where predicted; the rest (tracked points, ...) is taken to persist. Without a
        prediction a state of Table 1 (ΔFOV alone) is the same after every action, so every row is
        this step's safe set; a state that holds the last motion
        (:class:`~sb3_slamirl.envs.tabular.RichDiscretizer`) tells which motions may follow which.

        :param observation: the env's current observation.
        :param overlap: each action's predicted ΔFOV (:meth:`predicted_overlap`), or None.
        """
        vector = observation_vector(observation)
        predicted = np.repeat(vector.reshape(1, -1), len(self.actions), axis=0)
        predicted[:, _MOTION] = self._motion
        if overlap is not None:
            predicted[:, _DELTA_FOV] = np.minimum(overlap, FOV_CAP) / FOV_CAP
        vectorised = getattr(self.discretizer, "states", None)
        if vectorised is not None:
            states = np.asarray(vectorised(predicted), dtype=np.int64)
        else:
            states = np.array([self.discretizer.state(row) for row in predicted], dtype=np.int64)
        unique, inverse = np.unique(states, return_inverse=True)
        rows = np.asarray(self.model.q_values(unique), dtype=float).reshape(len(unique), -1)
        return (rows[inverse.reshape(-1)][:, self._columns] >= self.threshold) & self._smooth_pairs

    def smooth(self, observation: np.ndarray) -> np.ndarray:
        """Which actions turn within ``max_turn_change`` of the last step's turn (all, before the first step).

        :param observation: the env's current observation (its last-motion fields).
        """
        vector = observation_vector(observation)
        if vector[_LAST_DIRECTION] == 0:  # no step yet: the tracker's motion model is at rest
            return np.ones(len(self.actions), dtype=bool)
        last_turn = vector[_LAST_TURN] * ODOM_TURN_SCALE_DEG
        return np.abs(self.actions.turns_deg - last_turn) <= self.max_turn_change

    def act(self, observation: np.ndarray, pose: np.ndarray, keypoints: np.ndarray | None = None) -> Decision:
        """The path-following action if it is safe, else the best-aligned safe action.

        An action is safe when its Q clears the threshold, its turn is within ``max_turn_change`` of
        the last step's (:meth:`smooth`) and, with a covisibility predictor and the tracker's inliers,
        it is predicted to keep at least ``min_overlap`` of them in view.

        :param observation: the env's current observation (its Table 1 state indexes Q).
        :param pose: believed ``(x, y, yaw_rad)``.
        :param keypoints: pixel positions ``(N, 2)`` of the tracker's pose inliers on the last frame
            (``env.unwrapped.tracking``); None predicts no overlap.
        """
        self.observe(observation, pose)
        replanned = False
        if self.follower is None:
            self.plan(pose)
        elif self._detoured and self.follower.distance_to_path(pose) > self.replan_distance:
            try:
                self.plan(pose)
                self.n_replans += 1
                replanned = True
            except UnreachableGoalError:
                # A drifted estimate can sit inside a wall or off the floor: keep following the old path.
                pass
        assert self.follower is not None
        self._detoured = False
        ranked = self.follower.ranked(pose)
        q = self.action_q(observation)
        preferred = int(ranked[0])
        overlap = self.predicted_overlap(pose, keypoints)
        smooth = self.smooth(observation)
        allowed_q = q >= self.threshold
        if allowed_q[smooth].any():  # else no motion Q allows keeps the turn: Q alone gates
            allowed_q &= smooth
        is_safe = allowed_q.copy()
        if overlap is not None:
            is_safe &= overlap >= self.min_overlap
        preferred_safe = bool(is_safe[preferred])
        if not is_safe.any() and overlap is not None and allowed_q.any():
            # Every motion the table allows loses most features: keep as many as the best of them can.
            allowed_q = np.flatnonzero(allowed_q)
            action = int(allowed_q[np.argmax(overlap[allowed_q])])
            reason = f"unsafe: no action keeps {self.min_overlap} features; kept the most ({overlap[action]})"
        elif not is_safe.any():
            action = int(ranked[np.argmax(q[ranked])])  # the best aligned of the highest-Q actions
            reason = f"unsafe: no action has Q >= {self.threshold:.3f}; took the highest Q={q[action]:.3f}"
        else:
            # Plan as if every later step must be safe too, from the state its motion leads to: a
            # path-following action whose plan needs a motion the robot will refuse (a sharp turn
            # ahead) leads to that refusal, and to oscillation.
            allowed = self.next_safe(observation, overlap)
            # Among the safe first steps, those Q rates safer cost less. Later steps are only gated: on
            # seeds 100-119 pricing their predicted Q too lengthened the routes and lost more runs.
            gated = self.follower.costs(pose, allowed, self.detour_horizon) + self._repeat_penalty(pose)
            safe = np.flatnonzero(is_safe)
            ranked_costs = gated + self.risk_weight * self.risk(q)
            action, gated_action = (int(safe[np.argmin(c[safe])]) for c in (ranked_costs, gated))
            d, turn = self.actions.directions[action], self.actions.turns_deg[action]
            motion = f"{'forward' if d > 0 else 'backward'} {turn:+.1f} deg"
            if action == preferred:
                reason = "follow path"
            elif preferred_safe and gated_action == preferred:
                reason = f"Q rates {motion} safer: Q={q[action]:.3f} against the path's {q[preferred]:.3f}"
            elif preferred_safe:
                reason = f"the path ahead needs unsafe motions; safe plan {motion}"
            elif q[preferred] < self.threshold:
                reason = f"unsafe: Q={q[preferred]:.3f} < {self.threshold:.3f}; safe detour {motion}"
            elif not smooth[preferred]:
                change = f"its turn changes the last by more than {self.max_turn_change:g} deg"
                reason = f"unsafe: {change}; safe detour {motion}"
            else:  # the table allows it, but it is predicted to lose the tracker's features
                reason = f"unsafe: predicted ΔFOV {overlap[preferred]} < {self.min_overlap}; safe detour {motion}"
        self._detoured = action != preferred
        self._remember(pose, action)
        return Decision(action, preferred, preferred_safe, reason, float(q[action]), replanned)


class SnapshotEnv(Protocol):
    """What the oracle needs of the env: exact snapshots and the gymnasium step (``ActiveSlamEnv``)."""

    def snapshot(self) -> dict[str, Any]:
        """Everything a step changes."""
        ...

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Return to a snapshot."""
        ...

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One motion."""
        ...


@dataclass
class _Outcome:
    """A simulated step: the env's snapshot after it, what ``step`` returned, and the simulated steps from there."""

    after: dict[str, Any] | None
    result: tuple[Any, float, bool, bool, dict[str, Any]]
    children: dict[int, _Outcome] = field(default_factory=dict)


class OraclePlanner(RegularPlanner):
    """The upper bound of Table 3: path following that sees the future.

    It is not a robot's planner: it reads the true pose and, before every decision, simulates
    candidate motions on snapshots of the env (world, tracker, actuation noise and all), then
    undoes them. Candidates come in the order of the regular planner's path cost; a depth-first
    search with backtracking takes the first whose continuation, also in path-cost order, keeps the
    tracker OK with at least ``min_inliers`` pose inliers after each of ``depth`` steps (or reaches
    the goal sooner). Where no such sequence exists within ``max_simulations`` simulated steps it
    takes the candidate that stayed tracked longest. Like the SLAM-safe planner it penalises
    repeating a move from a pose it already left, so it does not shuttle in front of a corner.

    A step is deterministic given the env's snapshot, so the search keeps each simulated step's outcome
    (the snapshot after it and what ``step`` returned) while it can still be met again: :meth:`step` then
    takes the chosen motion by restoring its simulated outcome instead of rendering and tracking it a
    second time, and the next decision starts from the continuations already simulated beyond it.
    Decisions, budgets and ``n_simulations`` are those of simulating every step afresh (``reuse=False``).

    :param map_spec: the floor plan.
    :param goal: goal position ``(x, y)``.
    :param actions: direction and turn of each env action.
    :param step_length: the env's step length, metres.
    :param env: the unwrapped env the run steps (``snapshot``, ``restore``, ``step``); it is left as found.
    :param depth: steps each candidate sequence looks ahead.
    :param breadth: candidates tried at each search node, best path cost first.
    :param min_inliers: pose inliers a simulated step must keep (the tracker is OK from 30).
    :param max_simulations: simulated steps allowed per decision.
    :param distinct_turn_deg: candidates in one direction differ in turn by at least this much, degrees.
    :param goal_radius: a simulated step this close to the goal ends the search, metres.
    :param waypoint_spacing: distance between waypoints on the path, metres.
    :param heading_weight: see :class:`WaypointFollower`.
    :param reuse: keep simulated outcomes for :meth:`step` and the next decision (same results, fewer steps
        rendered and tracked); False simulates every step afresh.
    """

    name = "oracle"

    def __init__(
        self,
        map_spec: MapSpec,
        goal: tuple[float, float],
        actions: ActionTable,
        step_length: float,
        env: SnapshotEnv,
        depth: int = 2,
        breadth: int = 8,
        min_inliers: int = 45,
        max_simulations: int = 48,
        distinct_turn_deg: float = 6.0,
        goal_radius: float = 0.5,
        waypoint_spacing: float = 0.5,
        heading_weight: float = 0.5,
        reuse: bool = True,
    ) -> None:
        # It drives on the truth, so it aims to arrive within the success radius itself: its arrival_radius.
        super().__init__(map_spec, goal, actions, step_length, waypoint_spacing, heading_weight, goal_radius)
        for label, value in (("depth", depth), ("breadth", breadth), ("max_simulations", max_simulations)):
            if int(value) != value or value < 1:
                raise ValueError(f"{label} must be a positive integer, got {value!r}")
        self.env = env
        self.depth = int(depth)
        self.breadth = int(breadth)
        self.min_inliers = int(min_inliers)
        self.max_simulations = int(max_simulations)
        self.distinct_turn_deg = float(distinct_turn_deg)
        self.n_simulations = 0  # simulated steps over the whole run
        self.n_reused = 0  # of them, and of the steps taken, those restored from an outcome kept instead of run
        self.reuse = bool(reuse)
        self._budget = 0
        # Outcomes of the motions simulated from the env's state at the last decision, and that state's key.
        self._tree: dict[int, _Outcome] = {}
        self._tree_key: Any = None

    def _candidates(self, costs: np.ndarray) -> list[int]:
        """Up to ``breadth`` distinct, wall-free actions, lowest path cost first."""
        chosen: list[int] = []
        for action in np.argsort(costs, kind="stable"):
            # A wall-bound motion only stops the robot short: never worth a simulation.
            if costs[action] >= COLLISION_PENALTY or len(chosen) == self.breadth:
                break
            # Near-duplicates of a candidate would fail with it: spread the tries over distinct motions.
            if not any(
                self.actions.directions[c] == self.actions.directions[action]
                and abs(self.actions.turns_deg[c] - self.actions.turns_deg[action]) < self.distinct_turn_deg
                for c in chosen
            ):
                chosen.append(int(action))
        return chosen

    def _best_first(
        self, costs: np.ndarray, depth: int, tree: dict[int, _Outcome], node: dict[str, Any] | None = None
    ) -> tuple[int | None, int]:
        """The first candidate from the env's current state, by ``costs``, whose best continuation keeps the
        tracker OK for ``depth`` steps, else the one that kept it longest, and how many steps that was.

        Every simulated step is undone: the env and the follower's progress are left as found. ``tree``
        holds the outcomes of the steps already simulated from this state (new ones are added to it);
        ``node`` is this state's snapshot when the caller has one.
        """
        assert self.follower is not None
        node, progress = node if node is not None else self.env.snapshot(), self.follower.progress
        chosen, chosen_steps = None, 0
        for action in self._candidates(costs):
            if self._budget <= 0:
                break
            self._budget -= 1
            self.n_simulations += 1
            outcome = self._simulate(action, tree)
            _, _, terminated, _, info = outcome.result
            steps = 0
            if not terminated and info["tracker_state"] == "OK" and info["n_inliers"] >= self.min_inliers:
                reached = math.dist(info["pose_gt"][:2], self.goal) <= self.arrival_radius
                if reached or depth == 1:
                    steps = depth
                else:
                    costs_next = self.follower.costs(info["pose_gt"])
                    steps = 1 + self._best_first(costs_next, depth - 1, outcome.children, outcome.after)[1]
            self.env.restore(node)
            self.follower.progress = progress
            if chosen is None or steps > chosen_steps:
                chosen, chosen_steps = action, steps
            if steps == depth:
                break
        return chosen, chosen_steps

    def _simulate(self, action: int, tree: dict[int, _Outcome]) -> _Outcome:
        """Take ``action`` from the env's state, restoring its outcome from ``tree`` where it was simulated before.

        :return: the outcome, kept in ``tree`` (without reuse: not kept, and without a snapshot).
        """
        if action in tree:
            self.n_reused += 1
            self.env.restore(tree[action].after)
            return tree[action]
        result = self.env.step(action)
        if not self.reuse:
            return _Outcome(None, result)
        # A copy: the env's later steps must not reach into a result kept for later.
        tree[action] = _Outcome(self.env.snapshot(), copy.deepcopy(result))
        return tree[action]

    def _state_key(self) -> Any:
        """What tells the env's states apart between decisions: its pose, counters and random state."""
        env: Any = self.env
        pose = getattr(env, "_pose", None)
        rng = getattr(getattr(env, "np_random", None), "bit_generator", None)
        if pose is None or rng is None:
            return object()  # an env of another kind: never equal, so nothing is reused across decisions
        counters = (getattr(env, "_frame_index", None), getattr(env, "_step_index", None))
        return np.asarray(pose).tobytes(), counters, repr(rng.state)

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Take the action :meth:`act` chose: the env's ``step(action)``, restored from its simulated outcome
        when the last decision simulated it from the env's present state and nothing records the run.

        :param action: the decision's action.
        :return: what ``env.step(action)`` returns.
        """
        tree, key = self._tree, self._tree_key
        self._tree, self._tree_key = {}, None
        outcome = tree.get(action) if self.reuse and key is not None and key == self._state_key() else None
        if outcome is None or outcome.after is None or getattr(self.env, "recorder", None) is not None:
            return self.env.step(action)
        self.n_reused += 1
        self.env.restore(outcome.after)
        # The next decision starts here: keep what was simulated beyond this step.
        self._tree, self._tree_key = outcome.children, self._state_key()
        return outcome.result

    def act(self, observation: np.ndarray, pose: np.ndarray) -> Decision:
        """The first path-aligned action whose simulated future keeps the tracker OK.

        :param observation: the env's current observation (its ``bumped`` flag is used).
        :param pose: the **true** ``(x, y, yaw_rad)``: the oracle is refereed on ground truth.
        """
        self.observe(observation, pose)
        if self.follower is None:
            self.plan(pose)
        assert self.follower is not None
        pose = np.asarray(pose, dtype=float)
        costs = self.follower.costs(pose)
        preferred = int(np.argmin(costs))  # the regular planner's choice (follower.best)
        recorder = getattr(self.env, "recorder", None)
        self.env.recorder = None  # simulated steps are not part of the run's recording
        self._budget = self.max_simulations
        key = self._state_key()
        tree = self._tree if self.reuse and key == self._tree_key else {}
        try:
            chosen, chosen_steps = self._best_first(costs + self._repeat_penalty(pose), self.depth, tree)
        finally:
            self.env.recorder = recorder
        self._tree, self._tree_key = tree, key
        action = preferred if chosen is None else chosen
        if chosen_steps == self.depth:
            reason = "follow path" if action == preferred else "the path-following motion loses the tracker ahead"
        else:
            reason = f"no simulated sequence keeps the tracker OK for {self.depth} steps; best kept it {chosen_steps}"
        d, turn = self.actions.directions[action], self.actions.turns_deg[action]
        if action != preferred:
            reason += f"; took {'forward' if d > 0 else 'backward'} {turn:+.1f} deg"
        self._remember(pose, action)
        return Decision(action, preferred, action == preferred, reason)
