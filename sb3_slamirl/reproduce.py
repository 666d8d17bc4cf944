"""``slamirl reproduce``: the paper's whole pipeline in one command, and its report.

Stages, each the library function behind a ``slamirl`` subcommand, called in-process with its typed
config and its outputs under ``--out``:

1. ``collect``   random-policy transitions with the tracker in the loop (section 4.1);
2. ``expert``    TabularQ offline with Algorithm 2's reward, and μ_E (section 3.3);
3. ``irl``       max-margin IRL, Algorithm 1, and Table 2;
4. ``evaluate``  steps to SLAM failure of the random, expert and IRL agents (Fig. 3);
5. ``navigate``  the ablation ladder (:data:`sb3_slamirl.ladder.LADDER`): every row's goal-navigation runs on the
   certified maps and, as a block of its own, on the held-out maps nothing was chosen on (Table 3);
then :func:`sb3_slamirl.report.write_report` writes ``report.md`` with the paper's numbers side by side.

A stage whose artefacts are present and readable is reused, not recomputed, and the report says so;
navigation runs are reused one by one, so an interrupted reproduction continues where it stopped. A finished
run is reused only if it records the same map, settings, model and deciding code
(:func:`~sb3_slamirl.navigation.run.check_reusable_run`); the report says where every reused run came from.
"""

from __future__ import annotations

import functools
import json
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from sb3_slamirl.artifacts import LEARNT_EXPERT_MODEL, LEARNT_MODEL, RICH_MODEL, load_model, load_threshold
from sb3_slamirl.backends import keep_workers
from sb3_slamirl.data import load_transitions
from sb3_slamirl.data.collect import CollectConfig, collect
from sb3_slamirl.envs import HELDOUT_MAPS, PAPER_MAPS, TableOneDiscretizer, make_map
from sb3_slamirl.episodes import EpisodePool, portable
from sb3_slamirl.evaluation import AGENTS, EvaluateConfig, evaluate
from sb3_slamirl.expert import ExpertConfig, train_expert
from sb3_slamirl.io import read_json, readable, write_json
from sb3_slamirl.irl_stage import IRLRunConfig, run_irl
from sb3_slamirl.ladder import LADDER, LadderRow
from sb3_slamirl.learnt_model import write_learnt_models
from sb3_slamirl.navigation.certify import DEFAULT_OUT as CERTIFY_OUT
from sb3_slamirl.navigation.run import (
    MODEL_OF,
    PLANNER_SAFETY,
    START_JITTER,
    check_reusable_run,
    collection_env_settings,
    decision_code,
    default_run_settings,
    model_fingerprint,
    navigation_job,
)
from sb3_slamirl.provenance import process_git_state
from sb3_slamirl.rich_model import write_rich_model
from sb3_slamirl.shipped import SHIPPED_DIR, load_shipped, manifest

NAV_MAPS = PAPER_MAPS


@dataclass(frozen=True)
class _NavigationPlan:
    """Every (map, ladder row, seed) run of a reproduction, what its result must record, and each map's fingerprint."""

    runs: list[tuple[str, LadderRow, int]]
    paths: list[Path]
    settings: dict[str, dict[str, Any]]  # by row name
    code: dict[str, dict[str, str]]  # by row name
    fingerprints: dict[str, str]  # by map


def _loads(load: Callable[[], Any]) -> bool:
    """Whether an artefact a stage would reuse loads: a truncated model or dataset is made again, not
    reused until a later stage fails on it."""
    try:
        load()
    except (ValueError, OSError):  # ArtifactError is a ValueError, MissingArtifactError an OSError
        return False
    return True


