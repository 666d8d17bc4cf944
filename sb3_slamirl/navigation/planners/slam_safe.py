"""The SLAM-safe planner: path following gated by a learnt model's Q, and the rules beside it.

It looks up Q(current state, action) for the path-following action; below the threshold the action is
unsafe, so the robot stops (does not execute it) and instead executes the safe action best aligned
with the global path, backward moves included. When that detour takes it more than ``replan_distance``
from the path, it replans from where it believes it is.

Beyond the paper's Q gate a decision has parts that each can be switched off exactly (off: it takes no
part in the decision), and every run records which were on: Q itself (``use_q``), the change-of-turn
rule (``max_turn_change``), the predicted-overlap gate (``min_overlap``), Q's ranking of the safe actions
(``risk_weight``), the safe look-ahead (``look_ahead``), the loop memory (``loop_memory``) and, for a model
that has one, the failure model's price on each action's loss probability (``failure_model``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from sb3_slamirl.envs.actions import ODOM_TURN_SCALE_DEG, ActionTable
from sb3_slamirl.envs.active_slam import OBSERVATION_NAMES, observation_vector
from sb3_slamirl.envs.covisibility import CovisibilityPredictor
from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.envs.tabular import with_overlap
from sb3_slamirl.features import FOV_CAP
from sb3_slamirl.navigation.path import UnreachableGoalError
from sb3_slamirl.navigation.planners.regular import ARRIVAL_RADIUS, Decision, RegularPlanner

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

PRICED_REMAINING_WEIGHT = 2.0
"""Cost per metre of the path still to go beyond the look-ahead where a failure model prices each step: the
metre itself, and the price of the loss expected on it. A step's price is its loss probability over
``step_risk``, the safest step's, in steps of path, so a metre driven at the safest step's risk costs one
metre more; priced at 1 instead, backing away from a risky stretch looked cheaper than passing it, though the
route still to go crosses it. Not a tuned constant: 1 + step_risk / step_risk."""

_LAST_DIRECTION, _LAST_TURN = OBSERVATION_NAMES.index("odom_direction"), OBSERVATION_NAMES.index("odom_turn")
_DELTA_FOV, _TRACKED = OBSERVATION_NAMES.index("delta_fov"), OBSERVATION_NAMES.index("tracked_points")
# What an action sets in the next observation, known before it is taken (the last-motion fields).
_MOTION = [OBSERVATION_NAMES.index(name) for name in ("odom_direction", "odom_turn", "odom_distance", "bumped")]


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


class SlamSafePlanner(RegularPlanner):
    """Path following gated by ``Q(s, a) >= threshold`` from a learned model, and by rules beside it.

    An action is safe when Q clears the threshold (``use_q``), its turn is within ``max_turn_change`` of the
    last step's, and it is predicted to keep at least ``min_overlap`` of the tracker's inliers in view. Every
    part can be switched off exactly: ``use_q=False`` (no model needed), ``max_turn_change=None``,
    ``min_overlap=None``, ``risk_weight=0``, ``look_ahead=False``, ``loop_memory=False``. With all of them off
    but Q it is the paper's planner: the Q gate, and a detour to the safe action best aligned with the path.

    :param map_spec: the floor plan.
    :param goal: goal position ``(x, y)``.
    :param actions: direction and turn of each env action.
    :param step_length: the env's step length, metres.
    :param model: a model with ``q_values(observation)`` (TabularQ of the expert or of IRL); None with
        ``use_q=False``.
    :param discretizer: maps env observations to the model's Q rows and env actions to its columns
        (``model.discretizer``); None with ``use_q=False``.
    :param threshold: Q below this is unsafe; choose it with :func:`~sb3_slamirl.threshold.choose_threshold`.
        None with ``use_q=False``.
    :param replan_distance: after a detour, replan when the robot believes it is farther than this from the path.
    :param name: planner label, e.g. ``"rl"`` or ``"irl"``.
    :param waypoint_spacing: distance between waypoints on the path, metres.
    :param heading_weight: see :class:`~sb3_slamirl.navigation.follower.WaypointFollower`.
    :param detour_horizon: steps the safe look-ahead plans, every one of them a safe action.
    :param covisibility: predicts each action's ΔFOV from the tracker's inliers, the floor plan and
        the pose estimate (:class:`~sb3_slamirl.envs.covisibility.CovisibilityPredictor`);
        None predicts nothing, and the next state keeps this one's ΔFOV.
    :param min_overlap: an action predicted to keep fewer features than this is unsafe
        (:data:`MIN_OVERLAP`: a margin over the 30 pose inliers the tracker needs); None: no overlap gate.
    :param arrival_radius: see :class:`RegularPlanner`.
    :param risk_weight: metres of path a decision gives up to take the safest safe action instead of
        the riskiest (:meth:`risk`): Q ranks the safe actions too, not only gates them. 0: no ranking.
    :param max_turn_change: an action whose turn differs from the last step's by more than this many
        degrees is unsafe, and so is such a pair of steps in the look-ahead (:data:`MAX_TURN_CHANGE_DEG`);
        None: no turn rule.
    :param use_q: Q gates the actions, ranks them and gates the look-ahead's later steps; False leaves Q
        out of every decision.
    :param look_ahead: plan ``detour_horizon`` steps in which every later step is safe in the state the step
        before leads to (:meth:`next_safe`); False ranks the safe first steps by the regular planner's path
        cost, as the paper's detour does.
    :param loop_memory: back at a pose it decided at before, add a cost to the move it made there
        (:meth:`RegularPlanner._repeat_penalty`); False: no memory.
    :param failure_model: where the model has a failure model (``model.failure``), add to each step's cost,
        the look-ahead's later steps included, its predicted loss probability (:meth:`loss_probability`,
        :meth:`next_loss`) over the failure model's ``step_risk``, in steps; False: it takes no part.
    """

    def __init__(
        self,
        map_spec: MapSpec,
        goal: tuple[float, float],
        actions: ActionTable,
        step_length: float,
        model: QModel | None,
        discretizer: ActionDiscretizer | None,
        threshold: float | None,
        replan_distance: float = 1.0,
        name: str = "slam-safe",
        waypoint_spacing: float = 0.5,
        heading_weight: float = 0.5,
        detour_horizon: int = 3,
        covisibility: CovisibilityPredictor | None = None,
        min_overlap: int | None = MIN_OVERLAP,
        arrival_radius: float = ARRIVAL_RADIUS,
        risk_weight: float = RISK_WEIGHT,
        max_turn_change: float | None = MAX_TURN_CHANGE_DEG,
        use_q: bool = True,
        look_ahead: bool = True,
        loop_memory: bool = True,
        failure_model: bool = True,
    ) -> None:
        super().__init__(map_spec, goal, actions, step_length, waypoint_spacing, heading_weight, arrival_radius)
        if use_q and (model is None or discretizer is None or threshold is None):
            raise ValueError("a planner that uses Q needs a model, its discretizer and a threshold")
        if use_q and not np.isfinite(threshold):
            raise ValueError(f"threshold must be finite, got {threshold}")
        if not (np.isfinite(risk_weight) and risk_weight >= 0):
            raise ValueError(f"risk_weight must be a non-negative number of metres, got {risk_weight}")
        if max_turn_change is not None and not (np.isfinite(max_turn_change) and max_turn_change > 0):
            raise ValueError(f"max_turn_change must be a finite number of degrees > 0 or None, got {max_turn_change}")
        if min_overlap is not None and (int(min_overlap) != min_overlap or min_overlap < 0):
            raise ValueError(f"min_overlap must be a non-negative integer or None, got {min_overlap!r}")
        if int(detour_horizon) != detour_horizon or detour_horizon < 1:
            raise ValueError(f"detour_horizon must be a positive integer, got {detour_horizon!r}")
        self.use_q, self.look_ahead, self.loop_memory = bool(use_q), bool(look_ahead), bool(loop_memory)
        self.risk_weight = float(risk_weight)
        self.max_turn_change = None if max_turn_change is None else float(max_turn_change)
        self.min_overlap = None if min_overlap is None else int(min_overlap)
        # Which action may follow which: their turns differ by at most max_turn_change.
        turn_change = np.abs(actions.turns_deg[None, :] - actions.turns_deg[:, None])
        self._smooth_pairs = turn_change <= (np.inf if max_turn_change is None else max_turn_change)
        self.covisibility = covisibility
        self.model = model if use_q else None
        self.discretizer = discretizer if use_q else None
        self.threshold = float(threshold) if use_q else None
        self.replan_distance = replan_distance
        self.detour_horizon = int(detour_horizon)
        self.name = name
        # A Q over state-action cells (CellQ) reads each action's predicted ΔFOV; a table reads its state row.
        self._cells = self.use_q and hasattr(discretizer, "action_cells")
        # Its failure model, if it has one, prices each action's predicted loss probability.
        self.failure = getattr(model, "failure", None) if self._cells and failure_model else None
        if self._cells and covisibility is None:
            raise ValueError("a Q over state-action cells needs a covisibility predictor: it reads predicted overlaps")
        self._columns = (
            np.array([discretizer.action(a) for a in range(len(actions))], dtype=int)
            if self.use_q and not self._cells
            else None
        )
        # The last-motion fields each action leaves in the observation: direction, turn, a full step, no bump.
        self._motion = np.column_stack(
            [actions.directions, actions.turns_deg / ODOM_TURN_SCALE_DEG, np.ones(len(actions)), np.zeros(len(actions))]
        )
        self._detoured = False

    def settings(self) -> dict[str, object]:
        """What a run records of this planner's decision: which parts are on, and their constants."""
        return {
            "use_q": self.use_q,
            "min_overlap": self.min_overlap,
            "risk_weight": self.risk_weight,
            "max_turn_change": self.max_turn_change,
            "look_ahead": self.look_ahead,
            "loop_memory": self.loop_memory,
            "failure_model": self.failure is not None,
        }

    def action_q(self, observation: np.ndarray, overlap: np.ndarray | None = None) -> np.ndarray:
        """Q(current state, a) for every env action ``a``.

        :param observation: the env's current observation.
        :param overlap: each action's predicted ΔFOV (:meth:`predicted_overlap`), which a Q over state-action
            cells reads (None: none is kept, as where the tracker has no inliers).
        :raises RuntimeError: on a planner that does not use Q.
        """
        if not self.use_q:
            raise RuntimeError(f"the {self.name} planner does not use Q")
        if self._cells:
            kept = np.zeros(len(self.actions)) if overlap is None else overlap
            return np.asarray(self.model.q_values(with_overlap(observation_vector(observation), kept)), dtype=float)
        # The tabular state, not the raw observation: a model loaded without an env only knows its table.
        row = self.model.q_values(self.discretizer.state(observation))
        return np.asarray(row, dtype=float).ravel()[self._columns]

    def loss_probability(self, observation: np.ndarray, overlap: np.ndarray | None) -> np.ndarray:
        """The failure model's probability that each action loses the tracker (its inputs as :meth:`action_q`'s).

        :raises RuntimeError: on a planner whose model has no failure model.
        """
        if self.failure is None:
            raise RuntimeError(f"the {self.name} planner's model has no failure model")
        kept = np.zeros(len(self.actions)) if overlap is None else overlap
        return np.asarray(self.model.failure_probabilities(with_overlap(observation_vector(observation), kept)))

    def predicted_overlap(self, pose: np.ndarray, keypoints: np.ndarray | None) -> np.ndarray | None:
        """ΔFOV each action is predicted to keep, from the believed ``pose`` and the tracker's inlier
        ``keypoints`` ``(N, 2)``; None without a predictor or keypoints."""
        if self.covisibility is None or keypoints is None:
            return None
        ends = self.covisibility.ends(np.asarray(pose, dtype=float), self.actions, self.step_length)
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

    def next_safe(
        self, observation: np.ndarray, overlap: np.ndarray | None = None, overlap_after: np.ndarray | None = None
    ) -> np.ndarray:
        """Which actions are safe after each action: ``(n_actions, n_actions)``, row ``a`` for the step after ``a``.

        A pair of steps is safe when their turns differ by at most ``max_turn_change`` and, with Q, the
        second step's Q clears the threshold in the state the first leads to. That state is predicted from
        what the robot knows: the action sets the last-motion fields of the observation (direction, turn,
        a full step, no bump), and its ΔFOV is ``overlap`` where predicted; the rest (tracked points, ...)
        is taken to persist. Without a prediction a state of Table 1 (ΔFOV alone) is the same after every
        action, so every row is this step's safe set; a state that holds the last motion
        (:class:`~sb3_slamirl.envs.tabular.RichDiscretizer`) tells which motions may follow which.

        A Q over state-action cells also reads the ΔFOV each second step is predicted to keep, ``overlap_after``
        (:meth:`~sb3_slamirl.envs.covisibility.CovisibilityPredictor.predict_after`; None: none).

        :param observation: the env's current observation.
        :param overlap: each action's predicted ΔFOV (:meth:`predicted_overlap`), or None.
        :param overlap_after: ``(n_actions, n_actions)``, row ``a`` the second steps' predicted ΔFOV after ``a``.
        """
        if not self.use_q:
            return self._smooth_pairs.copy()
        predicted = self._predicted_states(observation, overlap)
        if self._cells:
            rows = np.asarray(self.model.q_values(self._after_inputs(predicted, overlap_after)), dtype=float)
            return (rows >= self.threshold) & self._smooth_pairs
        vectorised = getattr(self.discretizer, "states", None)
        if vectorised is not None:
            states = np.asarray(vectorised(predicted), dtype=np.int64)
        else:
            states = np.array([self.discretizer.state(row) for row in predicted], dtype=np.int64)
        unique, inverse = np.unique(states, return_inverse=True)
        rows = np.asarray(self.model.q_values(unique), dtype=float).reshape(len(unique), -1)
        return (rows[inverse.reshape(-1)][:, self._columns] >= self.threshold) & self._smooth_pairs

    def next_loss(
        self, observation: np.ndarray, overlap: np.ndarray | None, overlap_after: np.ndarray | None
    ) -> np.ndarray:
        """The failure model's probability that each second step loses the tracker, ``(n_actions, n_actions)``,
        row ``a`` after ``a``, in the states :meth:`next_safe` predicts (its inputs as there). Where the failure
        model knows the next frame's tracked points after a step (``next_tracked``), the probability is the mean
        over its equally likely draws given the count the first step keeps, not at today's tracked points.

        :raises RuntimeError: on a planner whose model has no failure model.
        """
        if self.failure is None:
            raise RuntimeError(f"the {self.name} planner's model has no failure model")
        inputs = self._after_inputs(self._predicted_states(observation, overlap), overlap_after)
        if self.failure.next_tracked is None:
            return np.asarray(self.model.failure_probabilities(inputs), dtype=float)
        tracked = np.round(observation_vector(observation)[_TRACKED] * FOV_CAP)
        kept = np.minimum(np.zeros(len(self.actions)) if overlap is None else overlap, tracked)
        draws = self.failure.next_tracked.draws(kept).T  # (K, n_actions): draw k of the frame after action a
        each = np.repeat(inputs[None], len(draws), axis=0)
        each[..., _TRACKED] = draws / FOV_CAP
        loss = np.asarray(self.model.failure_probabilities(each.reshape(-1, inputs.shape[1])), dtype=float)
        return loss.reshape(len(draws), *inputs.shape[:1], -1).mean(axis=0)

    def _predicted_states(self, observation: np.ndarray, overlap: np.ndarray | None) -> np.ndarray:
        """The observation each action leads to, as :meth:`next_safe` predicts it: ``(n_actions, n_fields)``."""
        predicted = np.repeat(observation_vector(observation).reshape(1, -1), len(self.actions), axis=0)
        predicted[:, _MOTION] = self._motion
        if overlap is not None:
            predicted[:, _DELTA_FOV] = np.minimum(overlap, FOV_CAP) / FOV_CAP
        return predicted

    def _after_inputs(self, predicted: np.ndarray, overlap_after: np.ndarray | None) -> np.ndarray:
        """A cell model's inputs for every pair of steps: the predicted states with the second steps' ΔFOV."""
        after = np.zeros((len(self.actions),) * 2) if overlap_after is None else overlap_after
        return with_overlap(predicted, after)

    def smooth(self, observation: np.ndarray) -> np.ndarray:
        """Which actions turn within ``max_turn_change`` of the last step's turn (all, before the first step,
        and without a turn rule).

        :param observation: the env's current observation (its last-motion fields).
        """
        vector = observation_vector(observation)
        if self.max_turn_change is None or vector[_LAST_DIRECTION] == 0:  # at rest: the motion model predicts none
            return np.ones(len(self.actions), dtype=bool)
        last_turn = vector[_LAST_TURN] * ODOM_TURN_SCALE_DEG
        return np.abs(self.actions.turns_deg - last_turn) <= self.max_turn_change

    def _replan_after_detour(self, pose: np.ndarray) -> bool:
        """Replan from ``pose`` if the last decision detoured and left the robot beyond ``replan_distance``."""
        if not (self._detoured and self.follower.distance_to_path(pose) > self.replan_distance):
            return False
        try:
            self.plan(pose)
        except UnreachableGoalError:
            # A drifted estimate can sit inside a wall or off the floor: keep following the old path.
            return False
        self.n_replans += 1
        return True

    def act(self, observation: np.ndarray, pose: np.ndarray, keypoints: np.ndarray | None = None) -> Decision:
        """The path-following action if it is safe, else the best-aligned safe action.

        :param observation: the env's current observation (its state indexes Q).
        :param pose: believed ``(x, y, yaw_rad)``.
        :param keypoints: pixel positions ``(N, 2)`` of the tracker's pose inliers on the last frame
            (``env.unwrapped.tracking``); None predicts no overlap.
        """
        self.observe(observation, pose)
        replanned = False
        if self.follower is None:
            self.plan(pose)
        else:
            replanned = self._replan_after_detour(pose)
        assert self.follower is not None
        self._detoured = False
        ranked = self.follower.ranked(pose)
        preferred = int(ranked[0])
        wants_overlap = self.min_overlap is not None or (self.use_q and (self.look_ahead or self._cells))
        overlap = self.predicted_overlap(pose, keypoints) if wants_overlap else None
        q = self.action_q(observation, overlap) if self.use_q else None
        loss = self.loss_probability(observation, overlap) if self.failure is not None else None
        smooth = self.smooth(observation)
        allowed_q = q >= self.threshold if q is not None else np.ones(len(self.actions), dtype=bool)
        if allowed_q[smooth].any():  # else no motion Q allows keeps the turn: Q alone gates
            allowed_q &= smooth
        is_safe = allowed_q.copy()
        gated_by_overlap = overlap is not None and self.min_overlap is not None
        if gated_by_overlap:
            is_safe &= overlap >= self.min_overlap
        preferred_safe = bool(is_safe[preferred])
        if not is_safe.any() and gated_by_overlap and allowed_q.any():
            # Every motion the table allows loses most features: keep as many as the best of them can.
            allowed_q = np.flatnonzero(allowed_q)
            action = int(allowed_q[np.argmax(overlap[allowed_q])])
            reason = f"unsafe: no action keeps {self.min_overlap} features; kept the most ({overlap[action]})"
        elif not is_safe.any():  # only Q can leave no action allowed
            action = int(ranked[np.argmax(q[ranked])])  # the best aligned of the highest-Q actions
            reason = f"unsafe: no action has Q >= {self.threshold:.3f}; took the highest Q={q[action]:.3f}"
        else:
            action, reason = self._safe_choice(
                observation, pose, keypoints, q, overlap, smooth, is_safe, preferred, loss
            )
        self._detoured = action != preferred
        self._remember(pose, action)
        return Decision(action, preferred, preferred_safe, reason, None if q is None else float(q[action]), replanned)

    def _safe_choice(
        self,
        observation: np.ndarray,
        pose: np.ndarray,
        keypoints: np.ndarray | None,
        q: np.ndarray | None,
        overlap: np.ndarray | None,
        smooth: np.ndarray,
        is_safe: np.ndarray,
        preferred: int,
        loss: np.ndarray | None = None,
    ) -> tuple[int, str]:
        """The safe action of least path cost, and why it was chosen.

        With a failure model, an action's cost adds its predicted loss probability over the failure model's
        ``step_risk``, in steps, and so does each later step of the look-ahead (:meth:`next_loss`): a metre
        more of path is a step more, which costs the loss probability of the safest action, so the cheapest
        plan is the one expected to lose the tracker least. The path still to go beyond the look-ahead is
        priced the same way (:data:`PRICED_REMAINING_WEIGHT`)."""
        later = None  # the look-ahead's later steps' expected losses, at the first step's price
        if self.look_ahead:
            # Plan as if every later step must be safe too, from the state its motion leads to: a
            # path-following action whose plan needs a motion the robot will refuse (a sharp turn
            # ahead) leads to that refusal, and to oscillation.
            after = None
            if self._cells and keypoints is not None:
                # Only the safe first steps are chosen from: only their second steps need predicting.
                first = np.flatnonzero(is_safe)
                after = self.covisibility.predict_after(pose, keypoints, self.actions, self.step_length, first)
            allowed = self.next_safe(observation, overlap, after)
            remaining = 1.0
            if loss is not None:
                later = self.step_length * self.next_loss(observation, overlap, after) / self.failure.step_risk
                remaining = PRICED_REMAINING_WEIGHT
            priced = self.follower.costs(pose, allowed, self.detour_horizon, later, remaining)
        else:
            priced = self.follower.costs(pose)  # the regular planner's ranking: the paper's best-aligned detour
        repeat = self._repeat_penalty(pose) if self.loop_memory else 0.0
        priced = priced + repeat
        safe = np.flatnonzero(is_safe)
        # Among the safe first steps, those Q rates safer cost less. Later steps are only gated by Q: on
        # seeds 100-119 pricing their predicted Q too lengthened the routes and lost more runs.
        ranks_by_q = q is not None and self.risk_weight > 0
        ranked_costs = priced + self.risk_weight * self.risk(q) if ranks_by_q else priced
        if loss is not None:  # an action costs its expected losses, a step of path the safest step's
            ranked_costs = ranked_costs + self.step_length * loss / self.failure.step_risk
        action = int(safe[np.argmin(ranked_costs[safe])])
        d, turn = self.actions.directions[action], self.actions.turns_deg[action]
        motion = f"{'forward' if d > 0 else 'backward'} {turn:+.1f} deg"
        if action == preferred:
            return action, "follow path"
        if is_safe[preferred]:
            # Why it left a safe path: the gate's plan alone, without the prices, tells. Only asked here, as
            # it takes another look-ahead.
            gated = priced if later is None else self.follower.costs(pose, allowed, self.detour_horizon) + repeat
            if int(safe[np.argmin(gated[safe])]) != preferred:
                return action, f"the path ahead needs unsafe motions; safe plan {motion}"
            if loss is not None:
                odds = f"P(loss)={loss[action]:.3f} against the path's {loss[preferred]:.3f} on the first step"
                return action, f"a plan through {motion} is less likely to lose the tracker: {odds}"
            return action, f"Q rates {motion} safer: Q={q[action]:.3f} against the path's {q[preferred]:.3f}"
        if q is not None and q[preferred] < self.threshold:
            return action, f"unsafe: Q={q[preferred]:.3f} < {self.threshold:.3f}; safe detour {motion}"
        if not smooth[preferred]:
            change = f"its turn changes the last by more than {self.max_turn_change:g} deg"
            return action, f"unsafe: {change}; safe detour {motion}"
        # Q allows it (or is off), but it is predicted to lose the tracker's features.
        return action, f"unsafe: predicted ΔFOV {overlap[preferred]} < {self.min_overlap}; safe detour {motion}"
