"""``slamirl navigate``: one refereed goal-navigation run with the regular, a SLAM-safe or the oracle planner.

A run is three parts that each read on their own:

- the **robot** (:mod:`sb3_slamirl.navigation.robot`): a planner (:func:`build_planner`) and the belief it
  plans on, started from the start the robot was told, which is off the truth by :data:`PLACEMENT_ERROR`;
- the **referee** (:mod:`sb3_slamirl.navigation.referee`): judges every step from the ground truth;
- :func:`drive`: the loop between them, and :func:`navigate`, which builds the three and scores the run.

The robot starts near the map's named start (moved by up to :data:`START_JITTER` by the run's seed, so that
runs differ), plans a global path on the floor plan and follows it on its own pose estimate. The SLAM-safe
planners gate every action by a learnt model's Q and by rules beside it (:class:`Safety` says which parts
are on): ``rl`` the expert's Q, ``irl`` the IRL agent's, ``irl-rich`` the IRL reward over a richer state
(:mod:`sb3_slamirl.rich_model`); ``paper`` is the paper's planner (the IRL agent's Q gate alone, with a detour
to the best-aligned safe action); ``rules`` is the rules without any Q; ``learnt`` is the IRL reward's Q over
what predicts tracker loss (:mod:`sb3_slamirl.learnt_model`) with no hand rule. The ``oracle`` planner is Table 3's
upper bound, not a robot's planner: it drives on the true pose and simulates its candidate motions on env
snapshots (:class:`~sb3_slamirl.navigation.planners.OraclePlanner`).

A run that could not start is ``SLAM never initialised`` (the env's reset found too little to initialise
the tracker on; no step is taken and the final distance is measured from the start). With
``end_on_slam_loss=False`` a lost tracker does not end the run: the robot drives on, on odometry, and
``slam_lost_step`` records when tracking was lost; with the regular planner that measures the drift floor
of its route (docs/navigation.md).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from sb3_slamirl.artifacts import DEFAULT_DATA, collection_config, load_model, load_threshold
from sb3_slamirl.envs import TableOneDiscretizer, load_map_spec, make_env
from sb3_slamirl.envs.actions import ActionTable
from sb3_slamirl.envs.covisibility import CovisibilityPredictor
from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.episodes import cached_model
from sb3_slamirl.errors import SettingsMismatchError, TrackerInitError, settings_mismatch
from sb3_slamirl.io import read_json, write_json
from sb3_slamirl.navigation.localisation import FloorPlanLocaliser
from sb3_slamirl.navigation.planners import (
    ARRIVAL_RADIUS,
    MAX_TURN_CHANGE_DEG,
    MIN_OVERLAP,
    RISK_WEIGHT,
    OraclePlanner,
    RegularPlanner,
    SlamSafePlanner,
)
from sb3_slamirl.navigation.referee import Referee
from sb3_slamirl.navigation.robot import POSE_SOURCES, Robot, RobotBelief, TruthBelief, sense
from sb3_slamirl.provenance import code_fingerprint, cpu_model, process_git_state

PLANNERS = ("regular", "paper", "rl", "irl", "irl-rich", "rules", "learnt", "oracle")
"""Every planner. ``paper``, ``rl``, ``irl``, ``irl-rich`` and ``learnt`` gate by a learnt model's Q
(:data:`MODEL_OF`)."""
MODEL_OF = {"paper": "irl", "rl": "rl", "irl": "irl", "irl-rich": "irl-rich", "learnt": "learnt"}
"""The learnt model each Q-gated planner uses, as :func:`~sb3_slamirl.artifacts.load_model` names it."""
START_JITTER = (0.3, 10.0)
"""(metres, degrees): run ``k`` starts from the named start moved by up to this much in x, y and heading,
drawn from its seed: the start the robot is told."""
PLACEMENT_ERROR = (0.05, 2.0)
"""σ (metres, degrees) of where the robot truly stands against the start it is told: a robot put down at a
marked spot knows it to a few centimetres and degrees. Drawn from the run's seed; the floor-plan localiser's
start prior has this spread."""
CAMERA_SETTINGS = ("width", "height", "frames_per_step")
"""Env settings taken from the collection's ``config.json``, so that Q meets the ΔFOV statistics it was learnt on."""
SAFETY_PARTS = ("q", "failure_model", "turn_rule", "overlap_gate", "risk_ranking", "look_ahead", "loop_memory")
"""The parts of a SLAM-safe decision that :meth:`Safety.without` switches off (``slamirl navigate --no-...``)."""


