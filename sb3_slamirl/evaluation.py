"""``slamirl evaluate``: steps to SLAM failure of the random, expert and IRL agents (the paper's Fig. 3).

Each agent runs ``n`` seeded episodes with the tracker in the loop, from tracker initialisation
until LOST or the step cap, through :func:`sb3_slamirl.irl.feature_expectations` (whose episode
lengths are the steps to failure). The learnt agents act ε-greedy with 95 % exploitation, as in
the paper. All agents see the same seeds on the same maps, so their episodes are paired.

Episodes cut by the step cap are right-censored: their length is a lower bound on the steps to
failure. They count with their cap length in the mean and median (which thus under-state a
long-lived agent), and the table reports how many there were.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from sb3_slamirl.io import atomic_path, write_json

AGENTS = ("random", "expert", "irl")
_AGENT_COLORS = {"random": "#9e9e9e", "expert": "#1f77b4", "irl": "#d62728"}
DEFAULT_MAPS = ("map1", "map2", "map3", "map4")


@dataclass
class Survival:
    """Steps to SLAM failure of one agent over its episodes.

    :param agent: agent name, e.g. ``"expert"``.
    :param lengths: steps of each episode.
    :param terminated: whether each episode ended by SLAM failure (False: the step cap).
    :param maps: the map of each episode.
    :param seeds: the reset seed of each episode.
    """

    agent: str
    lengths: np.ndarray
    terminated: np.ndarray
    maps: list[str] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)

    def summary(self, confidence: float = 0.95, n_bootstrap: int = 2000, seed: int = 0) -> dict[str, Any]:
        """Mean with a t-interval, median with a bootstrap percentile interval, and the censored count.

        :param confidence: level of both intervals.
        :param n_bootstrap: resamples for the median's interval.
        :param seed: seed of the bootstrap.
        """
        x = np.asarray(self.lengths, dtype=float)
        n = len(x)
        mean = float(x.mean())
        if n > 1 and x.std(ddof=1) > 0:
            half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * x.std(ddof=1) / np.sqrt(n))
        else:
            half = 0.0
        rng = np.random.default_rng(seed)
        medians = np.median(x[rng.integers(0, n, size=(n_bootstrap, n))], axis=1)
        alpha = (1 - confidence) / 2
        return {
            "agent": self.agent,
            "n": n,
            "mean": mean,
            "mean_ci": [max(mean - half, 0.0), mean + half],  # a step count is never negative
            "median": float(np.median(x)),
            "median_ci": [float(np.quantile(medians, alpha)), float(np.quantile(medians, 1 - alpha))],
            "n_censored": int((~np.asarray(self.terminated, dtype=bool)).sum()),
            "confidence": confidence,
            "lengths": x.astype(int).tolist(),
            "terminated": np.asarray(self.terminated, dtype=bool).tolist(),
            "maps": list(self.maps),
            "seeds": list(self.seeds),
        }


def markdown_table(summaries: list[dict[str, Any]]) -> str:
    """A Markdown table of :meth:`Survival.summary` rows.

    :param summaries: one summary per agent.
    """
    level = round(100 * summaries[0]["confidence"]) if summaries else 95
    lines = [
        f"| agent | episodes | mean steps to failure | {level} % CI (t) | median | {level} % CI (bootstrap) "
        "| hit step cap |",
        "| --- | ---: | ---: | --- | ---: | --- | ---: |",
    ]
    for s in summaries:
        lines.append(
            f"| {s['agent']} | {s['n']} | {s['mean']:.1f} | [{s['mean_ci'][0]:.1f}, {s['mean_ci'][1]:.1f}] "
            f"| {s['median']:.1f} | [{s['median_ci'][0]:.1f}, {s['median_ci'][1]:.1f}] | {s['n_censored']} |"
        )
    return "\n".join(lines) + "\n"


def plot_survival(summaries: list[dict[str, Any]], path: str | os.PathLike, title: str | None = None) -> Path:
    """Fig. 3: mean steps to SLAM failure per agent with its interval, and every episode as a dot.

    :param summaries: one summary per agent.
    :param path: the PNG to write (atomically).
    :param title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.0, 3.6), dpi=120)
    x = np.arange(len(summaries))
    means = np.array([s["mean"] for s in summaries])
    err = np.array([[s["mean"] - s["mean_ci"][0], s["mean_ci"][1] - s["mean"]] for s in summaries]).T
    colors = [_AGENT_COLORS.get(s["agent"], "#7f7f7f") for s in summaries]
    ax.bar(x, means, yerr=err, capsize=6, color=colors, alpha=0.6, label="mean, t-interval")
    rng = np.random.default_rng(0)
    for i, s in enumerate(summaries):
        lengths = np.asarray(s["lengths"], dtype=float)
        failed = np.asarray(s["terminated"], dtype=bool)
        jitter = i + rng.uniform(-0.2, 0.2, len(lengths))
        ax.scatter(
            jitter[failed], lengths[failed], s=10, color="black", zorder=3, label="SLAM failure" if i == 0 else None
        )
        ax.scatter(
            jitter[~failed],
            lengths[~failed],
            s=14,
            facecolors="none",
            edgecolors="black",
            zorder=3,
            label="hit the step cap" if i == 0 else None,
        )
        ax.scatter(
            [i],
            [s["median"]],
            marker="D",
            s=40,
            color="white",
            edgecolors="black",
            zorder=4,
            label="median" if i == 0 else None,
        )
    ax.set_xticks(x, [s["agent"] for s in summaries])
    ax.set_ylabel("steps until SLAM failure")
    level = round(100 * summaries[0]["confidence"]) if summaries else 95
    ax.set_title(title or f"Steps to SLAM failure ({level} % intervals; a dot per episode)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def load_agent(name: str, path: str | Path | None, probe_env: Any | None, seed: int) -> Any:
    """The agent called ``name``: a seeded random policy, or a TabularQ loaded from ``path``.

    :param name: ``random``, ``expert`` or ``irl``.
    :param path: the model file of a learnt agent; None uses the default of ``slamirl navigate``.
    :param probe_env: an env whose spaces the random policy samples (unused by the learnt agents).
    :param seed: seed of the random policy.
    :raises FileNotFoundError: naming the command that writes a missing model.
    """
    from sb3_slamirl.irl import RandomPolicy
    from sb3_slamirl.navigation.run import load_model

    if name == "random":
        return RandomPolicy(probe_env.observation_space, probe_env.action_space, seed=seed)
    return load_model("rl" if name == "expert" else "irl", path)


def rollouts(
    agent_name: str,
    model: Any,
    config: dict[str, Any],
    maps: list[str],
    n_episodes: int,
    seed: int,
    recorder: Any = None,
    on_episode: Callable[[int, str, int, bool], None] | None = None,
    pool: Any = None,
) -> Survival:
    """Steps to SLAM failure of ``model`` over ``n_episodes`` episodes cycling through ``maps``.

    Episode ``e`` runs on ``maps[e % len(maps)]`` with reset seed ``seed + e``, so every agent meets
    the same episodes.

    :param agent_name: label of the agent.
    :param model: anything with SB3's ``predict``.
    :param config: env settings (``width``, ``height``, ``max_steps``, ``frames_per_step``,
        ``actuation_noise``), e.g. the collection's ``config.json``.
    :param maps: maps to cycle through.
    :param n_episodes: episodes in all.
    :param seed: seed of episode 0.
    :param recorder: optional :class:`sb3_slamirl.recording.Recorder` the envs log to; recorded
        episodes run in this process, one after another.
    :param on_episode: called after each episode with ``(episode, map, length, terminated)``, for progress.
    :param pool: an :class:`sb3_slamirl.episodes.EpisodePool` running the episodes (default: this process).
    """
    from sb3_slamirl.episodes import EpisodePool, spread
    from sb3_slamirl.expert import make_env
    from sb3_slamirl.irl import feature_expectations

    episodes = spread(maps, n_episodes, seed)

    def report(e: int, part: Any) -> None:
        if on_episode is not None:
            on_episode(e, episodes[e][0], int(part.lengths[0]), bool(part.terminated[0]))

    # Only the lengths matter here, so any discount does; 0.9 is the learners' default.
    if recorder is None:
        with EpisodePool(1) if pool is None else contextlib.nullcontext(pool) as runner:
            parts = runner.expectations(model, config, episodes, gamma=0.9, on_result=report)
    else:
        parts = []
        envs: dict[str, Any] = {}
        try:
            for e, (map_name, episode_seed) in enumerate(episodes):
                if map_name not in envs:
                    envs[map_name] = make_env(config, map_name, recorder=recorder)
                parts.append(feature_expectations(envs[map_name], model, n_episodes=1, gamma=0.9, seed=episode_seed))
                report(e, parts[-1])
        finally:
            for env in envs.values():
                env.close()
    return Survival(
        agent=agent_name,
        lengths=np.array([int(p.lengths[0]) for p in parts]),
        terminated=np.array([bool(p.terminated[0]) for p in parts]),
        maps=[m for m, _ in episodes],
        seeds=[s for _, s in episodes],
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``slamirl evaluate``.

    :param parser: the subcommand's parser.
    """
    parser.add_argument("--agents", nargs="+", default=list(AGENTS), choices=AGENTS, help="agents to compare")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per agent")
    parser.add_argument("--maps", nargs="+", default=None, help="maps cycled through (default: the collection's)")
    parser.add_argument("--seed", type=int, default=1000, help="reset seed of episode 0 (default: unseen by collect)")
    parser.add_argument("--expert", type=Path, default=None, help="expert model (default: slamirl expert's)")
    parser.add_argument("--irl", type=Path, default=None, help="IRL agent model (default: slamirl irl's)")
    parser.add_argument("--data", type=Path, default=None, help="collection folder whose config.json sets the env")
    parser.add_argument("--max-steps", type=int, default=None, help="step cap per episode (default: the collection's)")
    parser.add_argument("--out", type=Path, default=Path("logs/evaluate"), help="output folder")
    parser.add_argument("--record", type=Path, default=None, help="write a rerun recording (.rrd) of every episode")
    parser.add_argument("--workers", type=int, default=1, help="processes running the episodes (not with --record)")


def run(args: argparse.Namespace) -> int:
    """Run ``slamirl evaluate``: rollouts, ``survival.json``, ``survival.md`` and ``fig3_steps_to_failure.png``.

    :param args: parsed arguments.
    """
    from sb3_slamirl.data.collect import collection_config
    from sb3_slamirl.envs import ActiveSlamEnv
    from sb3_slamirl.expert import DEFAULT_DATA

    if args.episodes < 1:
        print(f"slamirl evaluate: error: --episodes must be at least 1, got {args.episodes}")
        return 2
    data_dir = args.data if args.data is not None else DEFAULT_DATA
    config = collection_config(data_dir)
    if args.max_steps is not None:
        config = {**config, "max_steps": args.max_steps}
    maps = args.maps or config.get("maps") or list(DEFAULT_MAPS)
    models: dict[str, Any] = {}
    try:
        # The learnt agents first: a missing model fails before any env is built.
        for name in sorted(args.agents, key=lambda n: n == "random"):
            models[name] = load_agent(name, getattr(args, name, None), None, args.seed) if name != "random" else None
    except FileNotFoundError as err:
        print(f"slamirl evaluate: error: {err}")
        return 2
    if "random" in models:
        probe = ActiveSlamEnv(map_name=maps[0], width=64, height=48, render_mode=None)
        models["random"] = load_agent("random", None, probe, args.seed)
        probe.close()
    models = {name: models[name] for name in args.agents}
    recorder = None
    if args.record is not None:
        from sb3_slamirl.recording import Recorder

        recorder = Recorder(args.record, recording_name=f"evaluate {' '.join(args.agents)}")
    from sb3_slamirl.episodes import EpisodePool

    start = time.perf_counter()
    results = []
    pool = EpisodePool(1 if recorder is not None else args.workers)
    try:
        for name, model in models.items():
            t0 = time.perf_counter()

            def progress(e: int, map_name: str, length: int, failed: bool, name: str = name) -> None:
                ended = "SLAM lost" if failed else "step cap"
                print(f"  {name} episode {e + 1}/{args.episodes} on {map_name}: {length} steps ({ended})", flush=True)

            results.append(rollouts(name, model, config, maps, args.episodes, args.seed, recorder, progress, pool))
            s = results[-1]
            print(
                f"{name}: median {np.median(s.lengths):.1f}, mean {s.lengths.mean():.1f} steps to SLAM failure over "
                f"{len(s.lengths)} episodes ({int((~s.terminated).sum())} hit the step cap), "
                f"{time.perf_counter() - t0:.0f} s",
                flush=True,
            )
    finally:
        pool.close()
        if recorder is not None:
            recorder.close()
    summaries = [r.summary(seed=args.seed) for r in results]
    write_json(args.out / "survival.json", {"config": config, "maps": maps, "agents": summaries})
    table = markdown_table(summaries)
    with atomic_path(args.out / "survival.md") as tmp:
        tmp.write_text(table)
    png = plot_survival(summaries, args.out / "fig3_steps_to_failure.png")
    print(table, end="")
    print(f"-> {args.out / 'survival.json'}, {args.out / 'survival.md'}, {png} ({time.perf_counter() - start:.0f} s)")
    return 0
