"""Exact switches of a SLAM-safe decision, the paper's planner, a robot blind to the truth, and reuse by code."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

from sb3_slamirl.envs import TableOneDiscretizer, make_env
from sb3_slamirl.envs.actions import ActionTable
from sb3_slamirl.envs.active_slam import OBSERVATION_NAMES
from sb3_slamirl.envs.covisibility import CovisibilityPredictor
from sb3_slamirl.envs.map_spec import MapSpec, Wall
from sb3_slamirl.errors import SettingsMismatchError
from sb3_slamirl.io import write_json
from sb3_slamirl.navigation import Referee, Robot, RobotBelief, drive
from sb3_slamirl.navigation.localisation import FloorPlanLocaliser
from sb3_slamirl.navigation.planners import RegularPlanner, SlamSafePlanner
from sb3_slamirl.navigation.run import (
    PLANNER_SAFETY,
    SAFETY_PARTS,
    Safety,
    check_reusable_run,
    decision_code,
    navigate,
)

TURNS = np.linspace(-27, 27, 37)
ACTIONS = ActionTable(np.repeat([1.0, -1.0], 37), np.tile(TURNS, 2))
K = np.array([[277.0, 0.0, 160.0], [0.0, 277.0, 120.0], [0.0, 0.0, 1.0]])
_LAST_DIRECTION, _LAST_TURN = OBSERVATION_NAMES.index("odom_direction"), OBSERVATION_NAMES.index("odom_turn")


class ConstantQ:
    """A model whose Q is the same value in every cell."""

    discretizer = TableOneDiscretizer()

    def __init__(self, value: float) -> None:
        self.value = value

    def q_values(self, states):
        return np.full((np.size(states), self.discretizer.n_actions), self.value)


class RandomQ:
    """A model with a fixed random table over Table 1's cells."""

    discretizer = TableOneDiscretizer()

    def __init__(self, seed: int) -> None:
        self.table = np.random.default_rng(seed).normal(size=(20, 40))

    def q_values(self, states):
        return self.table[np.asarray(states, dtype=int).reshape(-1)]


def _corridor() -> MapSpec:
    walls = [Wall((0, 0), (12, 0), "poster0"), Wall((12, 0), (12, 6), "poster1"), Wall((12, 6), (0, 6), "poster2")]
    walls.append(Wall((0, 6), (0, 0), "brick0"))
    walls.append(Wall((6, 0), (6, 3.5), "poster3"))
    return MapSpec("corridor", walls, (0.0, 12.0, 0.0, 6.0), starts={"S": (1.5, 1.5, 0.0)}, goals={"G": (10.5, 1.5)})


def _decisions(planner: SlamSafePlanner, seed: int, n: int = 25) -> list[int]:
    """``n`` decisions on a fixed stream of observations, poses and inlier keypoints (drawn from ``seed``)."""
    rng = np.random.default_rng(seed)
    pose = np.array([1.5, 1.5, 0.0])
    actions = []
    for _ in range(n):
        obs = np.zeros(14, dtype=np.float32)
        obs[0] = rng.uniform(0, 0.2)  # ΔFOV: Table 1's state
        obs[1] = rng.uniform(0, 0.5)
        obs[_LAST_DIRECTION] = rng.choice([-1.0, 1.0])
        obs[_LAST_TURN] = rng.choice(TURNS) / 30.0
        keypoints = rng.uniform([20, 20], [300, 220], size=(int(rng.integers(10, 80)), 2))
        action = planner.act(obs, pose, keypoints).action
        actions.append(action)
        # Drive on where the action predicts the robot goes, a little off, so decisions meet new poses.
        d, turn = ACTIONS.directions[action], np.radians(ACTIONS.turns_deg[action])
        heading = pose[2] + turn / 2
        pose = pose + np.array([d * np.cos(heading), d * np.sin(heading), turn]) + rng.normal(0, 0.05, 3)
        pose[:2] = np.clip(pose[:2], [0.6, 0.6], [11.4, 5.4])
    return actions