@dataclass(frozen=True)
class Safety:
    """Which parts of a SLAM-safe decision are on, and their constants. Off means it takes no part.

    :param use_q: Q gates the actions, ranks them and gates the look-ahead's later steps.
    :param min_overlap: the overlap gate's fewest predicted features kept (:data:`MIN_OVERLAP`); None: off.
    :param max_turn_change: the turn rule's largest change of turn between steps, degrees
        (:data:`MAX_TURN_CHANGE_DEG`); None: off.
    :param risk_weight: metres of path Q's ranking of the safe actions may cost (:data:`RISK_WEIGHT`); 0: off.
        Ranking is Q's, so it must be 0 without Q.
    :param look_ahead: plan the detour over steps that are all safe; False: the paper's best-aligned safe action.
    :param loop_memory: penalise repeating a move from a pose left before.
    :param failure_model: the model's failure model, where it has one (:class:`~sb3_slamirl.policies.CellQ`'s
        ``failure``), prices each action's predicted loss probability; False: it takes no part.
    """

    use_q: bool = True
    min_overlap: int | None = MIN_OVERLAP
    max_turn_change: float | None = MAX_TURN_CHANGE_DEG
    risk_weight: float = RISK_WEIGHT
    look_ahead: bool = True
    loop_memory: bool = True
    failure_model: bool = True

    def __post_init__(self) -> None:
        if not self.use_q and self.risk_weight != 0:
            raise ValueError(f"risk_weight {self.risk_weight} ranks by Q, which use_q=False leaves out: use 0")

    def without(self, parts: tuple[str, ...] | list[str]) -> Safety:
        """This configuration with ``parts`` (of :data:`SAFETY_PARTS`) switched off.

        :param parts: e.g. ``("q", "turn_rule")``.
        :raises ValueError: an unknown part.
        """
        unknown = [p for p in parts if p not in SAFETY_PARTS]
        if unknown:
            raise ValueError(f"unknown safety parts {unknown}; valid choices: {list(SAFETY_PARTS)}")
        off = {
            "q": {"use_q": False, "risk_weight": 0.0, "failure_model": False},
            "failure_model": {"failure_model": False},
            "turn_rule": {"max_turn_change": None},
            "overlap_gate": {"min_overlap": None},
            "risk_ranking": {"risk_weight": 0.0},
            "look_ahead": {"look_ahead": False},
            "loop_memory": {"loop_memory": False},
        }
        changes: dict[str, Any] = {}
        for part in parts:
            changes.update(off[part])
        return replace(self, **changes)

    def settings(self) -> dict[str, Any]:
        """What a run records of it."""
        return asdict(self)


PLANNER_SAFETY: dict[str, Safety] = {
    "paper": Safety(min_overlap=None, max_turn_change=None, risk_weight=0.0, look_ahead=False, loop_memory=False),
    "rl": Safety(),
    "irl": Safety(),
    "irl-rich": Safety(),
    "rules": Safety().without(("q",)),
    "learnt": Safety().without(("turn_rule", "overlap_gate", "risk_ranking")),
}
"""Each SLAM-safe planner's default :class:`Safety`: the paper's planner has the Q gate alone; ``rules`` has no Q;
``learnt`` has no hand rule: its model (:mod:`sb3_slamirl.learnt_model`) decides alone, its Q gating the first
step and the safe look-ahead, its failure model pricing every step's loss probability."""