@dataclass(frozen=True)
class Profile:
    """How much work each stage does.

    :param n_transitions: logged transitions (the paper: about 13,500).
    :param width: camera image width, pixels.
    :param height: camera image height, pixels.
    :param collect_maps: maps the transitions are logged on.
    :param max_steps: episode step cap of the μ episodes.
    :param expert_episodes: episodes measuring μ_E (the paper: 20).
    :param irl_iterations: most IRL iterations.
    :param irl_episodes: episodes per μ estimate (the paper: 20).
    :param irl_eval_episodes: held-out episodes that choose the best IRL iteration.
    :param eval_episodes: episodes per agent for Fig. 3.
    :param eval_max_steps: step cap of Fig. 3's episodes (the paper's 200: fewer censor the long-lived agents).
    :param nav_maps: maps of Table 3 (the certified maps).
    :param nav_runs: seeded runs per map and ladder row (the paper: 10).
    :param collect_start_jitter: ``(metres, degrees)`` by which each logged episode's start moves from
        the map's start; Table 3 starts its runs jittered alike, so the data covers their situations.
    :param heldout_maps: maps of the ladder's second block: nothing was collected, trained or chosen on them.
    :param ladder: names of the :data:`~sb3_slamirl.ladder.LADDER` rows to run, in ladder order.
    :param frames_per_step: frames rendered and tracked per step, in every stage (the robot's camera rate:
        another rate is another robot, whose models are learnt from its own data).
    :param demo_maps: maps on which the shipped models of a full reproduction (:mod:`sb3_slamirl.shipped`)
        drive beside the regular planner, after the profile's own runs; () for none.
    :param demo_runs: runs per demo map and planner.
    """

    n_transitions: int
    width: int
    height: int
    collect_maps: tuple[str, ...]
    max_steps: int
    expert_episodes: int
    irl_iterations: int
    irl_episodes: int
    irl_eval_episodes: int
    eval_episodes: int
    nav_maps: tuple[str, ...]
    nav_runs: int
    eval_max_steps: int = 200
    collect_start_jitter: tuple[float, float] = START_JITTER
    heldout_maps: tuple[str, ...] = ()
    ladder: tuple[str, ...] = tuple(row.name for row in LADDER)
    frames_per_step: int = 4
    demo_maps: tuple[str, ...] = ()
    demo_runs: int = 0

    def __post_init__(self) -> None:
        unknown = [name for name in self.ladder if name not in {row.name for row in LADDER}]
        if unknown:
            raise ValueError(f"unknown ladder rows {unknown}; valid choices: {[row.name for row in LADDER]}")
        shared = set(self.heldout_maps) & set(self.collect_maps)
        if shared:
            raise ValueError(f"held-out maps {sorted(shared)} must not be collected on")

    @property
    def rows(self) -> tuple[LadderRow, ...]:
        """The ladder rows this profile runs, in ladder order."""
        return tuple(row for row in LADDER if row.name in self.ladder)

    @property
    def navigation_maps(self) -> tuple[str, ...]:
        """Every map navigated: the certified maps, then the held-out ones."""
        return (*self.nav_maps, *self.heldout_maps)


PAPER = Profile(  # the paper's scale; on 2 cores many hours, dominated by μ episodes of up to 200 steps
    n_transitions=13_500,
    width=320,
    height=240,
    collect_maps=NAV_MAPS,
    max_steps=200,
    expert_episodes=20,
    irl_iterations=10,
    irl_episodes=20,
    irl_eval_episodes=10,
    eval_episodes=20,
    nav_maps=NAV_MAPS,
    nav_runs=20,
    heldout_maps=HELDOUT_MAPS,
)
FULL = Profile(  # every stage at the paper's episode counts, the ladder on 7 maps: 80–100 min on 2 idle cores
    n_transitions=4_000,
    width=320,
    height=240,
    collect_maps=NAV_MAPS,
    max_steps=60,
    expert_episodes=20,
    irl_iterations=8,
    irl_episodes=20,
    irl_eval_episodes=8,
    eval_episodes=20,
    nav_maps=NAV_MAPS,
    nav_runs=20,
    heldout_maps=HELDOUT_MAPS,
)
QUICK = Profile(  # under 3 min; 320×240 still: at 160×120 the tracker loses straight, careful motion within a few steps
    n_transitions=240,
    width=320,
    height=240,
    collect_maps=("map1", "map2"),
    max_steps=30,
    expert_episodes=2,
    irl_iterations=2,
    irl_episodes=2,
    irl_eval_episodes=0,
    eval_episodes=1,  # Fig. 3 as a smoke test: the time goes to the shipped models' runs below
    nav_maps=("map3", "map4"),
    nav_runs=1,
    eval_max_steps=20,
    # Its own 240 transitions leave most of Q guessed: a row without Q, a table's Q and a Q over cells on the
    # demo's maps show the pipeline work, and the shipped models of the full reproduction show what it is for.
    ladder=("regular", "paper", "learnt"),
    demo_maps=("map3", "map4"),
    demo_runs=10,  # the paper's runs per map; they are seeds 0-9 of the published full reproduction's 20
)
PROFILES = {"quick": QUICK, "full": FULL, "paper": PAPER}
"""Profiles by name: ``quick`` for a smoke run, ``full`` for this machine, ``paper`` for the paper's scale."""


