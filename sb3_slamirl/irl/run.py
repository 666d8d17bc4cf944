"""``slamirl irl``: Algorithm 1 on ActiveSlam from the expert's artefacts, and the paper's Table 2.

Inputs: ``--expert`` (``slamirl expert``'s folder: ``mu_expert.json`` with μ_E, its γ and the maps
and seeds of its episodes) and ``--data`` (``slamirl collect``'s folder: the logged random-policy
transitions every IRL policy is learnt from, and the env settings in ``config.json``).

Each iteration learns ``TabularQ`` offline for ``w · φ`` (``--learner dqn``: SB3's DQN, offline on
the same transitions) under the expert's failure model (``--failure``, by default the one
``slamirl expert`` learnt with: ``absorbing``, failure leads to the absorbing state
``sb3_slamirl.expert.ABSORBING_FAILURE_FEATURES``; or ``terminal``), then measures μ with the
tracker in the loop over episodes that cycle through the expert's maps exactly as μ_E was measured
(episode ``e`` on map ``e mod #maps``, seed ``seed + e``). Every μ, μ_E included, is counted under
that same failure model. The best iteration is the one whose policy survives longest on held-out
seeds (``--select-by mean_length``), the paper's measure of SLAM-safe behaviour.

Outputs under ``--out``: ``checkpoint.json`` (the whole history; ``--resume`` continues it),
``iteration_*/model.zip``, ``table2.json`` and ``table2.md`` (learnt weights next to the paper's),
and ``summary.json`` (stop reason, iterations, wall time, best iteration).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from sb3_slamirl.features import FEATURE_NAMES
from sb3_slamirl.io import atomic_path, read_json, write_json

PAPER_WEIGHTS = dict(zip(FEATURE_NAMES, (0.0801, -0.1831, -0.4698, 0.3127, -0.8009)))
"""Table 2 of the paper: the weights its IRL found, by feature."""

DEFAULT_EXPERT = Path("logs/expert")
DEFAULT_DATA = Path("logs/data/random")
DEFAULT_OUT = Path("logs/irl")


class MultiMapEstimator:
    """μ over episodes spread over maps as ``slamirl expert`` spreads μ_E's: episode ``e`` on ``maps[e % n]``.

    :param pool: the :class:`sb3_slamirl.episodes.EpisodePool` that runs the episodes.
    :param config: env settings (the collection's ``config.json``), passed to the pool's env factory.
    :param maps: the map order.
    :param gamma: discount factor.
    """

    def __init__(self, pool: Any, config: dict[str, Any], maps: list[str], gamma: float) -> None:
        self.pool, self.config, self.maps, self.gamma = pool, config, maps, gamma

    def __call__(self, model: Any, n_episodes: int, seed: int) -> Any:
        """Estimate μ of ``model``: episode ``e`` is reset with ``seed + e``, as :func:`feature_expectations` does."""
        from sb3_slamirl.episodes import spread
        from sb3_slamirl.irl import FeatureExpectations

        episodes = spread(self.maps, n_episodes, seed)
        return FeatureExpectations.concatenate(self.pool.expectations(model, self.config, episodes, self.gamma))


def table2(weights: Any) -> list[dict[str, Any]]:
    """Table 2 rows: each feature's learnt weight next to the paper's.

    :param weights: learnt unit-norm weights, in :data:`FEATURE_NAMES` order.
    """
    return [
        {"feature": name, "learnt": float(w), "paper": PAPER_WEIGHTS[name]} for name, w in zip(FEATURE_NAMES, weights)
    ]


def table2_markdown(rows: list[dict[str, Any]]) -> str:
    """Table 2 as Markdown, features as columns like the paper's, with the cosine between the two vectors."""
    learnt = np.array([row["learnt"] for row in rows])
    paper = np.array([row["paper"] for row in rows])
    cosine = float(learnt @ paper / (np.linalg.norm(learnt) * np.linalg.norm(paper)))
    lines = [
        "| weights | " + " | ".join(row["feature"] for row in rows) + " |",
        "| --- |" + " ---: |" * len(rows),
        "| learnt | " + " | ".join(f"{row['learnt']:.4f}" for row in rows) + " |",
        "| paper | " + " | ".join(f"{row['paper']:.4f}" for row in rows) + " |",
    ]
    return "\n".join(lines) + f"\n\ncosine(learnt, paper) = {cosine:.3f}\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl irl``."""
    parser.add_argument("--expert", type=Path, default=DEFAULT_EXPERT, help="slamirl expert's output folder")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="slamirl collect's folder (or its dataset)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--method", choices=("max_margin", "projection"), default="max_margin", help="weight step")
    parser.add_argument("--learner", choices=("tabular", "dqn"), default="tabular", help="inner RL learner")
    parser.add_argument(
        "--failure",
        choices=("absorbing", "terminal"),
        default=None,
        help="failure model of the learners and of every mu (default: the expert's, as slamirl expert --failure)",
    )
    parser.add_argument("--max-iterations", type=int, default=15, help="most policies learnt after the random one")
    parser.add_argument("--epsilon", type=float, default=0.05, help="epsilon of Algorithm 1's stop tests")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per mu estimate (the paper: 20)")
    parser.add_argument("--eval-episodes", type=int, default=20, help="held-out episodes per policy (0: reuse mu's)")
    parser.add_argument(
        "--select-by", choices=("mean_length", "mu_distance"), default="mean_length", help="best-iteration criterion"
    )
    parser.add_argument("--maps", nargs="+", default=None, help="maps of the episodes (default: mu_E's)")
    parser.add_argument("--max-steps", type=int, default=None, help="episode limit (default: the collection's)")
    parser.add_argument("--exploration-rate", type=float, default=0.05, help="epsilon-greedy (0.05: 95%% greedy)")
    parser.add_argument("--n-sweeps", type=int, default=300, help="offline Q-learning sweeps (tabular)")
    parser.add_argument("--min-visits", type=int, default=5, help="entries with fewer visits are SGD-filled (tabular)")
    parser.add_argument("--dqn-gradient-steps", type=int, default=10_000, help="offline gradient steps (dqn)")
    parser.add_argument("--seed", type=int, default=0, help="base seed of learners and mu episodes")
    parser.add_argument("--eval-seed", type=int, default=1_000_000, help="first held-out evaluation seed")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument("--workers", type=int, default=1, help="processes running the mu episodes")