@dataclass
class NavigationResult:
    """The outcome of one navigation run.

    :param map_name: the map.
    :param planner: one of :data:`PLANNERS`.
    :param seed: the env's reset seed (start jitter, placement error and actuation noise).
    :param success: whether the robot truly reached the goal before SLAM was lost.
    :param reason: why the run ended (:mod:`sb3_slamirl.navigation.referee`, and ``SLAM never initialised``).
    :param steps: MDP steps taken.
    :param goal: goal position ``(x, y)``.
    :param final_distance_m: true distance to the goal at the end.
    :param path_length_m: length of the first global path.
    :param n_unsafe: steps where the planner refused the path-following action.
    :param n_replans: global paths planned after the first.
    :param threshold: the Q threshold used (None for a planner without Q).
    :param pose_source: what the robot drove on (:data:`~sb3_slamirl.navigation.robot.POSE_SOURCES`).
    :param wall_time_s: wall-clock seconds of the run, reset included.
    :param trajectory_gt: true ``(x, y)`` after reset and after every step (for measuring and plots).
    :param trajectory_belief: the planner's ``(x, y)`` estimate at the same times.
    :param start_pose: the true ``(x, y, yaw_rad)`` the run started from, before the initialisation glide.
    :param n_simulations: steps the oracle simulated (0 for the other planners).
    :param decision_time_s: wall-clock seconds spent choosing actions (the planner's own cost).
    :param map_fingerprint: :meth:`MapSpec.fingerprint` of the map the run drove on.
    :param settings: what else decides the run besides map, planner and seed (:func:`run_settings`, the
        planner's :class:`Safety`, the model's fingerprint).
    :param slam_lost_step: the step after which the tracker first reported LOST; None if it never did.
    :param start_belief: the ``(x, y, yaw_rad)`` the robot was told it starts at.
    :param label: the run's name in a table, e.g. a ladder row (default: the planner).
    :param code: fingerprints of the code that decided the run (:func:`decision_code`).
    :param made_by: the commit and the CPU the run was made with, for the report's provenance.
    """

    map_name: str
    planner: str
    seed: int
    success: bool
    reason: str
    steps: int
    goal: tuple[float, float]
    final_distance_m: float
    path_length_m: float
    n_unsafe: int
    n_replans: int
    threshold: float | None
    pose_source: str
    wall_time_s: float
    trajectory_gt: list[tuple[float, float]] = field(default_factory=list)
    trajectory_belief: list[tuple[float, float]] = field(default_factory=list)
    start_pose: tuple[float, float, float] | None = None
    n_simulations: int = 0
    decision_time_s: float = 0.0
    map_fingerprint: str = ""
    settings: dict[str, Any] = field(default_factory=dict)
    slam_lost_step: int | None = None
    start_belief: tuple[float, float, float] | None = None
    label: str = ""
    code: dict[str, str] = field(default_factory=dict)
    made_by: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict."""
        return asdict(self)


_ENV_CODE = ("world", "maps", "map_spec", "textures", "actions", "active_slam")
_LOOP_CODE = ("follower", "path", "planners.regular", "robot", "referee", "run")
_PLANNER_CODE = {"regular": (), "oracle": ("planners.oracle",)}
"""Beyond the loop, the code of each planner; a SLAM-safe one's (:data:`_SLAM_SAFE_CODE`) also predicts
overlap and reads its models' discretisers."""
_SLAM_SAFE_CODE = ("planners.slam_safe", "sb3_slamirl.envs.covisibility", "sb3_slamirl.envs.tabular")


def _sources(*modules: str) -> list[str]:
    return [importlib.import_module(name).__file__ for name in modules]


def decision_code(planner: str, pose_source: str) -> dict[str, str]:
    """Fingerprints (:func:`~sb3_slamirl.provenance.code_fingerprint`) of the code that decides a run of
    ``planner``: the env and tracker, the planner with the loop and referee, and the localiser where it runs.

    :param planner: one of :data:`PLANNERS`.
    :param pose_source: the run's pose source (the localiser's code counts only for ``floorplan``).
    """
    return dict(_decision_code(planner, planner != "oracle" and pose_source == "floorplan"))


@functools.cache  # the code does not change while a process runs: parse it once
def _decision_code(planner: str, localised: bool) -> tuple[tuple[str, str], ...]:
    nav = "sb3_slamirl.navigation."
    kind = tuple(m if m.startswith("sb3_slamirl.") else nav + m for m in _PLANNER_CODE.get(planner, _SLAM_SAFE_CODE))
    tracker = Path(importlib.import_module("sb3_slamirl.slam").__file__).parent
    code = {
        "env": code_fingerprint(_sources(*(f"sb3_slamirl.envs.{m}" for m in _ENV_CODE), "sb3_slamirl.features")),
        "tracker": code_fingerprint(sorted(tracker.glob("*.py"))),
        "planner": code_fingerprint(_sources(*(nav + m for m in _LOOP_CODE), *kind)),
    }
    if localised:
        code["localiser"] = code_fingerprint(_sources(nav + "localisation"))
    return tuple(code.items())


