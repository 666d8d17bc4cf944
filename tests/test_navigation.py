"""Navigation geometry, follower, threshold and SLAM-safe gate, on small hand-made floor plans."""

from __future__ import annotations

import itertools
import json
from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np
import pytest

from sb3_slamirl.artifacts import threshold_from_transitions
from sb3_slamirl.envs.actions import ActionTable, predict_poses
from sb3_slamirl.envs.active_slam import ActiveSlamEnv
from sb3_slamirl.envs.map_spec import MapSpec, Wall
from sb3_slamirl.envs.maps import make_map
from sb3_slamirl.envs.tabular import TableOneDiscretizer
from sb3_slamirl.errors import SettingsMismatchError
from sb3_slamirl.navigation.follower import DISALLOWED_PENALTY, TrackerPose, WaypointFollower
from sb3_slamirl.navigation.path import (
    UnreachableGoalError,
    astar,
    bezier,
    plan_path,
    points_free,
    quintic_hermite,
)
from sb3_slamirl.navigation.planners import RegularPlanner, SlamSafePlanner
from sb3_slamirl.navigation.run import Safety, navigate
from sb3_slamirl.policies import TabularQ
from sb3_slamirl.threshold import choose_threshold

TURNS = np.linspace(-27, 27, 37)
ACTIONS = ActionTable(np.repeat([1.0, -1.0], 37), np.tile(TURNS, 2))


def _two_rooms() -> MapSpec:
    """Two rooms joined by a doorway, with a wall the path must bend around."""
    walls = [Wall((3.0, 0.0), (3.0, 4.0), None), Wall((6.0, 6.0), (6.0, 2.0), None)]
    return MapSpec("two_rooms", walls, (0.0, 9.0, 0.0, 6.0), goals={"g": (8.0, 5.0)})


def test_astar_no_corner_cutting_and_unreachable() -> None:
    occ = np.zeros((3, 3), dtype=bool)
    occ[0, 1] = occ[1, 0] = True
    with pytest.raises(UnreachableGoalError):
        astar(occ, (0, 0), (2, 2))  # the only way out of (0, 0) is a diagonal between two blocked cells
    occ[1, 0] = False
    assert astar(occ, (0, 0), (2, 2))[-1] == (2, 2)


def test_path_collision_free_and_reaches_goal() -> None:
    spec = _two_rooms()
    path = plan_path(spec, (1.0, 1.0), (8.0, 5.0))
    assert points_free(spec, path.points).all()
    np.testing.assert_allclose(path.points[0], [1.0, 1.0])
    np.testing.assert_allclose(path.points[-1], [8.0, 5.0])
    np.testing.assert_allclose(path.waypoints[-1], [8.0, 5.0])
    gaps = np.hypot(*np.diff(path.waypoints, axis=0).T)
    assert gaps.max() <= 0.5 + 1e-6
    # The walls force a detour much longer than the straight line.
    assert path.length > 1.3 * np.hypot(7.0, 4.0)


def test_bernstein_endpoints_and_c2_continuity() -> None:
    spec = _two_rooms()
    ctrl = plan_path(spec, (1.0, 1.0), (8.0, 5.0)).control_points
    assert ctrl.shape[1:] == (6, 2) and len(ctrl) >= 2
    for a, b in itertools.pairwise(ctrl):
        for order in (0, 1, 2):
            np.testing.assert_allclose(bezier(a, np.array([1.0]), order), bezier(b, np.array([0.0]), order), atol=1e-9)
    p0, v0, a0, p1, v1, a1 = (np.array(x, dtype=float) for x in ([0, 0], [1, 2], [3, -1], [4, 1], [0, 1], [-2, 0]))
    seg = quintic_hermite(p0, v0, a0, p1, v1, a1)
    for t, want in ((0.0, (p0, v0, a0)), (1.0, (p1, v1, a1))):
        for order, value in enumerate(want):
            np.testing.assert_allclose(bezier(seg, np.array([t]), order)[0], value, atol=1e-9)


def test_unreachable_goal_is_a_clear_error() -> None:
    closed = MapSpec("closed", [Wall((4.0, 0.0), (4.0, 6.0), None)], (0.0, 9.0, 0.0, 6.0))
    with pytest.raises(UnreachableGoalError, match="no collision-free path"):
        plan_path(closed, (1.0, 1.0), (8.0, 5.0))
    with pytest.raises(UnreachableGoalError, match="inside an inflated wall"):
        plan_path(closed, (1.0, 1.0), (4.0, 3.0))


def test_follower_picks_the_action_towards_the_path() -> None:
    spec = MapSpec("open", [], (0.0, 10.0, 0.0, 4.0))
    path = plan_path(spec, (1.0, 2.0), (9.0, 2.0))
    follower = WaypointFollower(path, ACTIONS, 1.0, spec)
    # Facing along the path: straight ahead.
    assert follower.best(np.array([1.0, 2.0, 0.0])) == 18
    # Facing 20 degrees left of the path: turn right by about as much, still forward.
    action = follower.best(np.array([1.0, 2.0, np.radians(20.0)]))
    assert ACTIONS.directions[action] == 1 and -27.0 <= ACTIONS.turns_deg[action] <= -13.5
    # Moves into a wall rank last: facing the bottom wall right next to it, backing away beats going on.
    near_wall = np.array([5.0, 0.45, -np.pi / 2])
    best = follower.best(near_wall)
    assert ACTIONS.directions[best] == -1
    assert points_free(spec, predict_poses(near_wall, ACTIONS, 1.0)[best][None, :2])[0]