def _planner(spec: MapSpec, model, threshold, safety: Safety) -> SlamSafePlanner:
    planner = SlamSafePlanner(
        spec,
        spec.goals["G"],
        ACTIONS,
        1.0,
        model if safety.use_q else None,
        model.discretizer if safety.use_q else None,
        threshold if safety.use_q else None,
        covisibility=CovisibilityPredictor(spec, K, (320, 240)),
        min_overlap=safety.min_overlap,
        risk_weight=safety.risk_weight,
        max_turn_change=safety.max_turn_change,
        use_q=safety.use_q,
        look_ahead=safety.look_ahead,
        loop_memory=safety.loop_memory,
    )
    planner.plan(np.array(spec.starts["S"]))
    return planner


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_q_decides_as_a_model_whose_q_is_the_same_everywhere(seed):
    spec = _corridor()
    without_q = _planner(spec, None, None, Safety().without(("q",)))
    constant = _planner(spec, ConstantQ(0.7), 0.2, Safety(risk_weight=1.0))
    assert _decisions(without_q, seed) == _decisions(constant, seed)
    # ... and a model whose Q differs between cells decides otherwise: the comparison can tell.
    assert _decisions(_planner(spec, RandomQ(seed), 0.0, Safety()), seed) != _decisions(
        _planner(spec, None, None, Safety().without(("q",))), seed
    )


def test_no_q_needs_no_model_and_ranking_without_q_is_refused():
    spec = _corridor()
    planner = _planner(spec, None, None, Safety().without(("q",)))
    assert planner.model is None and planner.threshold is None
    with pytest.raises(RuntimeError, match="does not use Q"):
        planner.action_q(np.zeros(14, dtype=np.float32))
    with pytest.raises(ValueError, match="ranks by Q"):
        Safety(use_q=False, risk_weight=1.0)
    with pytest.raises(ValueError, match="needs a model"):
        SlamSafePlanner(spec, (10.5, 1.5), ACTIONS, 1.0, None, None, None)
    with pytest.raises(ValueError, match="unknown safety parts"):
        Safety().without(("q", "gravity"))


def test_each_switch_is_recorded_and_switching_a_part_off_changes_only_it():
    base = Safety()
    for part in SAFETY_PARTS:
        off = base.without((part,)).settings()
        changed = {k for k in off if off[k] != base.settings()[k]}
        expected = {
            "q": {"use_q", "risk_weight", "failure_model"},
            "failure_model": {"failure_model"},
            "turn_rule": {"max_turn_change"},
            "overlap_gate": {"min_overlap"},
            "risk_ranking": {"risk_weight"},
            "look_ahead": {"look_ahead"},
            "loop_memory": {"loop_memory"},
        }[part]
        assert changed == expected, part


def test_a_part_switched_off_takes_no_part():
    spec = _corridor()
    model = RandomQ(3)
    # No turn rule decides as a rule that allows every change (twice the largest turn).
    assert _decisions(_planner(spec, model, 0.0, Safety().without(("turn_rule",))), 4) == _decisions(
        _planner(spec, model, 0.0, Safety(max_turn_change=54.0)), 4
    )
    # No overlap gate decides as a gate that keeps nothing out.
    assert _decisions(_planner(spec, model, 0.0, Safety().without(("overlap_gate",))), 5) == _decisions(
        _planner(spec, model, 0.0, Safety(min_overlap=0)), 5
    )
    # Each of them is really there when on.
    for part in ("turn_rule", "overlap_gate", "look_ahead", "risk_ranking", "loop_memory"):
        on, off = (_planner(spec, model, 0.0, s) for s in (Safety(), Safety().without((part,))))
        assert _decisions(on, 6, 40) != _decisions(off, 6, 40), part


