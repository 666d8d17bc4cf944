"""Steps to SLAM failure of agents over paired episodes, and the one ``survival.json`` schema.

``slamirl evaluate`` (Fig. 3) and ``slamirl expert --compare-random`` write the same file:
``{"config": env settings, "maps": the maps cycled through, "agents": [Survival.summary(), ...]}``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from sb3_slamirl.io import write_json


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


def write_survival(
    path: str | os.PathLike, config: dict[str, Any], maps: list[str], agents: list[Survival], seed: int
) -> list[dict[str, Any]]:
    """Write ``survival.json``: the env settings, the maps and every agent's :meth:`Survival.summary`.

    :param path: the file.
    :param config: the env settings the episodes ran with.
    :param maps: the maps cycled through.
    :param agents: one :class:`Survival` per agent.
    :param seed: seed of the bootstrap intervals.
    :return: the summaries written.
    """
    summaries = [agent.summary(seed=seed) for agent in agents]
    write_json(path, {"config": config, "maps": list(maps), "agents": summaries})
    return summaries