def test_regular_planner_drives_to_the_goal_on_the_motion_model() -> None:
    spec = _two_rooms()
    pose = np.array([1.0, 1.0, 0.0])
    planner = RegularPlanner(spec, (8.0, 5.0), ACTIONS, step_length=0.5)
    for _ in range(80):
        if np.hypot(pose[0] - 8.0, pose[1] - 5.0) < 0.5:
            break
        assert spec.is_free(pose[0], pose[1])
        action = planner.act(np.zeros(14), pose).action
        pose = predict_poses(pose, ACTIONS, 0.5)[action]
    assert np.hypot(pose[0] - 8.0, pose[1] - 5.0) < 0.5


@pytest.fixture(scope="module")
def table_one_model() -> Iterator[TabularQ]:
    """A real TabularQ on Table 1's spaces (its env is built, never reset: nothing is rendered)."""
    env = ActiveSlamEnv(map_name="map1", width=160, height=120)
    yield TabularQ("TabularPolicy", env, seed=0)
    env.close()


def test_slam_safe_planner_refuses_unsafe_and_picks_best_aligned_safe(table_one_model: TabularQ) -> None:
    spec = MapSpec("open", [], (0.0, 10.0, 0.0, 4.0))
    fold = TableOneDiscretizer()
    obs = np.zeros(14, dtype=np.float32)  # ΔFOV 0: Table 1 state 0
    row = table_one_model.q_table[0]  # a view: writing it sets the model's Q
    row[:] = -1.0
    row[20:28] = 0.5  # only backward moves turning less than 12 degrees are safe
    # Any change of turn allowed: this test is about Q's gate (the next one is about the turn rule).
    planner = SlamSafePlanner(
        spec, (9.0, 2.0), ACTIONS, 1.0, table_one_model, fold, threshold=-0.2, max_turn_change=54.0
    )
    pose = np.array([3.0, 2.0, np.radians(10.0)])
    decision = planner.act(obs, pose)
    assert not decision.safe and decision.preferred != decision.action
    assert ACTIONS.directions[decision.preferred] == 1
    assert ACTIONS.directions[decision.action] == -1 and abs(ACTIONS.turns_deg[decision.action]) < 12.0
    # It is the best aligned of the safe actions, planned with safe actions for the steps after it too.
    is_safe = np.array([row[fold.action(a)] >= -0.2 for a in range(74)])
    costs = planner.follower.costs(pose, is_safe, planner.detour_horizon)
    assert decision.action == min(np.flatnonzero(is_safe), key=lambda a: costs[a])
    assert decision.q_value == 0.5
    # With the preferred action safe, it simply follows the path.
    row[:] = 1.0
    decision = planner.act(obs, pose)
    assert decision.safe and decision.action == decision.preferred


def test_slam_safe_planner_refuses_a_sudden_change_of_turn(table_one_model: TabularQ) -> None:
    from sb3_slamirl.envs.active_slam import OBSERVATION_NAMES

    spec = MapSpec("open", [], (0.0, 10.0, 0.0, 10.0))
    table_one_model.q_table[0][:] = 1.0  # Q allows every motion: only the turn rule refuses
    planner = SlamSafePlanner(spec, (2.0, 8.0), ACTIONS, 1.0, table_one_model, TableOneDiscretizer(), threshold=0.0)
    assert planner.max_turn_change == 15.0
    at_rest = np.zeros(14, dtype=np.float32)
    assert planner.smooth(at_rest).all()  # before the first step the tracker's motion model is at rest
    obs = at_rest.copy()
    obs[OBSERVATION_NAMES.index("odom_direction")] = 1.0
    obs[OBSERVATION_NAMES.index("odom_turn")] = -13.5 / 30.0  # the last step turned right by 13.5 degrees
    np.testing.assert_array_equal(planner.smooth(obs), np.abs(ACTIONS.turns_deg + 13.5) <= 15.0)
    # The goal lies far to the left: the path asks for a hard left turn, 40 degrees from the last one.
    decision = planner.act(obs, np.array([5.0, 2.0, np.radians(60.0)]))
    assert ACTIONS.turns_deg[decision.preferred] > 1.5 and not decision.safe
    assert -28.5 <= ACTIONS.turns_deg[decision.action] <= 1.5
    assert "turn changes the last by more than 15 deg" in decision.reason
    with pytest.raises(ValueError, match="max_turn_change"):
        SlamSafePlanner(
            spec, (2.0, 8.0), ACTIONS, 1.0, table_one_model, TableOneDiscretizer(), threshold=0.0, max_turn_change=0
        )