def model_fingerprint(model: Any) -> str | None:
    """A 12-hex fingerprint of a tabular model's Q table and discretiser (None for a model without a table).

    :param model: the planner's model.
    """
    table = getattr(model, "q_table", None)
    if table is None:
        return None
    digest = hashlib.sha256(np.ascontiguousarray(table, dtype=np.float64).tobytes())
    digest.update(repr(getattr(model, "discretizer", None)).encode())
    failure = getattr(model, "failure", None)
    if failure is not None:  # the failure model decides beside the table
        for value in failure.to_arrays().values():
            digest.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())
    return digest.hexdigest()[:12]


def collection_env_settings(data_dir: str | Path | None = None) -> dict[str, Any]:
    """The :data:`CAMERA_SETTINGS` of the collection the models were learnt from ({} when it has none).

    :param data_dir: ``slamirl collect``'s folder; None uses :data:`DEFAULT_DATA`.
    """
    config = collection_config(data_dir if data_dir is not None else DEFAULT_DATA)
    return {k: v for k, v in config.items() if k in CAMERA_SETTINGS}


def build_planner(
    planner: str,
    spec: MapSpec,
    goal_xy: tuple[float, float],
    env: Any,
    arrival_radius: float,
    goal_radius: float,
    model: Any = None,
    threshold: float | None = None,
    safety: Safety | None = None,
    oracle_reuse: bool = True,
) -> RegularPlanner:
    """The planner ``planner`` for one run on ``env``.

    :param planner: one of :data:`PLANNERS`.
    :param spec: the floor plan.
    :param goal_xy: the goal.
    :param env: the unwrapped env (its actions, step length, camera; the oracle steps it).
    :param arrival_radius: a robot stops this close to the goal by its estimate.
    :param goal_radius: the success radius (the oracle, on the truth, aims for it).
    :param model: a Q-gated planner's model (with ``discretizer``), when its :class:`Safety` uses Q.
    :param threshold: its Q threshold.
    :param safety: a SLAM-safe planner's parts; None: :data:`PLANNER_SAFETY`'s.
    :param oracle_reuse: see :class:`~sb3_slamirl.navigation.planners.OraclePlanner`'s ``reuse``.
    """
    actions = ActionTable.from_env(env)
    step_length = float(env.step_length)
    if planner == "regular":
        return RegularPlanner(spec, goal_xy, actions, step_length, arrival_radius=arrival_radius)
    if planner == "oracle":
        return OraclePlanner(spec, goal_xy, actions, step_length, env, goal_radius=goal_radius, reuse=oracle_reuse)
    safety = PLANNER_SAFETY[planner] if safety is None else safety
    # The model's own states: its ΔFOV bins may be fitted to its data, or its state richer than Table 1.
    discretizer = (getattr(model, "discretizer", None) or env.tabular_discretizer) if safety.use_q else None
    reads_overlap = hasattr(discretizer, "action_cells")  # a Q over state-action cells
    needs_overlap = safety.min_overlap is not None or (safety.use_q and (safety.look_ahead or reads_overlap))
    return SlamSafePlanner(
        spec,
        goal_xy,
        actions,
        step_length,
        model if safety.use_q else None,
        discretizer,
        threshold if safety.use_q else None,
        name=planner,
        covisibility=CovisibilityPredictor.from_env(env, spec) if needs_overlap else None,
        arrival_radius=arrival_radius,
        min_overlap=safety.min_overlap,
        risk_weight=safety.risk_weight,
        max_turn_change=safety.max_turn_change,
        use_q=safety.use_q,
        look_ahead=safety.look_ahead,
        loop_memory=safety.loop_memory,
        failure_model=safety.failure_model,
    )


@dataclass
class Drive:
    """What :func:`drive` saw of one run.

    :param reason: how it ended.
    :param steps: steps taken.
    :param n_unsafe: decisions that refused the path-following action.
    :param trajectory_gt: true ``(x, y)`` after the reset and every step.
    :param trajectory_belief: the robot's ``(x, y)`` at the same times.
    :param slam_lost_step: the step after which the tracker first reported LOST, or None.
    :param decision_time_s: seconds spent deciding.
    :param start_pose: the true start, before the glide (None when the reset failed).
    :param start_belief: the start the robot was told (None when the reset failed).
    :param path_length_m: length of the robot's first global path, from its told start (None when the reset failed).
    """

    reason: str
    steps: int = 0
    n_unsafe: int = 0
    trajectory_gt: list[tuple[float, float]] = field(default_factory=list)
    trajectory_belief: list[tuple[float, float]] = field(default_factory=list)
    slam_lost_step: int | None = None
    decision_time_s: float = 0.0
    start_pose: np.ndarray | None = None
    start_belief: np.ndarray | None = None
    path_length_m: float | None = None