CERTIFIED_ROWS = ("regular", "oracle")
"""Ladder rows whose runs a certification makes too (``slamirl certify`` runs both planners), reused from it."""

DEFAULT_WORKERS = 2
"""Processes running the episodes of every stage: one per core of the 2-core machines it is sized for."""


class Reproduction:
    """The pipeline over one output folder.

    :param out: output folder; every artefact and the report go here.
    :param profile: the amount of work (:data:`QUICK`, :data:`FULL` or :data:`PAPER`).
    :param workers: processes running the episodes of every stage.
    :param seed: base seed of every stage.
    :param label: the profile's name in the report.
    :param certify_dir: a ``slamirl certify`` folder whose oracle and regular runs are reused where the map (by
        its fingerprint), the seed, every setting of the run and the deciding code are the same; None makes them.
    :param shipped_dir: the shipped models the profile's demo drives with (:mod:`sb3_slamirl.shipped`).
    """

    def __init__(
        self,
        out: Path,
        profile: Profile,
        workers: int = DEFAULT_WORKERS,
        seed: int = 0,
        label: str = "full",
        certify_dir: Path | None = CERTIFY_OUT,
        shipped_dir: Path = SHIPPED_DIR,
    ) -> None:
        self.out = Path(out)
        self.profile = profile
        self.certify_dir = None if certify_dir is None else Path(certify_dir)
        self.shipped_dir = Path(shipped_dir)
        self.label = label
        self.workers = workers
        self.seed = seed
        self.reused: list[str] = []
        self.reused_runs: list[dict[str, Any]] = []  # every navigation run not made by this invocation, and whence
        self.demo_results: list[dict[str, Any]] = []  # the shipped models' runs (:meth:`demo`)
        self.started = datetime.now(timezone.utc).isoformat(timespec="seconds")
        self.made_from = process_git_state()  # the commit at the start, whatever is committed while it runs
        self.timings: dict[str, float] = {}  # this invocation's seconds per stage
        self.compute_seconds: dict[str, float] = {}  # seconds spent computing each stage, over all invocations

    @property
    def data_dir(self) -> Path:
        return self.out / "data"

    @property
    def expert_dir(self) -> Path:
        return self.out / "expert"

    @property
    def irl_dir(self) -> Path:
        return self.out / "irl"

    @property
    def eval_dir(self) -> Path:
        return self.out / "evaluate"

    @property
    def nav_dir(self) -> Path:
        return self.out / "navigate"

    @property
    def compute_seconds_path(self) -> Path:
        return self.out / "stage_seconds.json"

    def _load_compute_seconds(self) -> None:
        path = self.compute_seconds_path
        self.compute_seconds = {}
        if path.is_file():
            try:
                self.compute_seconds = {k: float(v) for k, v in read_json(path, "stage times").items()}
            except (ValueError, AttributeError) as err:  # only the report's cost line depends on it
                warnings.warn(f"ignoring unreadable stage times {path}: {err}", stacklevel=2)

    def _add_compute_seconds(self, name: str, seconds: float) -> None:
        """Add to the stage's computing time, so that a resumed or reused stage still reports its cost."""
        self.compute_seconds[name] = self.compute_seconds.get(name, 0.0) + seconds
        write_json(self.compute_seconds_path, self.compute_seconds)

    def _stage(self, name: str, done: bool, config: Any, run: Callable[[], Any]) -> None:
        start = time.perf_counter()
        if done:
            self.reused.append(name)
            print(f"[reproduce] {name}: artefacts present and readable, reused")
        else:
            print(f"[reproduce] {name}: {config}", flush=True)
            run()
        self.timings[name] = time.perf_counter() - start
        if not done:
            self._add_compute_seconds(name, self.timings[name])
            print(f"[reproduce] {name}: done in {self.timings[name]:.0f} s", flush=True)

    def collect(self) -> None:
        p = self.profile
        summary = self.data_dir / "summary.json"
        done = (
            readable(summary)
            and read_json(summary).get("transitions", 0) >= p.n_transitions
            and _loads(lambda: load_transitions(self.data_dir))
        )
        config = CollectConfig(
            maps=tuple(p.collect_maps),
            seed=self.seed,
            width=p.width,
            height=p.height,
            max_steps=p.max_steps,
            frames_per_step=p.frames_per_step,
            start_jitter=p.collect_start_jitter,
        )
        self._stage("collect", done, config, lambda: collect(self.data_dir, p.n_transitions, config, self.workers))

    def expert(self) -> None:
        model = self.expert_dir / "expert.zip"
        done = readable(model, self.expert_dir / "mu_expert.json") and _loads(lambda: load_model("rl", model))
        config = ExpertConfig(
            data=self.data_dir,
            out=self.expert_dir,
            seed=self.seed,
            episodes=self.profile.expert_episodes,
            workers=self.workers,
        )
        self._stage("expert", done, config, lambda: train_expert(config))

    def irl(self) -> None:
        p = self.profile
        summary = self.irl_dir / "summary.json"
        done = readable(summary, self.irl_dir / "table2.json") and _loads(lambda: load_model("irl", self._irl_model()))
        config = IRLRunConfig(
            expert=self.expert_dir,
            data=self.data_dir,
            out=self.irl_dir,
            max_iterations=p.irl_iterations,
            episodes=p.irl_episodes,
            eval_episodes=p.irl_eval_episodes,
            seed=self.seed,
            workers=self.workers,
            resume=self.irl_dir.is_dir() and any(self.irl_dir.iterdir()),
        )

        def run() -> None:
            if run_irl(config).best is None:
                raise RuntimeError(f"slamirl irl learnt no policy in {self.irl_dir}")
            write_rich_model(self.irl_dir, self.expert_dir, self.data_dir)
            write_learnt_models(self.irl_dir, self.expert_dir, self.data_dir)

        built = [("irl-rich", self.irl_dir / RICH_MODEL), ("learnt", self.irl_dir / LEARNT_MODEL)]
        done = done and all(_loads(functools.partial(load_model, name, path)) for name, path in built)
        self._stage("irl", done and (self.expert_dir / LEARNT_EXPERT_MODEL).is_file(), config, run)

    def evaluate(self) -> None:
        done = readable(
            self.eval_dir / "survival.json",
            self.eval_dir / "fig3_steps_to_failure.png",
            self.eval_dir / "fig3_kaplan_meier.png",
        )
        config = EvaluateConfig(
            episodes=self.profile.eval_episodes,
            data=self.data_dir,
            expert=self.expert_dir / "expert.zip",
            irl=self._irl_model(),
            irl_rich=self.irl_dir / RICH_MODEL,
            learnt=self.irl_dir / LEARNT_MODEL,
            learnt_expert=self.expert_dir / LEARNT_EXPERT_MODEL,
            agents=AGENTS,
            out=self.eval_dir,
            max_steps=self.profile.eval_max_steps,
            workers=self.workers,
        )
        self._stage("evaluate", done, config, lambda: evaluate(config))

    def _irl_model(self) -> Path:
        return Path(read_json(self.irl_dir / "summary.json", "IRL summary")["best_model"])

    def _navigation_plan(self) -> _NavigationPlan:
        """Every (map, row, seed) run, its result's path, the settings and code each row's run records now,
        and each map's fingerprint."""
        p = self.profile
        runs = [(m, row, s) for m in p.navigation_maps for row in p.rows for s in range(p.nav_runs)]
        paths = [self.nav_dir / f"{m}_{row.slug}_seed{s}.json" for m, row, s in runs]
        camera = collection_env_settings(self.data_dir)
        settings = {row.name: default_run_settings(**camera, planner=row.planner, safety=row.safety) for row in p.rows}
        code = {row.name: decision_code(row.planner, settings[row.name].get("pose_source", "")) for row in p.rows}
        fingerprints = {m: make_map(m).fingerprint() for m in p.navigation_maps}
        return _NavigationPlan(runs, paths, settings, code, fingerprints)

    def navigation_settings(self) -> dict[str, dict[str, Any]]:
        """What every ladder row's runs record as their settings, by row name."""
        return self._navigation_plan().settings

    def _check_finished_runs(self, plan: _NavigationPlan, models: dict[str, str | None] | None = None) -> None:
        """Refuse a finished navigation run of ``plan`` that is not the run this reproduction would make:
        another map, other settings, a planner's other defaults, other code of the env, tracker, planner or
        localiser, or (with ``models``: row name → model fingerprint) another model.

        :raises SettingsMismatchError: naming the run and what differs.
        """
        hint = f"delete those runs from {self.nav_dir} to run them again, or reproduce into another --out"
        for (map_name, row, _), path in zip(plan.runs, plan.paths):
            if readable(path):
                settings = plan.settings[row.name]
                if models is not None and models.get(row.name) is not None:
                    settings = {**settings, "model": models[row.name]}
                check_reusable_run(path, plan.fingerprints[map_name], settings, hint, plan.code[row.name])

    def _row_models(self, rows: list[LadderRow]) -> dict[str, Any]:
        """The model of each Q-gated row among ``rows``, loaded once per model file."""
        files = {
            "rl": self.expert_dir / "expert.zip",
            "irl": self._irl_model(),
            "irl-rich": self.irl_dir / RICH_MODEL,
            "learnt": self.irl_dir / LEARNT_MODEL,
        }
        loaded: dict[str, Any] = {}
        models = {}
        for row in rows:
            safety = row.safety or PLANNER_SAFETY.get(row.planner)
            if safety is None or not safety.use_q:
                continue
            learnt = MODEL_OF[row.planner]
            if learnt not in loaded:
                loaded[learnt] = load_model(learnt, files[learnt])
            models[row.name] = loaded[learnt]
        return models

    def navigate(self) -> list[dict[str, Any]]:
        """Every (map, row, seed) run; a run whose JSON result exists is reused (:meth:`_check_finished_runs`
        refuses one that is not this reproduction's).

        :raises SettingsMismatchError: a finished run of another map, with other settings, model or code.
        """
        from tqdm import tqdm

        start = time.perf_counter()
        plan = self._navigation_plan()
        models = self._row_models(list(self.profile.rows))
        self._check_finished_runs(plan, {name: model_fingerprint(m) for name, m in models.items()})
        finished = [i for i, path in enumerate(plan.paths) if readable(path)]
        for i in finished:
            self.reused_runs.append(self._reuse_record(plan.paths[i], read_json(plan.paths[i]), self.nav_dir))
        todo = [i for i in range(len(plan.paths)) if i not in set(finished)]
        # The oracle's and the regular planner's runs depend on nothing learnt, only on the map, the seed, the
        # settings and the code: take them from a certification of the same maps where all of those agree.
        certified = [i for i in todo if plan.runs[i][1].name in CERTIFIED_ROWS and self._reuse_certified(plan, i)]
        todo = [i for i in todo if i not in set(certified)]
        for name in CERTIFIED_ROWS:
            count = sum(plan.runs[i][1].name == name for i in certified)
            if count:
                self.reused.append(f"{count} {name} runs from {self.certify_dir}")
        thresholds, portables = {}, {}
        for name, model in models.items():  # thresholds and portable models only for the runs still to make
            if any(plan.runs[i][1].name == name for i in todo):
                thresholds[name] = load_threshold(model, model.discretizer or TableOneDiscretizer(), self.data_dir)
                portables[name] = portable(model)
        jobs = []
        for i in todo:
            map_name, row, seed = plan.runs[i]
            threshold = thresholds[row.name].threshold if row.name in thresholds else None
            options = {"threshold": threshold, "data_dir": str(self.data_dir), "safety": row.safety, "label": row.name}
            jobs.append((str(plan.paths[i]), map_name, row.planner, self.seed + seed, portables.get(row.name), options))
        n_reused = len(plan.runs) - len(todo)
        bar = tqdm(total=len(plan.runs), initial=n_reused, desc="navigate", unit="run")
        with EpisodePool(self.workers) as pool:
            pool.map(navigation_job, jobs, on_result=lambda i, result: bar.update())
        bar.close()
        if len(finished) == len(plan.runs):
            self.reused.append("navigate")
        elif finished:
            self.reused.append(f"navigate ({len(finished)} of {len(plan.runs)} runs from an earlier invocation)")
        self.timings["navigate"] = time.perf_counter() - start
        if todo:
            self._add_compute_seconds("navigate", self.timings["navigate"])
        print(f"[reproduce] navigate: {len(todo)} runs made, {n_reused} reused, in {self.timings['navigate']:.0f} s")
        return [read_json(path) for path in plan.paths]

    @staticmethod
    def _reuse_record(path: Path, result: dict[str, Any], source: Path) -> dict[str, Any]:
        """Where a reused run came from, for the report: its source folder, commit and machine."""
        made = result.get("made_by", {})
        return {"run": path.name, "source": str(source), "commit": made.get("commit"), "cpu": made.get("cpu")}

    def _reuse_certified(self, plan: _NavigationPlan, i: int) -> bool:
        """Copy the certification's run ``i`` of ``plan`` to its path if it is the run this one would be: the
        same map (by fingerprint), the same settings and the same deciding code."""
        if self.certify_dir is None:
            return False
        map_name, row, seed = plan.runs[i]
        source = self.certify_dir / "runs" / f"{map_name}_{row.planner}_seed{self.seed + seed}.json"
        if not readable(source):
            return False
        result = read_json(source)
        recorded = {**result.get("settings", {}), **{f"code.{k}": v for k, v in result.get("code", {}).items()}}
        wanted = {**plan.settings[row.name], **{f"code.{k}": v for k, v in plan.code[row.name].items()}}
        if result.get("map_fingerprint") != plan.fingerprints[map_name] or any(
            recorded.get(k) != v for k, v in wanted.items()
        ):
            return False
        write_json(plan.paths[i], {**result, "label": row.name})
        self.reused_runs.append(self._reuse_record(plan.paths[i], result, self.certify_dir / "runs"))
        return True

    @property
    def demo_dir(self) -> Path:
        return self.out / "demo"

    def demo(self) -> list[dict[str, Any]]:
        """The shipped models' runs (:mod:`sb3_slamirl.shipped`): the regular planner and the manifest's demo row
        on each of the profile's ``demo_maps``, reused run by run like the others; [] without demo maps."""
        from tqdm import tqdm

        p = self.profile
        if not p.demo_maps or not p.demo_runs:
            return []
        start = time.perf_counter()
        shipped = manifest(self.shipped_dir)
        row = next(r for r in LADDER if r.name == shipped["demo_row"])
        uses_q = row.planner in MODEL_OF and (row.safety or PLANNER_SAFETY[row.planner]).use_q
        model, threshold = load_shipped(MODEL_OF[row.planner], self.shipped_dir) if uses_q else (None, None)
        ref = None if model is None else portable(model)
        options = {"threshold": threshold, "env_kwargs": shipped["camera"], "safety": row.safety, "label": row.name}
        jobs, paths = [], []
        for map_name in p.demo_maps:
            for planner, slug, model_ref in (("regular", "regular", None), (row.planner, row.slug, ref)):
                given = options if planner != "regular" else {"env_kwargs": shipped["camera"]}
                for seed in range(p.demo_runs):
                    paths.append(self.demo_dir / f"{map_name}_{slug}_seed{seed}.json")
                    if not readable(paths[-1]):
                        jobs.append((str(paths[-1]), map_name, planner, self.seed + seed, model_ref, given))
        print(f"[reproduce] demo: the shipped models ({shipped['provenance'].get('report', 'a full reproduction')}) "
              f"on {', '.join(p.demo_maps)}: regular and {row.name}, {p.demo_runs} runs each", flush=True)  # fmt: skip
        bar = tqdm(total=len(paths), initial=len(paths) - len(jobs), desc="demo", unit="run")
        with EpisodePool(self.workers) as pool:
            pool.map(navigation_job, jobs, on_result=lambda i, result: bar.update())
        bar.close()
        self.timings["demo"] = time.perf_counter() - start
        if jobs:
            self._add_compute_seconds("demo", self.timings["demo"])
        return [read_json(path) for path in paths]

    def run(self) -> list[dict[str, Any]]:
        """Run every stage; return the navigation results, for :func:`sb3_slamirl.report.write_report`."""
        start = time.perf_counter()
        if self.nav_dir.is_dir() and collection_env_settings(self.data_dir):
            self._check_finished_runs(self._navigation_plan())  # a resumed reproduction: before anything runs
        self.out.mkdir(parents=True, exist_ok=True)
        write_json(self.out / "profile.json", asdict(self.profile))
        self._load_compute_seconds()
        # One set of worker processes for every stage, not one started and stopped per stage.
        with keep_workers():
            self.collect()
            self.expert()
            self.irl()
            self.evaluate()
            nav = self.navigate()
            self.demo_results = self.demo()
        self.timings["total"] = time.perf_counter() - start
        return nav


_NAVIGATION_ONLY = ("nav_runs", "heldout_maps", "ladder", "demo_maps", "demo_runs")
"""Profile fields that only add or leave out navigation runs: a folder made with others stays valid."""


def _without_nav_runs(profile: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in json.loads(json.dumps(profile)).items() if k not in _NAVIGATION_ONLY}


def check_profile(out: Path, profile: Profile) -> None:
    """Refuse an output folder that holds a reproduction made with another profile.

    More navigation runs, maps or ladder rows only add runs, so a folder made with fewer stays valid.

    :raises ValueError: naming the folder's ``profile.json``.
    """
    saved = Path(out) / "profile.json"
    if readable(saved) and _without_nav_runs(read_json(saved)) != _without_nav_runs(asdict(profile)):
        raise ValueError(
            f"{out} holds a reproduction made with other settings ({saved}); use another --out or remove it"
        )