def test_slam_safe_planner_trades_path_metres_for_q_among_safe_actions(table_one_model: TabularQ) -> None:
    spec = MapSpec("open", [], (0.0, 10.0, 0.0, 4.0))
    fold = TableOneDiscretizer()
    obs = np.zeros(14, dtype=np.float32)
    pose = np.array([3.0, 2.0, 0.0])
    row = table_one_model.q_table[0]

    def planner(risk_weight: float) -> SlamSafePlanner:
        return SlamSafePlanner(
            spec, (9.0, 2.0), ACTIONS, 1.0, table_one_model, fold, threshold=0.0, risk_weight=risk_weight
        )  # fmt: skip

    row[:] = 1.0
    preferred = planner(0.0).act(obs, pose).action
    row[fold.action(preferred)] = 0.1  # the path's motion barely clears the threshold; every other one is safest
    gate_only = planner(0.0)
    assert gate_only.act(obs, pose).action == preferred, "a gate alone takes any action above the threshold"
    q = gate_only.action_q(obs)
    risk = gate_only.risk(q)
    assert risk[preferred] == pytest.approx(0.9) and risk.min() == 0.0 and np.all(risk[q == 1.0] == 0.0)
    ranked = planner(5.0).act(obs, pose)
    assert ranked.safe and ranked.action != preferred and q[ranked.action] == 1.0
    assert ranked.reason.startswith("Q rates ") and ranked.reason.endswith(f"against the path's {q[preferred]:.3f}")
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="risk_weight must be a non-negative number of metres"):
            planner(bad)


def test_looking_further_with_fewer_allowed_actions_never_costs_less() -> None:
    spec = _two_rooms()
    path = plan_path(spec, (1.0, 1.0), (8.0, 5.0))
    follower = WaypointFollower(path, ACTIONS, 1.0, spec)
    pose = np.array([1.0, 1.0, 0.0])
    gentle = np.abs(ACTIONS.turns_deg) <= 6.0
    n = len(ACTIONS)
    for horizon in (2, 3):
        free = follower.costs(pose, horizon=horizon)
        limited = follower.costs(pose, gentle, horizon)
        assert np.all(limited >= free - 1e-12)
        assert np.any(limited > free + 0.01)  # the doorway needs sharper turns: the mask binds
        # Nothing allowed after the first step: every later step pays the penalty on top of the free plan.
        nothing = follower.costs(pose, np.zeros(n, bool), horizon)
        np.testing.assert_allclose(nothing, free + (horizon - 1) * DISALLOWED_PENALTY, rtol=0, atol=1e-6)
    # Row a masks the step after action a: forbidding every step after a forward move penalises those alone.
    after_forward = np.ones((n, n), bool)
    after_forward[ACTIONS.directions == 1] = False
    expected = follower.costs(pose, horizon=2) + DISALLOWED_PENALTY * (ACTIONS.directions == 1)
    np.testing.assert_allclose(follower.costs(pose, after_forward, 2), expected, rtol=0, atol=1e-6)
    # A price on the later steps adds as the penalty does: a uniform one once per later step, and one on the
    # step after a forward move to those moves alone.
    for horizon in (2, 3):
        priced = follower.costs(pose, gentle, horizon, np.full(n, 0.5))
        np.testing.assert_allclose(priced, follower.costs(pose, gentle, horizon) + 0.5 * (horizon - 1), atol=1e-9)
    after_forward_price = np.where(after_forward, 0.0, 2.0)
    np.testing.assert_allclose(
        follower.costs(pose, price=after_forward_price),
        follower.costs(pose) + 2.0 * (ACTIONS.directions == 1),
        atol=1e-9,
    )
    with pytest.raises(ValueError, match="horizon must be at least 1, got 0"):
        follower.costs(pose, horizon=0)
    with pytest.raises(ValueError, match="price must be finite, non-negative"):
        follower.costs(pose, price=np.full(n, -1.0))
    with pytest.raises(ValueError, match=r"remaining_weight must be a finite number >= 1, got 0\.5"):
        follower.costs(pose, remaining_weight=0.5)


def test_the_path_still_to_go_counts_remaining_weight_times() -> None:
    spec = _two_rooms()
    follower = WaypointFollower(plan_path(spec, (1.0, 1.0), (8.0, 5.0)), ACTIONS, 1.0, spec)
    pose = np.array([1.0, 1.0, 0.0])
    # One step: its distance and misalignment to the look-ahead point count twice, by hand.
    ends = predict_poses(pose, ACTIONS, 1.0)
    point, tangent = follower.target(pose, 1.0)
    misalignment = (1.0 - np.cos(ends[:, 2] - np.arctan2(tangent[1], tangent[0]))) / 2
    to_point = np.hypot(*(ends[:, :2] - point).T) + 0.5 * misalignment
    np.testing.assert_allclose(
        follower.costs(pose, horizon=1, remaining_weight=2.0), follower.costs(pose, horizon=1) + to_point, atol=1e-9
    )
    for horizon in (2, 3):
        plain = follower.costs(pose, horizon=horizon)
        assert np.array_equal(follower.costs(pose, horizon=horizon, remaining_weight=1.0), plain)
        weighted = follower.costs(pose, horizon=horizon, remaining_weight=2.0)
        assert np.all(weighted >= plain - 1e-12)
    # Down an open hall, a plan that starts by backing away leaves more path to go than one that drives on.
    hall = MapSpec("hall", [], (0.0, 12.0, 0.0, 4.0))
    follower = WaypointFollower(plan_path(hall, (1.0, 2.0), (11.0, 2.0)), ACTIONS, 1.0, hall)
    pose = np.array([2.0, 2.0, 0.0])
    for horizon in (2, 3):
        extra = follower.costs(pose, horizon=horizon, remaining_weight=2.0) - follower.costs(pose, horizon=horizon)
        straight_on = int(np.argmin(follower.costs(pose, horizon=horizon)))
        assert extra[ACTIONS.directions < 0].min() > extra[straight_on] + 0.5