def drive(env: Any, robot: Robot, judge: Referee, seed: int, max_steps: int, recorder: Any = None) -> Drive:
    """Reset ``env`` and run ``robot`` on it until ``judge`` ends the run or ``max_steps`` run out.

    The robot gets only :func:`~sb3_slamirl.navigation.robot.sense`'s sensors and the start it was told
    (``info["start_pose"]``); the referee alone reads the truth (``env.unwrapped.pose_gt``).

    :param env: the env (reset here with ``seed``).
    :param robot: the planner and its belief.
    :param judge: the run's referee.
    :param seed: the reset seed.
    :param max_steps: step cap.
    :param recorder: a :class:`~sb3_slamirl.recording.Recorder` for the path and decisions, or None.
    """
    unwrapped = env.unwrapped
    try:
        obs, info = env.reset(seed=seed)
    except TrackerInitError:  # the tracker found too little to initialise on: no step is taken
        return Drive(reason="SLAM never initialised")
    told = np.asarray(info["start_pose"], dtype=float)
    run = Drive(reason="step cap", start_pose=np.asarray(info["start_pose_gt"], dtype=float), start_belief=told)
    belief = robot.start(told, sense(env, obs))
    run.path_length_m = float(robot.planner.path.length)
    run.trajectory_gt.append(tuple(unwrapped.pose_gt[:2]))
    run.trajectory_belief.append(tuple(belief[:2]))
    if recorder is not None:
        recorder.log_path(robot.planner.path.points)
    planner, replans_logged = robot.planner, 0
    # The oracle takes its action from the outcome it simulated, where it has one: the same step.
    step = planner.step if isinstance(planner, OraclePlanner) else env.step
    while run.steps < max_steps:
        tic = time.perf_counter()
        decision = robot.decide(sense(env, obs))
        run.decision_time_s += time.perf_counter() - tic
        if recorder is not None:
            if planner.n_replans > replans_logged:
                recorder.log_path(planner.path.points)
                replans_logged = planner.n_replans
            recorder.log_decision(run.steps + 1, belief[:2], decision.safe, decision.reason, decision.q_value)
        run.n_unsafe += int(not decision.safe)
        obs, _, terminated, _, _ = step(decision.action)
        run.steps += 1
        belief = robot.update(sense(env, obs))
        truth = unwrapped.pose_gt
        run.trajectory_gt.append(tuple(truth[:2]))
        run.trajectory_belief.append(tuple(belief[:2]))
        verdict = judge.judge(run.steps, truth, belief, bool(terminated))
        run.slam_lost_step = judge.slam_lost_step
        if verdict is not None:
            run.reason = verdict
            break
    return run


