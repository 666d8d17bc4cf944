"""``slamirl reproduce``: the paper's whole pipeline in one command, and its report.

Stages, each a ``slamirl`` subcommand run in-process with its outputs under ``--out``:

1. ``collect``   random-policy transitions with the tracker in the loop (section 4.1);
2. ``expert``    TabularQ offline with Algorithm 2's reward, and μ_E (section 3.3);
3. ``irl``       max-margin IRL, Algorithm 1, and Table 2;
4. ``evaluate``  steps to SLAM failure of the random, expert and IRL agents (Fig. 3);
5. ``navigate``  goal navigation on four maps with the regular, RL, IRL and oracle planners (Table 3);
6. the report, ``report.md``, with the paper's numbers side by side.

A stage whose artefacts are present and readable is reused, not recomputed, and the report says so;
navigation runs are reused one by one, so an interrupted reproduction continues where it stopped.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sb3_slamirl.io import read_json, readable, write_json

PLANNERS = ("regular", "rl", "irl", "oracle")
NAV_MAPS = ("map1", "map2", "map3", "map4")


@dataclass(frozen=True)
class Profile:
    """How much work each stage does.

    :param n_transitions: logged transitions (the paper: about 13,500).
    :param width: camera image width, pixels.
    :param height: camera image height, pixels.
    :param collect_maps: maps the transitions are logged on.
    :param max_steps: episode step cap of the survival episodes.
    :param expert_episodes: episodes measuring μ_E (the paper: 20).
    :param irl_iterations: most IRL iterations.
    :param irl_episodes: episodes per μ estimate (the paper: 20).
    :param irl_eval_episodes: held-out episodes that choose the best IRL iteration.
    :param eval_episodes: episodes per agent for Fig. 3.
    :param nav_maps: maps of Table 3.
    :param nav_runs: seeded runs per map and planner (the paper: 10).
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
)
FULL = Profile(  # every stage at the paper's episode counts, sized to finish in about 1.5 h on 2 cores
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
)
QUICK = (
    Profile(  # a few minutes; 320×240 still: at 160×120 the tracker loses straight, careful motion within a few steps
        n_transitions=240,
        width=320,
        height=240,
        collect_maps=("map1", "map2"),
        max_steps=30,
        expert_episodes=4,
        irl_iterations=2,
        irl_episodes=4,
        irl_eval_episodes=0,
        eval_episodes=4,
        nav_maps=NAV_MAPS,
        nav_runs=1,
    )
)
PROFILES = {"quick": QUICK, "full": FULL, "paper": PAPER}
"""Profiles by name: ``quick`` for a smoke run, ``full`` for this machine, ``paper`` for the paper's scale."""


def run_subcommand(name: str, argv: list[str]) -> int:
    """Run ``slamirl <name> <argv>`` in this process, exactly as the command line would."""
    from sb3_slamirl.cli import command_parser

    module, parser = command_parser(name)
    code = int(module.run(parser.parse_args(argv)) or 0)
    if code != 0:
        raise RuntimeError(f"`slamirl {name} {' '.join(argv)}` failed with exit code {code}")
    return code


def navigation_run(
    map_name: str,
    planner: str,
    seed: int,
    model_ref: tuple | None,
    threshold: float | None,
    data_dir: str,
    out: str,
) -> dict[str, Any]:
    """One ``slamirl navigate`` run, its result written to ``out`` at once (a pool job).

    :param model_ref: the planner's model as :func:`sb3_slamirl.episodes.portable` gives it; None for the
        ``regular`` and ``oracle`` planners.
    """
    from sb3_slamirl.episodes import cached_model
    from sb3_slamirl.navigation.run import navigate

    model = None if model_ref is None else cached_model(model_ref)
    result = navigate(map_name, planner, seed=seed, model=model, threshold=threshold, data_dir=data_dir).to_dict()
    write_json(Path(out), result)
    return result