def test_slam_safe_planner_breaks_a_loop_by_trying_another_move(table_one_model: TabularQ) -> None:
    spec = MapSpec("open", [], (0.0, 10.0, 0.0, 4.0))
    fold = TableOneDiscretizer()
    obs = np.zeros(14, dtype=np.float32)
    table_one_model.q_table[0, :] = 1.0  # everything safe: the first choice is the path's
    planner = SlamSafePlanner(spec, (9.0, 2.0), ACTIONS, 1.0, table_one_model, fold, threshold=-0.2)
    here = np.array([3.0, 2.0, 0.0])
    first = planner.act(obs, here)
    assert first.safe and first.reason == "follow path"
    elsewhere = planner.act(obs, np.array([6.0, 2.0, 0.0]))
    assert elsewhere.reason == "follow path", "a move made far away is no reason to avoid one here"
    # Back where it was, with the same view: repeating the move that led into the loop costs extra.
    again = planner.act(obs, here + np.array([0.1, 0.0, 0.05]))
    assert again.action != first.action
    d, turn = ACTIONS.directions, ACTIONS.turns_deg
    assert d[again.action] != d[first.action] or abs(turn[again.action] - turn[first.action]) > 4.5


def test_threshold_separates_synthetic_failures() -> None:
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.normal(0.5, 0.2, 900), rng.normal(-0.6, 0.2, 100)])
    failed = np.concatenate([np.zeros(900, bool), np.ones(100, bool)])
    choice = choose_threshold(q, failed)
    assert -0.4 < choice.threshold < 0.3
    assert choice.tpr > 0.95 and choice.fpr < 0.05
    assert choice.youden_j == pytest.approx(choice.tpr - choice.fpr)
    assert choice.balanced_accuracy == pytest.approx((choice.youden_j + 1) / 2)
    # Perfectly separable data: the threshold falls in the gap, and every prediction is right.
    exact = choose_threshold(np.array([-1.0, -0.5, 0.1, 0.7]), np.array([True, True, False, False]))
    assert exact.threshold == pytest.approx(-0.2) and exact.youden_j == 1.0
    with pytest.raises(ValueError, match="both failing and surviving"):
        choose_threshold(np.ones(3), np.zeros(3, bool))


def test_navigate_bad_input_is_a_clear_error(tmp_path, monkeypatch) -> None:
    with pytest.raises(ValueError, match="unknown planner 'astar'"):
        navigate("map1", "astar")
    with pytest.raises(ValueError, match="unknown map 'map9'"):
        navigate("map9", "regular")
    with pytest.raises(ValueError, match="unknown goal 'G7'"):
        navigate("map1", "regular", goal="G7")
    monkeypatch.chdir(tmp_path)  # no logs/ here: the models are missing
    with pytest.raises(FileNotFoundError, match="slamirl expert"):
        navigate("map1", "rl")
    with pytest.raises(FileNotFoundError, match="slamirl irl"):
        navigate("map1", "irl")


def test_short_real_navigation_runs(tmp_path, table_one_model: TabularQ) -> None:
    tiny = {"width": 160, "height": 120}
    regular = navigate("map1", "regular", seed=0, max_steps=2, env_kwargs=tiny)
    assert 1 <= regular.steps <= 2 and len(regular.trajectory_gt) == regular.steps + 1
    assert regular.goal == make_map("map1").goals["G"] and regular.threshold is None
    first, last = np.array(regular.trajectory_gt[0]), np.array(regular.trajectory_gt[-1])
    # The truth referees: the final distance is the last true position's, never the belief's.
    assert regular.final_distance_m == pytest.approx(np.hypot(*(last - regular.goal)), abs=1e-9)
    # Each step drives about 1 m (5 % actuation noise), along the path towards the goal ...
    hops = np.hypot(*np.diff(np.array(regular.trajectory_gt), axis=0).T)
    assert np.all((hops > 0.8) & (hops < 1.2)), hops
    assert regular.final_distance_m < np.hypot(*(first - regular.goal)) - 0.7 * regular.steps
    # ... which two such steps cannot bring within the goal radius (the belief, within centimetres of the
    # truth, not within the arrival radius either), and two steps are far from the patience of 20.
    assert np.hypot(*(first - regular.goal)) - 2 * 1.2 > 0.5
    assert not regular.success and regular.reason in {"SLAM lost", "step cap"}
    assert (regular.reason == "SLAM lost") == (regular.slam_lost_step == regular.steps)
    # A model under which no forward motion is safe: the SLAM-safe planner must refuse the path's first action.
    table_one_model.q_table[:] = 1.0
    table_one_model.q_table[:, :20] = -1.0
    table_one_model.save(tmp_path / "strict.zip")
    safe = navigate(
        "map1", "rl", seed=0, model=tmp_path / "strict.zip", threshold=0.0, max_steps=1, env_kwargs=tiny,
        safety=Safety(min_overlap=40, risk_weight=0.5),
    )  # fmt: skip
    assert safe.steps == 1 and safe.n_unsafe == 1 and safe.threshold == 0.0
    # What decides a SLAM-safe run is recorded with it; a regular run, which uses neither, records neither.
    assert safe.settings["min_overlap"] == 40 and safe.settings["risk_weight"] == 0.5
    assert safe.settings["max_turn_change"] == 15.0
    assert "risk_weight" not in regular.settings and "min_overlap" not in regular.settings


