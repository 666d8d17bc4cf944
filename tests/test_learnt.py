"""The learnt safety model: cells of (state, action) pairs, the Q over them, and the planner that gates by it."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_slamirl.artifacts import threshold_from_transitions
from sb3_slamirl.data.collect import record_episode
from sb3_slamirl.data.dataset import TransitionDataset
from sb3_slamirl.envs import make_env
from sb3_slamirl.envs.actions import N_ACTIONS, N_TURNS, TURNS_DEG, ActionTable, predict_poses
from sb3_slamirl.envs.active_slam import OBSERVATION_NAMES
from sb3_slamirl.envs.covisibility import CovisibilityPredictor, OverlapObservation
from sb3_slamirl.envs.map_spec import MapSpec, Wall
from sb3_slamirl.envs.tabular import CellDiscretizer, with_overlap
from sb3_slamirl.learnt_model import learn_cell_model
from sb3_slamirl.navigation.planners import SlamSafePlanner
from sb3_slamirl.navigation.planners.slam_safe import PRICED_REMAINING_WEIGHT
from sb3_slamirl.policies import CellQ, FailureModel, NextTracked

LAST_DIRECTION, LAST_TURN = OBSERVATION_NAMES.index("odom_direction"), OBSERVATION_NAMES.index("odom_turn")
TRACKED = OBSERVATION_NAMES.index("tracked_points")


def _obs(last_direction=1.0, last_turn_deg=0.0, tracked=300):
    obs = np.zeros(14)
    obs[LAST_DIRECTION], obs[LAST_TURN], obs[TRACKED] = last_direction, last_turn_deg / 30.0, tracked / 600
    return obs


def test_a_cell_holds_the_change_of_turn_the_reversal_the_share_kept_and_the_tracked_points():
    cells = CellDiscretizer(inlier_edges=[100], turn_change_edges_deg=[10, 20], kept_edges=[0.4])
    assert cells.shape == (2, 2, 3, 2) and cells.n_cells == 24
    overlap = np.full(N_ACTIONS, 150)  # of 300 tracked: half kept
    overlap[N_TURNS + 18] = 30  # backward straight keeps a tenth
    got = cells.action_cells(with_overlap(_obs(last_turn_deg=-13.5, tracked=300), overlap))
    straight, left_27, back = 18, 36, N_TURNS + 18

    def cell(tracked, reversal, turn, kept):
        return ((tracked * 2 + reversal) * 3 + turn) * 2 + kept

    assert got[straight] == cell(1, 0, 1, 1)  # a change of 13.5°: the middle bin
    assert got[left_27] == cell(1, 0, 2, 1)  # 40.5°
    assert got[back] == cell(1, 1, 1, 0)  # reversed, and little kept
    # At rest (after the reset's glide) the last motion counts as a straight forward step; 150 of 50 tracked
    # is all of them.
    assert cells.action_cells(with_overlap(_obs(last_direction=0.0, tracked=50), overlap))[straight] == cell(0, 0, 0, 1)
    assert cells.cell_features().shape[0] == 24
    assert CellDiscretizer.from_dict(cells.to_dict()).to_dict() == cells.to_dict()
    with pytest.raises(ValueError, match="88 values"):
        cells.action_cells(np.zeros(14))
    with pytest.raises(ValueError, match="finite"):
        cells.action_cells(with_overlap(_obs(), np.full(N_ACTIONS, np.nan)))
    with pytest.raises(ValueError, match="increasing"):
        CellDiscretizer([100, 50], [10], [0.3])


def test_edges_are_quantiles_of_the_logged_data():
    rng = np.random.default_rng(0)
    n = 600
    obs = np.stack([_obs(1.0, rng.choice(TURNS_DEG), rng.integers(20, 400)) for _ in range(n)])
    actions = rng.integers(N_ACTIONS, size=n)
    tracked = np.round(obs[:, TRACKED] * 600)
    overlap = np.floor(rng.uniform(size=(n, N_ACTIONS)) * tracked[:, None])
    cells = CellDiscretizer.from_data(obs, actions, overlap)
    kept = overlap[np.arange(n), actions] / tracked
    np.testing.assert_allclose(cells.kept_edges, np.quantile(kept, (0.25, 0.5, 0.75)))
    change = np.abs(TURNS_DEG[actions % N_TURNS] - np.round(obs[:, LAST_TURN] * 30, 6))
    np.testing.assert_allclose(cells.turn_change_edges_deg, np.unique(np.quantile(change, np.arange(1, 6) / 6)))
    np.testing.assert_allclose(cells.inlier_edges, np.quantile(tracked, (0.1, 0.5)))


def test_a_motion_into_a_wall_is_predicted_to_end_where_the_bumper_stops_it():
    env = make_env("map1", {"width": 160, "height": 120, "frames_per_step": 1, "max_steps": 2})
    env.reset(seed=0)
    predictor = CovisibilityPredictor.from_env(env)
    actions = ActionTable.from_env(env)
    pose = np.array([1.0, 2.5, np.pi])  # 1 m in front of the west wall, facing it
    ends = predictor.ends(pose, actions, env.step_length)
    for action in (18, 0, 36, N_TURNS + 18):  # straight on, hard right, hard left, backward
        env._pose = pose.copy()
        direction, turn = env.decode_action(action)
        reach, _ = env._free_fraction(direction, env.step_length, np.radians(turn))
        np.testing.assert_allclose(ends[action], predict_poses(pose, actions, env.step_length, reach)[action])
    assert np.hypot(*(ends[18, :2] - pose[:2])) < 0.9  # straight on stops short of the wall
    np.testing.assert_allclose(ends[N_TURNS + 18, :2], [2.0, 2.5], atol=1e-9)  # backward drives its metre
    env.close()


class TwoCells:
    """Every state offers a safe cell (0) and a risky one (1), whatever the input."""

    n_cells, n_actions = 2, 2

    def action_cells(self, inputs):
        x = np.atleast_2d(np.asarray(inputs, dtype=float))
        out = np.tile([0, 1], (len(x), 1))
        return out[0] if np.ndim(inputs) == 1 else out

    def cell_features(self):
        return np.eye(2)

    def to_dict(self):
        return {}


def test_cell_q_learns_the_fixed_point_of_its_cells():
    # The safe cell pays -1 and goes on; the risky one pays -2 and fails into an absorbing state paying -10.
    n = 40
    actions = np.tile([0, 1], n // 2)
    failed = actions == 1
    rewards = np.where(failed, -2.0, -1.0)
    model = CellQ(TwoCells(), gamma=0.9)
    report = model.learn_offline(np.zeros((n, 1)), actions, np.zeros((n, 1)), failed, rewards, absorbing_reward=-10.0)
    q_safe = -1.0 / (1 - 0.9)  # the safe cell's own fixed point: it is the best next action
    assert model.q_table[0] == pytest.approx(q_safe, abs=1e-6)
    assert model.q_table[1] == pytest.approx(-2.0 + 0.9 * -10.0 / (1 - 0.9))
    assert report.filled_share == 0.0 and report.visited_share == 1.0
    assert model.predict(np.zeros(1), deterministic=True)[0] == 0
    with pytest.raises(ValueError, match="NaN"):
        model.learn_offline(np.zeros((2, 1)), [0, 1], np.zeros((2, 1)), [False, True], [np.nan, 0.0])


def test_cell_q_saves_and_loads_without_pickle_and_refuses_foreign_discretisers(tmp_path):
    cells = CellDiscretizer([100], [10, 20], [0.3])
    model = CellQ(cells, gamma=0.8, seed=3)
    model.q_table[:] = np.arange(cells.n_cells)
    loaded = CellQ.load(model.save(tmp_path / "m"))
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    assert loaded.gamma == 0.8 and loaded.discretizer.to_dict() == cells.to_dict()
    foreign = CellQ(TwoCells())
    with pytest.raises(ValueError, match="CellQ builds only"):
        CellQ.load(foreign.save(tmp_path / "foreign"))
    (tmp_path / "junk.npz").write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="not a CellQ model"):
        CellQ.load(tmp_path / "junk.npz")


@pytest.fixture(scope="module")
def logged():
    """Four random episodes on map1 with the tracker in the loop, as the collection logs them."""
    env = make_env("map1", {"width": 160, "height": 120, "frames_per_step": 2, "max_steps": 12})
    episodes = [record_episode(env, seed, "map1") for seed in range(4)]
    env.close()
    return TransitionDataset.from_episodes(episodes)


def test_the_collection_logs_each_actions_predicted_overlap_and_the_model_learns_from_it(logged):
    assert logged.predicted_overlap.shape == (len(logged), N_ACTIONS) and logged.predicted_overlap.max() > 0
    same = logged.episode[1:] == logged.episode[:-1]
    np.testing.assert_array_equal(logged.predicted_overlap[1:][same], logged.next_predicted_overlap[:-1][same])
    weights = np.array([0.1, -0.2, -0.5, 0.3, -0.8])
    model, report = learn_cell_model(logged, weights, gamma=0.9, failure="absorbing")
    assert np.all(np.isfinite(model.q_table)) and report.n_transitions == len(logged)
    choice = threshold_from_transitions(model, logged, model.discretizer)
    assert np.isfinite(choice.threshold) and choice.n_transitions == len(logged)
    with pytest.raises(ValueError, match="failure model"):
        learn_cell_model(logged, weights, gamma=0.9, failure="sometimes")


def test_overlap_observation_appends_the_sensor_to_the_observation():
    env = OverlapObservation(make_env("map1", {"width": 160, "height": 120, "frames_per_step": 1, "max_steps": 2}))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (88,) and env.observation_space.contains(obs)
    assert obs[14:].max() > 0  # after the glide the tracker holds inliers: some actions keep them
    env.close()


def test_the_learnt_planner_refuses_what_its_cells_rate_unsafe():
    spec = MapSpec("open", [Wall((0, 0), (10, 0), "poster0"), Wall((10, 0), (10, 10), "poster1")], (0, 10, 0, 10))
    cells = CellDiscretizer(inlier_edges=[100], turn_change_edges_deg=[15], kept_edges=[0.1])
    model = CellQ(cells)
    turn_bin = np.unravel_index(np.arange(cells.n_cells), cells.shape)[2]
    model.q_table[:] = np.where(turn_bin == 1, -5.0, 1.0)  # every change of turn over 15° is unsafe
    actions = ActionTable(np.repeat([1.0, -1.0], 37), np.tile(TURNS_DEG, 2))
    K = np.array([[277.0, 0.0, 160.0], [0.0, 277.0, 120.0], [0.0, 0.0, 1.0]])
    planner = SlamSafePlanner(
        spec, (2.0, 8.0), actions, 1.0, model, cells, 0.0, covisibility=CovisibilityPredictor(spec, K, (320, 240)),
        min_overlap=None, max_turn_change=None, risk_weight=0.0,
    )  # fmt: skip
    obs = _obs(last_direction=1.0, last_turn_deg=-13.5)
    keypoints = np.random.default_rng(0).uniform([20, 20], [300, 220], size=(60, 2))
    decision = planner.act(obs, np.array([5.0, 2.0, np.radians(60.0)]), keypoints)
    # The path asks for a hard left turn; the learnt Q allows at most 15° from the last step's -13.5°.
    assert actions.turns_deg[decision.preferred] > 1.5 and not decision.safe
    assert abs(actions.turns_deg[decision.action] + 13.5) <= 15.0
    assert decision.reason.startswith("unsafe: Q=")
    with pytest.raises(ValueError, match="covisibility predictor"):
        SlamSafePlanner(spec, (2.0, 8.0), actions, 1.0, model, cells, 0.0)


def test_the_failure_model_learns_which_pairs_lose_the_tracker_and_saves_beside_the_q(tmp_path):
    cells = CellDiscretizer(inlier_edges=[100], turn_change_edges_deg=[10, 20], kept_edges=[0.4])
    rng = np.random.default_rng(0)
    n = 3000
    tracked, kept = rng.integers(20, 400, n), rng.uniform(0, 1, n)
    features = np.column_stack([tracked, rng.integers(0, 2, n), rng.uniform(0, 54, n), kept, tracked * kept])
    # Loss likelier with a larger change of turn and a smaller share kept, as on the tracker.
    logit = -5.0 + 0.12 * features[:, 2] - 3.0 * features[:, 3]
    failed = rng.random(n) < 1.0 / (1.0 + np.exp(-logit))
    failure = FailureModel.fit(features, failed).with_step_risk(features.reshape(60, 50, 5))
    assert failure.step_risk < failed.mean()  # the safest of 50 actions is safer than the average one
    # Where every state has an action rated all but safe, 60 states cannot price a step below 1 in 60.
    no_turn_change = features.reshape(60, 50, 5) * [1, 1, 0, 1, 1]
    assert FailureModel.fit(features, failed).with_step_risk(no_turn_change).step_risk == 1 / 60
    changes = np.array([0.0, 15.0, 30.0, 45.0])
    p = failure.probabilities(np.array([[200, 0, change, 0.8, 160] for change in changes]))
    truth = 1.0 / (1.0 + np.exp(5.0 - 0.12 * changes + 3.0 * 0.8))
    assert np.all(np.diff(p) > 0)
    np.testing.assert_allclose(p, truth, atol=0.03)
    little, most = failure.probabilities(np.array([[200, 0, 10.0, 0.1, 20], [200, 0, 10.0, 0.9, 180]]))
    assert little > most

    model = CellQ(cells, 0.9, failure=failure)
    model.q_table[:] = rng.normal(size=cells.n_cells)
    inputs = with_overlap(np.stack([_obs(last_turn_deg=0.0), _obs(last_turn_deg=27.0)]), np.full((2, N_ACTIONS), 150))
    loaded = CellQ.load(model.save(tmp_path / "learnt"))
    np.testing.assert_allclose(loaded.failure_probabilities(inputs), model.failure_probabilities(inputs))
    straight, right_27 = 18, 0  # from a straight step, turning 27° changes the turn most
    assert loaded.failure_probabilities(inputs)[0, right_27] > loaded.failure_probabilities(inputs)[0, straight]
    np.testing.assert_array_equal(loaded.failure.coef, failure.coef)

    with pytest.raises(ValueError, match="failing and surviving"):
        FailureModel.fit(features, np.zeros(n, dtype=bool))
    with pytest.raises(ValueError, match="non-finite"):
        FailureModel.fit(np.where(np.arange(n)[:, None] == 3, np.nan, features), failed)
    with pytest.raises(ValueError, match="step_risk"):
        FailureModel.from_arrays({**failure.to_arrays(), "failure_step_risk": np.array(np.nan)})
    with pytest.raises(ValueError, match="do not fit"):
        failure.probabilities(np.zeros((3, 4)))
    with pytest.raises(RuntimeError, match="no failure model"):
        CellQ(cells).failure_probabilities(inputs)


def test_next_tracked_draws_the_logged_tracked_points_after_a_step_by_the_count_kept(tmp_path):
    # Steps keeping 0-9 inliers were followed by 0..90 tracked, steps keeping 100-109 by 200..290, 10 each.
    kept = np.concatenate([np.arange(10), 100 + np.arange(10)])
    after = np.concatenate([10.0 * np.arange(10), 200 + 10.0 * np.arange(10)])
    next_tracked = NextTracked.fit(kept, after, bins=2, levels=(0.25, 0.75))
    np.testing.assert_array_equal(next_tracked.edges, [np.quantile(kept, 0.5)])
    np.testing.assert_allclose(next_tracked.draws(np.array([3, 105])), [[22.5, 67.5], [222.5, 267.5]])
    assert next_tracked.draws(np.zeros((2, 3))).shape == (2, 3, 2)
    # Most steps keeping none: the quantile edges tie at 0, and no bin is left empty.
    ties = NextTracked.fit(np.r_[np.zeros(15), 1.0 + np.arange(5)], np.arange(20.0), bins=4, levels=(0.5,))
    np.testing.assert_array_equal(ties.edges, [0.25])  # the quantiles 0, 0 and 0.25: the bin below 0 is merged
    np.testing.assert_allclose(ties.draws(np.array([0, 3])), [[7.0], [17.0]])
    with pytest.raises(ValueError, match="need N finite counts kept"):
        NextTracked.fit(kept, after[:-1])
    with pytest.raises(ValueError, match="increasing"):
        NextTracked([5.0, 5.0], np.zeros((3, 2)))
    # It saves with the failure model and the Q, and a failure model without it loads as before.
    features = np.column_stack([np.full(40, 100), np.zeros(40), np.arange(40.0), np.full(40, 0.5), np.full(40, 50)])
    failure = FailureModel.fit(features, np.arange(40) > 30).with_step_risk(features.reshape(4, 10, 5))
    assert "failure_next_tracked_edges" not in failure.to_arrays()
    failure.next_tracked = next_tracked
    cells = CellDiscretizer(inlier_edges=[100], turn_change_edges_deg=[10], kept_edges=[0.4])
    loaded = CellQ.load(CellQ(cells, failure=failure).save(tmp_path / "learnt")).failure.next_tracked
    np.testing.assert_array_equal(loaded.quantiles, next_tracked.quantiles)
    failure.next_tracked = None
    assert FailureModel.from_arrays(failure.to_arrays()).next_tracked is None


def _priced_planner(seed: int, label) -> SlamSafePlanner:
    """The learnt planner on an open corner with a Q of zeros (it allows every action) and a failure model fitted to
    2,000 random pairs of features, failed where ``label(features, rng)``."""
    spec = MapSpec("open", [Wall((0, 0), (10, 0), "poster0"), Wall((10, 0), (10, 10), "poster1")], (0, 10, 0, 10))
    cells = CellDiscretizer(inlier_edges=[100], turn_change_edges_deg=[15], kept_edges=[0.1])
    rng = np.random.default_rng(seed)
    tracked, kept = rng.integers(1, 400, 2000), rng.uniform(0, 1, 2000)
    features = np.column_stack([tracked, rng.integers(0, 2, 2000), rng.uniform(0, 54, 2000), kept, tracked * kept])
    failure = FailureModel.fit(features, label(features, rng)).with_step_risk(features.reshape(40, 50, 5))
    actions = ActionTable(np.repeat([1.0, -1.0], 37), np.tile(TURNS_DEG, 2))
    K = np.array([[277.0, 0.0, 160.0], [0.0, 277.0, 120.0], [0.0, 0.0, 1.0]])
    return SlamSafePlanner(
        spec, (2.0, 8.0), actions, 1.0, CellQ(cells, failure=failure), cells, -1.0,
        covisibility=CovisibilityPredictor(spec, K, (320, 240)),
        min_overlap=None, max_turn_change=None, risk_weight=0.0,
    )  # fmt: skip


def test_the_look_ahead_prices_later_steps_at_the_tracked_points_a_step_leaves():
    # A failure model that knows only the tracked points: a frame with fewer than 40 loses the tracker.
    planner = _priced_planner(2, lambda features, _: features[:, 0] < 40)
    failure, actions = planner.failure, planner.actions
    obs, overlap = _obs(tracked=200), np.where(np.arange(len(actions)) % 2 == 0, 10, 150)
    persisting = planner.next_loss(obs, overlap, None)
    assert persisting.max() < 0.05  # 200 tracked now: every second step looks safe
    # After a step keeping fewer than 30, the next frame tracked 5 or 100, equally often; after more, 300.
    failure.next_tracked = NextTracked(np.array([30.0]), np.array([[5.0, 100.0], [300.0, 300.0]]))
    drawn = planner.next_loss(obs, overlap, None)
    few = np.arange(len(actions)) % 2 == 0
    np.testing.assert_allclose(drawn[~few], persisting[~few], atol=0.02)
    assert drawn[few].min() > 0.4 and drawn[few].max() < 0.6  # half the draws lose the tracker


def test_the_learnt_planner_prices_what_its_failure_model_predicts_loses_the_tracker():
    # A failure model that knows only the change of turn: every change over 15° loses the tracker.
    planner = _priced_planner(1, lambda features, rng: (features[:, 2] > 15.0) & (rng.random(2000) < 0.9))
    spec, model, cells, actions = planner.map_spec, planner.model, planner.discretizer, planner.actions
    obs = _obs(last_direction=1.0, last_turn_deg=-13.5)
    keypoints = np.random.default_rng(0).uniform([20, 20], [300, 220], size=(60, 2))
    pose = np.array([5.0, 2.0, np.radians(60.0)])
    decision = planner.act(obs, pose, keypoints)
    loss = planner.loss_probability(obs, planner.predicted_overlap(pose, keypoints))
    # The path asks for a hard left turn: allowed by Q, but a loss would forfeit the whole route.
    assert actions.turns_deg[decision.preferred] > 1.5 and decision.safe
    assert decision.action != decision.preferred and loss[decision.action] < loss[decision.preferred] / 2
    assert "less likely to lose the tracker" in decision.reason, decision.reason
    assert planner.settings()["failure_model"]
    # Its look-ahead prices the path still to go as it prices each step (PRICED_REMAINING_WEIGHT).
    weights = []
    costs = planner.follower.costs
    planner.follower.costs = lambda *args: weights.append(args[4:]) or costs(*args)
    planner.act(obs, pose, keypoints)
    assert (PRICED_REMAINING_WEIGHT,) in weights
    planner.follower.costs = costs
    # The look-ahead's second steps are priced in the states the first lead to: after a forward step, a
    # forward step whose turn changes it by over 15° is the risky one.
    later = planner.next_loss(obs, planner.predicted_overlap(pose, keypoints), None)
    forward = actions.directions > 0
    sharp = np.abs(actions.turns_deg[:, None] - actions.turns_deg[None, :]) > 15.0
    pairs = forward[:, None] & forward[None, :]
    assert later.shape == (len(actions),) * 2 and later[pairs & ~sharp].max() < later[pairs & sharp].min()
    # A plan whose every continuation after the chosen motion loses the tracker is priced out of it.
    doomed = SlamSafePlanner(
        spec, (2.0, 8.0), actions, 1.0, model, cells, -1.0, covisibility=planner.covisibility,
        min_overlap=None, max_turn_change=None, risk_weight=0.0,
    )  # fmt: skip
    after_chosen = np.broadcast_to(np.arange(len(actions))[:, None] == decision.action, later.shape)
    doomed.next_loss = lambda *_: after_chosen.astype(float)
    assert doomed.act(obs, pose, keypoints).action != decision.action
    without = SlamSafePlanner(
        spec, (2.0, 8.0), actions, 1.0, CellQ(cells), cells, -1.0, covisibility=planner.covisibility,
        min_overlap=None, max_turn_change=None, risk_weight=0.0,
    )  # fmt: skip
    assert without.act(obs, pose, keypoints).action == decision.preferred  # the same Q without it follows the path