def navigate(
    map_name: str | MapSpec | Path,
    planner: str = "regular",
    seed: int = 0,
    model: Any = None,
    threshold: float | None = None,
    data_dir: str | Path | None = None,
    goal: str = "G",
    start: str = "S",
    goal_radius: float = 0.5,
    arrival_radius: float = ARRIVAL_RADIUS,
    max_steps: int | None = None,
    patience: int = 20,
    pose_source: str = "floorplan",
    actuation_noise: float = 0.05,
    record: str | Path | None = None,
    env_kwargs: dict[str, Any] | None = None,
    start_jitter: tuple[float, float] = START_JITTER,
    placement_error: tuple[float, float] = PLACEMENT_ERROR,
    oracle_reuse: bool = True,
    safety: Safety | None = None,
    end_on_slam_loss: bool = True,
    label: str | None = None,
) -> NavigationResult:
    """Run one navigation from ``start`` to ``goal`` and referee it with ground truth.

    :param map_name: ``map1`` to ``map4``, another map the env knows, a ``MapSpec`` or the path of a
        ``.json`` / ``.py`` map file (:func:`sb3_slamirl.envs.maps.load_map_spec`).
    :param planner: one of :data:`PLANNERS`.
    :param seed: the env's reset seed (start jitter, placement error and actuation noise).
    :param model: a Q-gated planner's model or a path to it; None loads
        :func:`sb3_slamirl.artifacts.default_model_path` of :data:`MODEL_OF`'s model.
    :param threshold: the Q threshold; None chooses it on the training transitions.
    :param data_dir: ``slamirl collect``'s folder: the transitions the threshold is chosen on and the
        env settings (image size, frames per step) the models were learnt with; None uses :data:`DEFAULT_DATA`.
    :param goal: a named goal of the map.
    :param start: a named start of the map.
    :param goal_radius: success radius, metres.
    :param arrival_radius: the robot stops when its estimate is this close to the goal, metres (at
        most ``goal_radius``; the oracle, driving on the truth, aims for ``goal_radius``).
    :param max_steps: step cap; None gives three times the path length in steps, plus 20.
    :param patience: steps without getting 0.25 m closer (by the estimate) before the run counts as stuck.
    :param pose_source: one of :data:`~sb3_slamirl.navigation.robot.POSE_SOURCES` (the oracle drives on the
        truth whatever it is).
    :param actuation_noise: the env's actuation noise σ.
    :param record: write a rerun recording here (and a top-down PNG beside it).
    :param env_kwargs: further ``ActiveSlamEnv`` keyword arguments (e.g. ``width``, ``height``); they
        override the collection's settings.
    :param start_jitter: ``(metres, degrees)`` of the start's seeded jitter; ``(0, 0)`` starts exactly at ``start``.
    :param placement_error: σ ``(metres, degrees)`` of the true start against the one the robot is told
        (:data:`PLACEMENT_ERROR`); ``(0, 0)``: the robot knows its start exactly.
    :param oracle_reuse: the oracle takes its steps from the outcomes it simulated (the same run, faster);
        False simulates every step afresh (``scripts/bench_oracle.py --reuse-check`` compares the two).
    :param safety: a SLAM-safe planner's parts (:class:`Safety`); None: the planner's :data:`PLANNER_SAFETY`.
    :param end_on_slam_loss: a lost tracker ends the run (``SLAM lost``); False drives on past it, on the
        pose estimate, to measure what drift alone leaves of a route (see the module docstring).
    :param label: the run's name in a table (default: ``planner``).
    :raises ValueError: an unknown planner, pose source, map, start or goal, or safety for a planner without it.
    :raises UnreachableGoalError: no collision-free path to the goal.
    :raises FileNotFoundError: a missing model or dataset, naming the command that writes it.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; valid choices: {list(PLANNERS)}")
    if pose_source not in POSE_SOURCES:
        raise ValueError(f"unknown pose source {pose_source!r}; valid choices: {list(POSE_SOURCES)}")
    if safety is not None and planner not in PLANNER_SAFETY:
        raise ValueError(f"the {planner} planner has no safety parts to set; those that do: {list(PLANNER_SAFETY)}")
    if not 0 < arrival_radius <= goal_radius:
        raise ValueError(f"arrival_radius must be in (0, goal_radius={goal_radius}], got {arrival_radius}")
    spec = load_map_spec(map_name)
    if goal not in spec.goals:
        raise ValueError(f"unknown goal {goal!r} on {spec.name}; valid choices: {list(spec.goals)}")
    if start not in spec.starts:
        raise ValueError(f"unknown start {start!r} on {spec.name}; valid choices: {list(spec.starts)}")
    judge = Referee(spec.goals[goal], goal_radius, arrival_radius, patience, end_on_slam_loss)
    safety = PLANNER_SAFETY.get(planner) if safety is None else safety
    uses_q = safety is not None and safety.use_q
    if uses_q and (model is None or isinstance(model, (str, Path))):
        model = load_model(MODEL_OF[planner], model)  # before the env: a missing model fails fast
    if uses_q and threshold is None:
        threshold = load_threshold(model, model.discretizer or TableOneDiscretizer(), data_dir).threshold
    if not uses_q:
        model, threshold = None, None

    t0 = time.perf_counter()
    recorder = None
    if record is not None:
        from sb3_slamirl.recording import Recorder

        recorder = Recorder(record, recording_name=f"navigate {spec.name} {planner} seed {seed}")
    kwargs = {
        **collection_env_settings(data_dir),
        "actuation_noise": actuation_noise,
        "start_jitter": start_jitter,
        "placement_error": placement_error,
        **(env_kwargs or {}),
    }
    # navigation's env has always had the env's own render_mode default: keep it
    env = make_env(spec, start=start, recorder=recorder, render_mode="rgb_array", **kwargs)
    try:
        unwrapped = env.unwrapped
        nav = build_planner(
            planner, spec, judge.goal, unwrapped, arrival_radius, goal_radius, model, threshold, safety, oracle_reuse
        )
        # Plan before the episode starts: an unreachable goal fails fast, before any rendering.
        first_path = nav.plan(np.array(spec.starts[start], dtype=float))
        if max_steps is None:
            max_steps = math.ceil(3.0 * first_path.length / unwrapped.step_length) + 20
        unwrapped.max_steps = max_steps + 1  # our cap decides; the env must not truncate first
        if planner == "oracle":
            belief: RobotBelief | TruthBelief = TruthBelief(env)
        else:
            localiser = FloorPlanLocaliser.from_env(unwrapped, actuation_noise) if pose_source == "floorplan" else None
            belief = RobotBelief(pose_source, localiser, unwrapped.placement_error)
        run = drive(env, Robot(nav, belief), judge, seed, max_steps, recorder)
    finally:
        env.close()
        if recorder is not None:
            recorder.close()
            recorder.save_topdown(Path(record).with_suffix(".png"), title=f"{spec.name} {planner} seed {seed}")
    settings = {
        **run_settings(
            unwrapped.world.width,
            unwrapped.world.height,
            unwrapped.frames_per_step,
            unwrapped.actuation_noise,
            unwrapped.start_jitter,
            start,
            goal,
            goal_radius,
            arrival_radius,
            unwrapped.placement_error,
        ),
        "max_steps": max_steps,
        **pose_settings(planner, pose_source),
        # Only the SLAM-safe planners have these: the regular and oracle runs of a certification stay valid.
        **(safety.settings() if safety is not None else {}),
        **({"model": model_fingerprint(model)} if uses_q else {}),
        # Recorded only off its default, for the same reason: a run past SLAM loss is another experiment.
        **({} if end_on_slam_loss else {"end_on_slam_loss": False}),
    }
    return _result(spec, planner, seed, label or planner, nav, run, unwrapped, pose_source, threshold, settings, t0)


def _result(
    spec: MapSpec,
    planner: str,
    seed: int,
    label: str,
    nav: RegularPlanner,
    run: Drive,
    env: Any,
    pose_source: str,
    threshold: float | None,
    settings: dict[str, Any],
    t0: float,
) -> NavigationResult:
    """The :class:`NavigationResult` of a :func:`navigate` call's :class:`Drive`."""
    goal_xy = spec.goals[settings["goal"]]
    start = run.start_pose if run.start_pose is not None else np.array(spec.starts[settings["start"]], dtype=float)
    truth = env.pose_gt if run.start_pose is not None else start  # a failed reset leaves the robot at its start
    return NavigationResult(
        map_name=spec.name,
        planner=planner,
        seed=seed,
        success=run.reason == "goal reached",
        reason=run.reason,
        steps=run.steps,
        goal=(float(goal_xy[0]), float(goal_xy[1])),
        final_distance_m=float(math.dist(truth[:2], goal_xy)),
        path_length_m=run.path_length_m if run.path_length_m is not None else float(nav.path.length),
        n_unsafe=run.n_unsafe,
        n_replans=nav.n_replans,
        threshold=threshold,
        pose_source=pose_source,
        wall_time_s=time.perf_counter() - t0,
        trajectory_gt=[(float(x), float(y)) for x, y in run.trajectory_gt],
        trajectory_belief=[(float(x), float(y)) for x, y in run.trajectory_belief],
        start_pose=tuple(float(v) for v in start),
        n_simulations=int(getattr(nav, "n_simulations", 0)),
        decision_time_s=run.decision_time_s,
        map_fingerprint=spec.fingerprint(),
        settings=settings,
        slam_lost_step=run.slam_lost_step,
        start_belief=None if run.start_belief is None else tuple(float(v) for v in run.start_belief),
        label=label,
        code=decision_code(planner, pose_source),
        made_by={**process_git_state(), "cpu": cpu_model()},
    )