def test_tracker_pose_undoes_the_monocular_similarity() -> None:
    # The tracker's frame: rotated, shifted and scaled by 0.3 against the floor plan, camera axes as the env's.
    angle, scale, shift = 0.7, 0.3, np.array([2.0, -1.0, 0.5])
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    tracker = TrackerPose()
    pose = odometry = None
    for k in range(6):
        odometry = np.array([1.0 + 0.8 * k, 2.0 + 0.3 * k * k, 0.2 * k])
        T = np.eye(4)
        yaw = odometry[2]
        T[:3, 2] = R.T @ np.array([np.cos(yaw), np.sin(yaw), 0.0])
        T[:3, 3] = R.T @ (np.array([odometry[0], odometry[1], 0.0]) - shift) * scale
        pose = tracker.update(T, odometry)
    np.testing.assert_allclose(pose, odometry, atol=1e-6)
    # No tracker pose: the odometry stands.
    np.testing.assert_allclose(tracker.update(np.full((4, 4), np.nan), odometry + 1.0), odometry + 1.0)


def test_threshold_from_logged_transitions(table_one_model: TabularQ) -> None:
    # Transitions from ΔFOV bin 0 (obs[0] = 0) fail after a backward move, survive after a forward one.
    fold = TableOneDiscretizer()
    table_one_model.q_table[:] = 0.5
    table_one_model.q_table[0, 20:] = -0.8
    observations = np.zeros((6, 14), dtype=np.float32)
    observations[3:, 0] = 0.5  # ΔFOV bin 10, where every Q is 0.5
    actions = np.array([40, 18, 50, 40, 18, 50])  # backward, forward, backward in each state
    failed = np.array([True, False, True, False, False, False])
    data = SimpleNamespace(observations=observations, actions=actions, terminations=failed)
    choice = threshold_from_transitions(table_one_model, data, fold)
    assert -0.8 < choice.threshold < 0.5 and choice.youden_j == 1.0


def _plain_corner() -> MapSpec:
    """A room whose only texture is the poster ahead of the start; the goal lies to the left, by plain walls."""
    walls = [
        Wall((0, 0), (6, 0), "plain_grey"),
        Wall((6, 0), (6, 6), "poster0"),
        Wall((6, 6), (0, 6), "plain_white"),
        Wall((0, 6), (0, 0), "plain_grey"),
    ]
    return MapSpec(
        "plain_corner", walls, (0, 6, 0, 6), "plain_floor", starts={"S": (3.0, 2.0, 0.0)}, goals={"G": (2.0, 5.0)}
    )


def test_oracle_gets_through_where_the_regular_planner_loses_the_tracker() -> None:
    exact = {"actuation_noise": 0.0, "start_jitter": (0.0, 0.0), "placement_error": (0.0, 0.0)}
    regular = navigate(_plain_corner(), "regular", seed=0, max_steps=3, **exact)
    assert regular.reason == "SLAM lost" and regular.steps == 1  # its sharp turn faces the plain walls
    oracle = navigate(_plain_corner(), "oracle", seed=0, max_steps=3, **exact)
    assert oracle.reason == "step cap" and oracle.steps == 3 and oracle.n_simulations >= 3
    assert "pose_source" not in oracle.settings  # it drives on the truth: its certified runs serve every pose source
    assert oracle.final_distance_m < regular.final_distance_m


def test_a_run_past_slam_loss_drives_on_and_says_when_tracking_was_lost() -> None:
    exact = {"actuation_noise": 0.0, "start_jitter": (0.0, 0.0), "placement_error": (0.0, 0.0)}
    ended = navigate(_plain_corner(), "regular", seed=0, max_steps=3, **exact)
    assert ended.reason == "SLAM lost" and ended.slam_lost_step == ended.steps == 1
    assert "end_on_slam_loss" not in ended.settings  # the default: certified runs keep their settings
    assert ended.settings["pose_source"] == "floorplan"  # a robot's runs say what they drove on
    past = navigate(_plain_corner(), "regular", seed=0, max_steps=3, end_on_slam_loss=False, **exact)
    assert past.steps == 3 and past.reason == "step cap" and past.slam_lost_step == 1
    assert past.settings["end_on_slam_loss"] is False
    assert past.trajectory_gt[:2] == ended.trajectory_gt  # the same run up to the loss


