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

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from sb3_slamirl.io import atomic_path

AGENTS = ("random", "expert", "irl")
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
            "mean_ci": [mean - half, mean + half],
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
    ax.bar(x, means, yerr=err, capsize=6, color=["#9e9e9e", "#1f77b4", "#d62728"][: len(x)], alpha=0.8)
    rng = np.random.default_rng(0)
    for i, s in enumerate(summaries):
        lengths = np.asarray(s["lengths"], dtype=float)
        ax.scatter(i + rng.uniform(-0.2, 0.2, len(lengths)), lengths, s=8, color="black", zorder=3)
        ax.scatter([i], [s["median"]], marker="_", s=400, color="white", zorder=4)
    ax.set_xticks(x, [s["agent"] for s in summaries])
    ax.set_ylabel("steps until SLAM failure")
    level = round(100 * summaries[0]["confidence"]) if summaries else 95
    ax.set_title(title or f"Steps to SLAM failure (mean, {level} % t-interval; dots: episodes)", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