def expert_failure_model(expert_dir: Path, expert: dict[str, Any]) -> str:
    """The failure model ``slamirl expert`` learnt with: ``mu_expert.json``'s, else ``offline_report.json``'s.

    Folders written before ``mu_expert.json`` recorded it fall back to ``offline_report.json``
    (the tabular expert), and to ``absorbing``, ``slamirl expert``'s default, when neither says.
    """
    if "failure" in expert:
        return str(expert["failure"])
    report = expert_dir / "offline_report.json"
    if report.is_file():
        return str(read_json(report, "expert offline report").get("failure", "absorbing"))
    return "absorbing"


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl irl``."""
    from rich.console import Console
    from rich.table import Table

    from sb3_slamirl.data import load_transitions
    from sb3_slamirl.data.collect import collection_config
    from sb3_slamirl.expert import ABSORBING_FAILURE_FEATURES, make_env, resolve_dataset
    from sb3_slamirl.irl import IRLConfig, MaxMarginIRL, OfflineDQNLearner, OfflineTabularLearner, absorbing_tail

    console = Console()
    start = time.perf_counter()
    expert = read_json(args.expert / "mu_expert.json", "expert feature expectations (run slamirl expert)")
    mu_expert, gamma = np.asarray(expert["mu"], dtype=np.float64), float(expert["gamma"])
    expert_failure = expert_failure_model(args.expert, expert)
    failure = args.failure or expert_failure
    if failure != expert_failure:
        console.print(f"[yellow]expert learnt with {expert_failure} failure, IRL learners with {failure}[/yellow]")
    absorbing = tuple(float(x) for x in ABSORBING_FAILURE_FEATURES) if failure == "absorbing" else None
    if absorbing is not None:
        # mu_expert.json holds the variable-horizon sums; each failed episode gains the absorbing tail
        mu_expert = mu_expert + absorbing_tail(expert["lengths"], expert["terminated"], gamma, absorbing).mean(axis=0)
    dataset_dir = resolve_dataset(args.data)
    data = load_transitions(dataset_dir)
    env_config = collection_config(dataset_dir)
    if args.max_steps is not None:
        env_config = {**env_config, "max_steps": args.max_steps}
    maps = args.maps or list(dict.fromkeys(expert.get("maps") or env_config.get("maps") or ["map1"]))
    console.print(
        f"mu_E = {np.round(mu_expert, 4).tolist()} (gamma {gamma}, {failure} failure); {len(data)} transitions; "
        f"maps {', '.join(maps)}"
    )

    from sb3_slamirl.episodes import EpisodePool

    env = make_env(env_config, maps[0])  # the learners' spaces; the episodes run in the pool's envs
    pool = EpisodePool(args.workers)
    try:
        if args.learner == "tabular":
            learner: Any = OfflineTabularLearner(
                env,
                data,
                gamma=gamma,
                exploration_rate=args.exploration_rate,
                learn_kwargs={"n_sweeps": args.n_sweeps, "min_visits": args.min_visits},
                absorbing_features=absorbing,
            )
        else:
            learner = OfflineDQNLearner(
                env, data, gamma, args.dqn_gradient_steps, args.exploration_rate, absorbing_features=absorbing
            )
        config = IRLConfig(
            gamma=gamma,
            n_episodes=args.episodes,
            epsilon=args.epsilon,
            max_iterations=args.max_iterations,
            method=args.method,
            n_eval_episodes=args.eval_episodes,
            seed=args.seed,
            eval_seed=args.eval_seed,
            select_by=args.select_by,
            absorbing_features=absorbing,
        )

        def show(record: Any) -> None:
            weights = "random policy" if record.weights is None else f"w = {np.round(record.weights, 3).tolist()}"
            margin = "" if record.margin is None else f", margin {record.margin:.4f} ({record.solver})"
            evaluation = record.evaluation
            console.print(
                f"[bold]iteration {record.iteration}[/bold]: {weights}{margin}; "
                f"mean steps {evaluation['mean_length']:.1f}, |mu - mu_E| {evaluation['mu_distance']:.3f} "
                f"[{time.perf_counter() - start:.0f} s]"
            )

        estimator = MultiMapEstimator(pool, env_config, maps, gamma)
        irl = MaxMarginIRL(learner, env, mu_expert, config, run_dir=args.out, on_iteration=show, estimator=estimator)
        with console.status("IRL running (learning, then measuring mu with the tracker in the loop)"):
            result = irl.run(resume=args.resume)
    finally:
        pool.close()
        env.close()

    seconds = time.perf_counter() - start
    console.print(f"stopped: {result.stop_reason} after {result.n_iterations} iterations, {seconds:.0f} s")
    if result.best is None:
        console.print("[red]no policy was learnt: the random policy already matches mu_E[/red]")
        return 1
    rows = table2(result.best.weights)
    table = Table(title=f"Table 2: weights of iteration {result.best.iteration} (best by {args.select_by})")
    table.add_column("")
    for row in rows:
        table.add_column(row["feature"], justify="right")
    table.add_row("learnt", *(f"{row['learnt']:.4f}" for row in rows))
    table.add_row("paper", *(f"{row['paper']:.4f}" for row in rows))
    console.print(table)
    markdown = table2_markdown(rows)
    write_json(
        args.out / "table2.json",
        {"iteration": result.best.iteration, "select_by": args.select_by, "failure": failure, "rows": rows},
    )
    with atomic_path(args.out / "table2.md") as tmp:
        tmp.write_text(markdown)
    write_json(
        args.out / "summary.json",
        {
            "stop_reason": result.stop_reason,
            "iterations": result.n_iterations,
            "wall_seconds": seconds,
            "best_iteration": result.best.iteration,
            "best_model": str(args.out / result.best.model_path),
            "best_weights": result.best.weights,
            "best_evaluation": result.best.evaluation,
            "final_weights": result.final_weights,
            "final_margin": result.final_margin,
            "method": args.method,
            "learner": args.learner,
            "failure": failure,
            "mu_expert": mu_expert,
        },
    )
    console.print(markdown.splitlines()[-1])
    console.print(f"-> {args.out}")
    return 0