def test_slamirl_navigate_past_slam_loss_counts_the_runs_that_lost_it(tmp_path, capsys) -> None:
    from sb3_slamirl.commands import main
    from sb3_slamirl.io import read_json

    path = tmp_path / "plain_corner.json"
    path.write_text(json.dumps(_plain_corner().to_dict()))
    argv = ["navigate", "--map", str(path), "--runs", "2", "--max-steps", "3", "--json", str(tmp_path / "runs.json")]
    assert main([*argv, "--past-slam-loss"]) == 0
    runs = read_json(tmp_path / "runs.json")
    assert all(r["settings"]["end_on_slam_loss"] is False and r["reason"] != "SLAM lost" for r in runs)
    lost = sum(r["slam_lost_step"] is not None for r in runs)
    assert lost >= 1  # its sharp first turns face the plain walls
    assert f"(SLAM lost on the way in {lost})" in capsys.readouterr().out


def test_the_planner_aims_inside_its_arrival_radius_and_the_run_records_it() -> None:
    from sb3_slamirl.navigation.planners import ARRIVAL_RADIUS, RegularPlanner

    env = ActiveSlamEnv(map_spec=_plain_corner())
    actions = ActionTable.from_env(env)
    straight = env.encode_action(1, 0.0)
    pose, goal = np.array([3.0, 2.0, 0.0]), (4.35, 2.0)  # driving straight ends 0.35 m from the goal
    costs = {}
    for radius in (0.5, ARRIVAL_RADIUS):
        planner = RegularPlanner(_plain_corner(), goal, actions, env.step_length, arrival_radius=radius)
        planner.plan(pose)
        costs[radius] = planner.follower.costs(pose)[straight]
    env.close()
    assert costs[0.5] == pytest.approx(0.35)  # inside 0.5 m it ends the run: its cost is the distance alone
    assert costs[ARRIVAL_RADIUS] > 0.35  # at 0.25 m it is one more step of the path, costed as such
    exact = {"actuation_noise": 0.0, "start_jitter": (0.0, 0.0), "placement_error": (0.0, 0.0)}
    result = navigate(_plain_corner(), "regular", seed=0, max_steps=1, **exact)
    assert result.settings["arrival_radius"] == ARRIVAL_RADIUS and result.settings["goal_radius"] == 0.5
    with pytest.raises(ValueError, match="arrival_radius must be in"):
        navigate(_plain_corner(), "regular", arrival_radius=0.6)


def test_oracle_leaves_the_env_as_it_found_it() -> None:
    from sb3_slamirl.navigation.planners import OraclePlanner

    env = ActiveSlamEnv(map_spec=_plain_corner(), actuation_noise=0.05)
    obs, info = env.reset(seed=4)  # a start where the search spends its whole budget
    before = env.snapshot()
    oracle = OraclePlanner(env.map_spec, (2.0, 5.0), ActionTable.from_env(env), env.step_length, env, max_simulations=4)
    oracle.plan(info["pose_gt"])
    decision = oracle.act(obs, info["pose_gt"])
    after = env.snapshot()
    assert oracle.n_simulations == 4 and 0 <= decision.action < 74
    assert np.array_equal(before["pose"], after["pose"]) and before["rng"] == after["rng"]
    assert before["frame_index"] == after["frame_index"] and np.array_equal(before["ids_before"], after["ids_before"])
    env.close()


def test_the_oracle_reusing_its_simulated_steps_drives_exactly_as_one_simulating_afresh() -> None:
    from sb3_slamirl.navigation.planners import OraclePlanner

    runs = {}
    for reuse in (False, True):
        env = ActiveSlamEnv(map_spec=_plain_corner(), actuation_noise=0.05)
        obs, info = env.reset(seed=1)
        oracle = OraclePlanner(
            env.map_spec, (2.0, 5.0), ActionTable.from_env(env), env.step_length, env, max_simulations=6, reuse=reuse
        )
        oracle.plan(info["pose_gt"])
        trace = []
        for _ in range(3):
            decision = oracle.act(obs, info["pose_gt"])
            obs, reward, terminated, truncated, info = oracle.step(decision.action)
            trace.append((decision, obs.tobytes(), reward, terminated, truncated, info, oracle.n_simulations))
            if terminated:
                break
        runs[reuse] = trace, oracle.n_reused, env.snapshot()
        env.close()
    (fresh, fresh_reused, fresh_end), (kept, n_reused, kept_end) = runs[False], runs[True]
    assert fresh_reused == 0 and n_reused > 0  # the chosen motion at least was not rendered twice
    assert len(fresh) == len(kept) >= 2
    for a, b in zip(fresh, kept):
        assert a[0] == b[0] and a[1:5] == b[1:5] and a[6] == b[6]
        assert a[5].keys() == b[5].keys() and all(np.array_equal(a[5][k], b[5][k]) for k in a[5])
    assert np.array_equal(fresh_end["pose"], kept_end["pose"]) and fresh_end["rng"] == kept_end["rng"]
    assert np.array_equal(fresh_end["tracker"]["points"].xyz, kept_end["tracker"]["points"].xyz)