def test_the_paper_planner_takes_the_best_aligned_action_that_q_allows():
    spec = _corridor()
    model = RandomQ(7)
    paper = _planner(spec, model, 0.0, PLANNER_SAFETY["paper"])
    paper.replan_distance = np.inf  # the poses below jump about: keep one path for both
    # An independent follower on the same path: the regular planner's ranking.
    follower = RegularPlanner(spec, spec.goals["G"], ACTIONS, 1.0)
    follower.plan(np.array(spec.starts["S"]))
    rng = np.random.default_rng(0)
    columns = np.array([model.discretizer.action(a) for a in range(len(ACTIONS))])
    for _ in range(20):
        obs = np.zeros(14, dtype=np.float32)
        obs[0] = rng.uniform(0, 0.3)
        obs[_LAST_DIRECTION], obs[_LAST_TURN] = 1.0, rng.choice(TURNS) / 30.0
        pose = np.array([rng.uniform(1, 11), rng.uniform(1, 5), rng.uniform(-np.pi, np.pi)])
        follower.follower.bumps.clear()
        q = model.q_values(model.discretizer.state(obs))[0][columns]
        ranked = follower.follower.ranked(pose)
        allowed = [a for a in ranked if q[a] >= 0.0]
        expected = allowed[0] if allowed else ranked[np.argmax(q[ranked])]
        assert paper.act(obs, pose, None).action == expected
    assert paper.covisibility is not None  # it has a predictor here, yet no gate uses it
    assert paper.min_overlap is None and paper.max_turn_change is None and not paper.look_ahead


class HiddenTruth(gymnasium.Wrapper):
    """Poisons every ground-truth field of the env's infos: a robot that read one would meet NaNs."""

    TRUTH = ("pose_gt", "T_wc_gt", "start_pose_gt")

    def _hide(self, info):
        poisoned = {k: np.full_like(np.asarray(info[k], dtype=float), np.nan) for k in self.TRUTH if k in info}
        return {**info, **poisoned}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, {**self._hide(info), "start_pose_gt": info["start_pose_gt"]}  # drive records the true start

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._hide(info)


def _robot_run(env):
    spec = env.unwrapped.map_spec
    unwrapped = env.unwrapped
    planner = RegularPlanner(spec, spec.goals["G"], ActionTable.from_env(unwrapped), unwrapped.step_length)
    belief = RobotBelief("floorplan", FloorPlanLocaliser.from_env(unwrapped), unwrapped.placement_error)
    judge = Referee(spec.goals["G"], 0.5, 0.25, 20)
    run = drive(env, Robot(planner, belief), judge, seed=1, max_steps=3)
    env.close()
    return run


def test_a_robot_planner_never_reads_the_truth_and_starts_from_the_start_it_was_told():
    settings = {"width": 160, "height": 120, "frames_per_step": 2}
    options = {"actuation_noise": 0.05, "start_jitter": (0.3, 10.0), "placement_error": (0.05, 2.0)}
    plain = _robot_run(make_env("map1", settings, **options))
    hidden = _robot_run(HiddenTruth(make_env("map1", settings, **options)))
    assert plain.steps == hidden.steps >= 1
    assert np.isfinite(hidden.trajectory_belief).all()
    assert hidden.trajectory_belief == plain.trajectory_belief and hidden.trajectory_gt == plain.trajectory_gt
    # The told start is off the truth by the placement error, and the robot's first belief follows the told one.
    offset = np.hypot(*(plain.start_belief[:2] - plain.start_pose[:2]))
    assert 0.0 < offset < 0.3


def test_a_run_made_by_other_planner_code_is_refused_naming_both_versions(tmp_path):
    spec = _corridor()
    result = navigate(
        spec, "regular", seed=0, max_steps=1, env_kwargs={"width": 160, "height": 120, "frames_per_step": 1}
    ).to_dict()
    path = tmp_path / "run.json"
    code = decision_code("regular", "floorplan")
    assert result["code"] == code and result["settings"]["placement_error"] == [0.05, 2.0]
    check_reusable_run(path_written(path, result), spec.fingerprint(), {"width": 160}, "hint", code)  # the same code
    stale = {**result, "code": {**code, "planner": "0123456789ab"}}
    with pytest.raises(SettingsMismatchError, match=rf"code\.planner '0123456789ab' vs '{code['planner']}'.*hint"):
        check_reusable_run(path_written(path, stale), spec.fingerprint(), {"width": 160}, "hint", code)


def path_written(path, result):
    write_json(path, result)
    return path