def run_settings(
    width: int,
    height: int,
    frames_per_step: int,
    actuation_noise: float,
    start_jitter: tuple[float, float],
    start: str,
    goal: str,
    goal_radius: float,
    arrival_radius: float,
    placement_error: tuple[float, float],
) -> dict[str, Any]:
    """What decides a navigation run besides its map, planner, model and seed, as its result records it."""
    return {
        "width": int(width),
        "height": int(height),
        "frames_per_step": int(frames_per_step),
        "actuation_noise": float(actuation_noise),
        "start_jitter": [float(v) for v in start_jitter],
        "placement_error": [float(v) for v in placement_error],
        "start": start,
        "goal": goal,
        "goal_radius": float(goal_radius),
        "arrival_radius": float(arrival_radius),
    }


def pose_settings(planner: str, pose_source: str) -> dict[str, Any]:
    """What a run of ``planner`` records of its pose source: nothing for the oracle, which drives on the truth
    (so its certified runs serve every pose source)."""
    return {} if planner == "oracle" else {"pose_source": pose_source}


def default_run_settings(
    width: int, height: int, frames_per_step: int, planner: str = "regular", safety: Safety | None = None
) -> dict[str, Any]:
    """The settings a :func:`navigate` call of ``planner`` on these env settings records with every other
    default: :func:`run_settings`, its pose source and, for a SLAM-safe planner, its :class:`Safety`.

    :param width: image width.
    :param height: image height.
    :param frames_per_step: frames per step.
    :param planner: one of :data:`PLANNERS`.
    :param safety: a SLAM-safe planner's parts; None: its :data:`PLANNER_SAFETY`.
    """
    defaults = {name: p.default for name, p in inspect.signature(navigate).parameters.items()}
    settings = run_settings(
        width,
        height,
        frames_per_step,
        defaults["actuation_noise"],
        defaults["start_jitter"],
        defaults["start"],
        defaults["goal"],
        defaults["goal_radius"],
        defaults["arrival_radius"],
        defaults["placement_error"],
    )
    settings.update(pose_settings(planner, defaults["pose_source"]))
    if planner in PLANNER_SAFETY:
        settings.update((safety or PLANNER_SAFETY[planner]).settings())
    return settings