def test_a_users_own_map_runs_through_navigate_and_the_certification(tmp_path) -> None:
    from sb3_slamirl.io import read_json
    from sb3_slamirl.navigation.certify import certify

    path = tmp_path / "plain_corner.json"
    path.write_text(json.dumps(_plain_corner().to_dict()))
    rows = certify([str(path)], runs=2, planners=("regular",), out=tmp_path / "certify", workers=1)
    assert rows[0]["map"] == "plain_corner" and rows[0]["runs"] == 2 and rows[0]["planner"] == "regular"
    runs = [read_json(tmp_path / "certify" / "runs" / f"plain_corner_regular_seed{s}.json") for s in (0, 1)]
    assert runs[0]["start_pose"] != runs[1]["start_pose"]  # seeds jitter the start
    assert {"success", "reason", "steps", "trajectory_gt"} <= set(runs[0])
    assert "| plain_corner | regular | 2 |" in (tmp_path / "certify" / "certification.md").read_text()
    # A rerun reuses the finished runs instead of redoing them.
    stamp = (tmp_path / "certify" / "runs" / "plain_corner_regular_seed0.json").stat().st_mtime_ns
    certify([str(path)], runs=2, planners=("regular",), out=tmp_path / "certify", workers=1)
    assert (tmp_path / "certify" / "runs" / "plain_corner_regular_seed0.json").stat().st_mtime_ns == stamp
    # ... but never a run made with other settings or on another map: refused before any run, nothing rewritten.
    with pytest.raises(SettingsMismatchError, match=r"actuation_noise 0\.05 vs 0\.1"):
        certify([str(path)], runs=3, planners=("regular",), out=tmp_path / "certify", workers=1, actuation_noise=0.1)
    moved = _plain_corner().to_dict()
    moved["goals"]["G"] = [moved["goals"]["G"][0] - 0.5, moved["goals"]["G"][1]]
    path.write_text(json.dumps(moved))
    with pytest.raises(SettingsMismatchError, match="map_fingerprint"):
        certify([str(path)], runs=2, planners=("regular",), out=tmp_path / "certify", workers=1)
    assert not (tmp_path / "certify" / "runs" / "plain_corner_regular_seed2.json").exists()
    assert (tmp_path / "certify" / "runs" / "plain_corner_regular_seed0.json").stat().st_mtime_ns == stamp
    with pytest.raises(ValueError, match="unknown certification planners \\['irl'\\]"):
        certify([str(path)], planners=("irl",), out=tmp_path / "other")