class Reproduction:
    """The pipeline over one output folder.

    :param out: output folder; every artefact and the report go here.
    :param profile: the amount of work (:data:`QUICK`, :data:`FULL` or :data:`PAPER`).
    :param workers: processes running the episodes of every stage.
    :param seed: base seed of every stage.
    :param label: the profile's name in the report.
    """

    def __init__(self, out: Path, profile: Profile, workers: int = 1, seed: int = 0, label: str = "full") -> None:
        self.out = Path(out)
        self.profile = profile
        self.label = label
        self.workers = workers
        self.seed = seed
        self.reused: list[str] = []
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

    def _stage(self, name: str, done: bool, argv: list[str]) -> None:
        start = time.perf_counter()
        if done:
            self.reused.append(name)
            print(f"[reproduce] {name}: artefacts present and readable, reused")
        else:
            print(f"[reproduce] {name}: slamirl {name} {' '.join(argv)}", flush=True)
            run_subcommand(name, argv)
        self.timings[name] = time.perf_counter() - start
        if not done:
            self._add_compute_seconds(name, self.timings[name])

    def collect(self) -> None:
        p = self.profile
        summary = self.data_dir / "summary.json"
        done = readable(summary) and read_json(summary).get("transitions", 0) >= p.n_transitions
        argv = ["--out", str(self.data_dir), "-n", str(p.n_transitions), "--maps", *p.collect_maps]
        argv += ["--width", str(p.width), "--height", str(p.height), "--max-steps", str(p.max_steps)]
        argv += ["--workers", str(self.workers), "--seed", str(self.seed)]
        self._stage("collect", done, argv)

    def expert(self) -> None:
        done = readable(self.expert_dir / "expert.zip", self.expert_dir / "mu_expert.json")
        argv = ["--data", str(self.data_dir), "--out", str(self.expert_dir), "--seed", str(self.seed)]
        argv += ["--episodes", str(self.profile.expert_episodes), "--workers", str(self.workers)]
        self._stage("expert", done, argv)

    def irl(self) -> None:
        p = self.profile
        summary = self.irl_dir / "summary.json"
        done = readable(summary, self.irl_dir / "table2.json") and Path(read_json(summary)["best_model"]).is_file()
        argv = ["--expert", str(self.expert_dir), "--data", str(self.data_dir), "--out", str(self.irl_dir)]
        argv += ["--max-iterations", str(p.irl_iterations), "--episodes", str(p.irl_episodes)]
        argv += ["--eval-episodes", str(p.irl_eval_episodes), "--seed", str(self.seed), "--workers", str(self.workers)]
        if (self.irl_dir).is_dir() and any(self.irl_dir.iterdir()):
            argv.append("--resume")
        self._stage("irl", done, argv)

    def evaluate(self) -> None:
        done = readable(self.eval_dir / "survival.json", self.eval_dir / "fig3_steps_to_failure.png")
        argv = ["--episodes", str(self.profile.eval_episodes), "--data", str(self.data_dir)]
        argv += ["--expert", str(self.expert_dir / "expert.zip"), "--irl", str(self._irl_model())]
        argv += [
            "--out",
            str(self.eval_dir),
            "--max-steps",
            str(self.profile.max_steps),
            "--workers",
            str(self.workers),
        ]
        self._stage("evaluate", done, argv)

    def _irl_model(self) -> Path:
        return Path(read_json(self.irl_dir / "summary.json", "IRL summary")["best_model"])

    def navigate(self) -> list[dict[str, Any]]:
        """Every (map, planner, seed) run; a run whose JSON result exists is reused."""
        from tqdm import tqdm

        from sb3_slamirl.episodes import EpisodePool, portable
        from sb3_slamirl.navigation.run import LEARNT_PLANNERS, load_model, load_threshold

        p = self.profile
        start = time.perf_counter()
        runs = [(m, planner, s) for m in p.nav_maps for planner in PLANNERS for s in range(p.nav_runs)]
        paths = [self.nav_dir / f"{m}_{planner}_seed{s}.json" for m, planner, s in runs]
        todo = [i for i, path in enumerate(paths) if not readable(path)]
        model_paths = {"rl": self.expert_dir / "expert.zip", "irl": self._irl_model()}
        planners = {runs[i][1] for i in todo} & set(LEARNT_PLANNERS)
        models, thresholds = {}, {}
        for planner in sorted(planners):  # loaded, with their thresholds, only for runs not reused
            model = load_model(planner, model_paths[planner])
            thresholds[planner] = load_threshold(model, model.discretizer, self.data_dir).threshold
            models[planner] = portable(model)
        jobs = []
        for i in todo:
            map_name, planner, seed = runs[i]
            ref, threshold = models.get(planner), thresholds.get(planner)
            jobs.append((map_name, planner, self.seed + seed, ref, threshold, str(self.data_dir), str(paths[i])))
        n_reused = len(runs) - len(todo)
        bar = tqdm(total=len(runs), initial=n_reused, desc="navigate", unit="run")
        with EpisodePool(self.workers) as pool:
            pool.map(navigation_run, jobs, on_result=lambda i, result: bar.update())
        bar.close()
        if n_reused == len(runs):
            self.reused.append("navigate")
        elif n_reused:
            self.reused.append(f"navigate ({n_reused} of {len(runs)} runs)")
        self.timings["navigate"] = time.perf_counter() - start
        if todo:
            self._add_compute_seconds("navigate", self.timings["navigate"])
        return [read_json(path) for path in paths]

    def run(self) -> Path:
        """Run every stage and write ``report.md``; return its path."""
        start = time.perf_counter()
        self.out.mkdir(parents=True, exist_ok=True)
        write_json(self.out / "profile.json", asdict(self.profile))
        self._load_compute_seconds()
        self.collect()
        self.expert()
        self.irl()
        self.evaluate()
        nav = self.navigate()
        self.timings["total"] = time.perf_counter() - start
        from sb3_slamirl.report import write_report

        return write_report(self, nav)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl reproduce``."""
    parser.add_argument("--out", type=Path, default=Path("logs/reproduce"), help="output folder (resumed if present)")
    parser.add_argument(
        "--profile",
        choices=tuple(PROFILES),
        default="full",
        help="quick: minutes, 240 transitions; full: about 1.5 h on 2 cores, 4,000 transitions; "
        "paper: the paper's 13,500 transitions and 200-step episodes, many hours",
    )
    parser.add_argument("--quick", action="store_true", help="same as --profile quick")
    parser.add_argument("--workers", type=int, default=2, help="processes running episodes in every stage")
    parser.add_argument("--seed", type=int, default=0, help="base seed of every stage")
    parser.add_argument("--nav-runs", type=int, default=None, help="runs per map and planner (default: the profile's)")


def _without_nav_runs(profile: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in json.loads(json.dumps(profile)).items() if k != "nav_runs"}


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl reproduce``."""
    label = "quick" if args.quick else args.profile
    profile = PROFILES[label]
    if args.nav_runs is not None:
        if args.nav_runs < 1:
            raise ValueError(f"--nav-runs must be at least 1, got {args.nav_runs}")
        profile = Profile(**{**asdict(profile), "nav_runs": args.nav_runs})
    saved = args.out / "profile.json"
    # More navigation runs only add runs, so a folder made with fewer stays valid.
    if readable(saved) and _without_nav_runs(read_json(saved)) != _without_nav_runs(asdict(profile)):
        raise ValueError(
            f"{args.out} holds a reproduction made with other settings ({saved}); use another --out or remove it"
        )
    report = Reproduction(args.out, profile, workers=args.workers, seed=args.seed, label=label).run()
    print(f"report -> {report}")
    return 0