def check_reusable_run(
    path: Path, fingerprint: str, settings: dict[str, Any], hint: str, code: dict[str, str] | None = None
) -> None:
    """Refuse to resume over a finished run made on another map, with other settings or by other code: its
    result is not the run that would be made now.

    :param path: the finished run's JSON result.
    :param fingerprint: :meth:`MapSpec.fingerprint` of the map the run would drive on.
    :param settings: the recorded ``settings`` the run would have (only these keys are compared).
    :param hint: what to do about a mismatch.
    :param code: :func:`decision_code` of the run that would be made; None does not compare the code.
    :raises SettingsMismatchError: naming what differs, with both sides.
    """
    result = read_json(path, "navigation result")
    if "settings" not in result or "map_fingerprint" not in result:
        raise SettingsMismatchError(
            f"the finished run {path} records no map fingerprint or settings (an older version wrote it), "
            f"so it cannot be checked against this run; {hint}"
        )
    recorded = {"map_fingerprint": result.get("map_fingerprint"), **result.get("settings", {})}
    wanted = {"map_fingerprint": fingerprint, **settings}
    if code is not None:
        recorded.update({f"code.{k}": v for k, v in result.get("code", {}).items()})
        wanted.update({f"code.{k}": v for k, v in code.items()})
    if any(recorded.get(k) != v for k, v in wanted.items()):
        made = result.get("made_by", {}).get("commit")
        where = f"the finished run {path}" + (f" (made at commit {made[:12]})" if made else "")
        raise settings_mismatch(where, {k: recorded.get(k) for k in wanted}, "this run", wanted, hint=hint)


def navigation_job(
    out: str, map_source: str, planner: str, seed: int, model_ref: tuple | None, options: dict[str, Any]
) -> dict[str, Any]:
    """One :func:`navigate` run, its result written to ``out`` at once (a pool job of reproduce and certify).

    :param out: the result's JSON file.
    :param map_source: a map name or map file.
    :param planner: one of :data:`PLANNERS`.
    :param seed: the run's seed.
    :param model_ref: the planner's model as :func:`sb3_slamirl.episodes.portable` gives it; None for a
        planner without one.
    :param options: further :func:`navigate` keyword arguments (e.g. ``threshold``, ``data_dir``, ``safety``).
    """
    model = None if model_ref is None else cached_model(model_ref)
    result = navigate(map_source, planner, seed=seed, model=model, **options).to_dict()
    write_json(Path(out), result)
    return result