def _exhaustive_costs(follower: WaypointFollower, pose: np.ndarray, allowed: np.ndarray, horizon: int) -> np.ndarray:
    """The follower's look-ahead cost the plain way: every sequence of allowed actions, every arc
    sampled every half cell with the public motion model, no pruning."""
    n = max(2, int(np.ceil(2 * follower.step_length / follower.map_spec.resolution)))

    def step(start: np.ndarray, target: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        (point, tangent), ends = target, predict_poses(start, follower.actions, follower.step_length)
        cost = np.hypot(ends[..., 0] - point[0], ends[..., 1] - point[1])
        cost += (
            follower.heading_weight * (1 - np.cos(ends[..., 2]) * tangent[0] - np.sin(ends[..., 2]) * tangent[1]) / 2
        )
        blocked, grazing = np.zeros(cost.shape, bool), np.zeros(cost.shape, bool)
        for w in np.linspace(1 / n, 1, n):
            mid = predict_poses(start, follower.actions, follower.step_length, w)[..., :2].reshape(-1, 2)
            blocked |= ~points_free(follower.map_spec, mid).reshape(cost.shape)
            grazing |= ~points_free(follower._cautious, mid).reshape(cost.shape)
        blocked |= follower._bumped(start, ends)
        return ends, cost + 100.0 * blocked + 5.0 * grazing

    def to_go(ends: np.ndarray, cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # A step that ends within the goal radius, clear of walls, ends the run: its distance alone, and no
        # step after it. Any other step costs one step (1 m) more.
        distance = np.hypot(ends[..., 0] - follower.path.goal[0], ends[..., 1] - follower.path.goal[1])
        reached = (distance < follower.goal_radius) & (cost < 100.0)
        return np.where(reached, distance, cost + follower.step_length), reached

    def least(starts: np.ndarray, targets: list) -> np.ndarray:
        ends, cost = step(starts, targets[0])
        cost, reached = to_go(ends, cost)
        if len(targets) > 1:
            cost = cost + np.where(reached, 0.0, least(ends, targets[1:]))
        if allowed.ndim == 1:
            cost = cost[..., allowed]
        else:  # row a masks the step after action a: the last two axes are (previous action, this one)
            cost = np.where(allowed, cost, np.inf)
        return cost.min(axis=-1)

    targets = [follower.target(pose, float(k)) for k in range(1, horizon + 1)]
    first, cost1 = step(pose, targets[0])
    cost, reached = to_go(first, cost1)
    return cost + (np.where(reached, 0.0, least(first, targets[1:])) if horizon > 1 else 0.0)


def test_beside_the_goal_the_look_ahead_sets_up_an_approach_instead_of_shuttling_past() -> None:
    spec = _plain_corner()
    goal = (3.0, 4.0)
    # 0.6 m beside the goal, heading past it: no single 1 m arc ends within 0.25 m of it, and driving to
    # and fro past it keeps every step about as close as an approach's first steps.
    pose = np.array([2.96, 3.39, np.radians(52.0)])
    follower = WaypointFollower(plan_path(spec, (3.0, 1.0), goal), ACTIONS, 1.0, spec, goal_radius=0.25)
    follower.progress = follower.path.length
    distances = []
    for _ in range(3):
        pose = predict_poses(pose, ACTIONS, 1.0)[int(np.argmin(follower.costs(pose, horizon=3)))]
        distances.append(float(np.hypot(pose[0] - goal[0], pose[1] - goal[1])))
    assert min(distances) < 0.25, distances


@pytest.mark.parametrize("map_name", ["map1", "map3", "map4"])
def test_pruned_look_ahead_equals_the_exhaustive_one(map_name: str) -> None:
    from sb3_slamirl.envs.maps import make_map

    spec = make_map(map_name)
    rng = np.random.default_rng(7)
    path = plan_path(spec, spec.starts["S"][:2], spec.goals["G"], 0.5)
    checked = 0
    for _ in range(5):
        s = rng.uniform(0, path.length)
        point, tangent = path.point_at(s)
        pose = np.array([*(point + rng.normal(0, 0.3, 2)), np.arctan2(tangent[1], tangent[0]) + rng.normal(0, 0.4)])
        if not spec.is_free(*pose[:2]):
            continue
        bumps = [(*pose[:2], *tangent)] if checked % 2 else []
        allowed = rng.random(len(ACTIONS)) < rng.uniform(0.2, 0.9)
        if checked % 2:  # safety that depends on the last motion: one mask per previous action
            allowed = rng.random((len(ACTIONS), len(ACTIONS))) < rng.uniform(0.3, 0.9)
        for horizon in (2, 3):
            follower = WaypointFollower(path, ACTIONS, 1.0, spec, bumps=bumps)
            follower.progress = max(0.0, s - 0.5)
            reference = _exhaustive_costs(follower, pose, allowed, horizon)
            follower.progress = max(0.0, s - 0.5)
            costs = follower.costs(pose, allowed, horizon)
            assert np.allclose(costs, reference, rtol=0, atol=1e-9)
            assert np.argmin(costs) == np.argmin(reference)
        checked += 1
    assert checked >= 3


def test_a_run_whose_tracker_never_initialises_ends_before_its_first_step() -> None:
    result = navigate("textureless", "regular", seed=0, env_kwargs={"width": 96, "height": 72}, start_jitter=(0, 0))
    assert result.reason == "SLAM never initialised" and result.steps == 0 and not result.success


def test_slam_safe_planner_refuses_a_turn_predicted_to_lose_the_features(table_one_model: TabularQ) -> None:
    from sb3_slamirl.envs.covisibility import CovisibilityPredictor

    spec = MapSpec("wall_ahead", [Wall((3.0, -4.0), (3.0, 5.0), "posters")], (-1.0, 4.0, -4.0, 5.0))
    K = np.array([[160.0, 0.0, 160.0], [0.0, 160.0, 119.0], [0.0, 0.0, 1.0]])
    table_one_model.q_table[:] = 1.0  # the table calls every motion safe
    planner = SlamSafePlanner(
        spec, (0.0, 4.0), ACTIONS, 1.0, table_one_model, TableOneDiscretizer(), threshold=-0.2,
        covisibility=CovisibilityPredictor(spec, K, (320, 240)), min_overlap=20,
    )  # fmt: skip
    pose = np.zeros(3)  # facing the wall; the goal is to the left
    u, v = np.meshgrid(np.linspace(250, 310, 6), np.linspace(20, 100, 5))
    keypoints = np.column_stack([u.ravel(), v.ravel()])  # features only at the right edge of the view
    overlap = planner.predicted_overlap(pose, keypoints)
    decision = planner.act(np.zeros(14, dtype=np.float32), pose, keypoints)
    assert ACTIONS.turns_deg[decision.preferred] > 20 and overlap[decision.preferred] < 20
    assert not decision.safe and overlap[decision.action] >= 20
    assert decision.reason.startswith(f"unsafe: predicted ΔFOV {overlap[decision.preferred]} < 20")
    # Without the tracker's keypoints nothing is predicted and the path's turn is taken.
    assert planner.act(np.zeros(14, dtype=np.float32), pose).action == decision.preferred
