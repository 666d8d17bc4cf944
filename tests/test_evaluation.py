"""Fig. 3 statistics, table and plot of ``slamirl evaluate``."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from sb3_slamirl.evaluation import (
    kaplan_meier,
    logrank_p,
    logrank_sentence,
    markdown_table,
    plot_kaplan_meier,
    plot_survival,
)
from sb3_slamirl.survival import Survival


def test_summary_intervals_and_censoring() -> None:
    lengths = np.array([3, 5, 8, 13, 21, 34, 50, 50])
    terminated = np.array([True] * 6 + [False] * 2)
    s = Survival("expert", lengths, terminated, ["map1"] * 8, list(range(8))).summary(n_bootstrap=500)
    assert s["mean"] == pytest.approx(lengths.mean())
    lo, hi = stats.t.interval(0.95, len(lengths) - 1, loc=lengths.mean(), scale=stats.sem(lengths))
    assert s["mean_ci"] == pytest.approx([lo, hi])
    assert s["median"] == pytest.approx(17.0)
    assert s["median_ci"][0] <= s["median"] <= s["median_ci"][1]
    assert s["n_censored"] == 2
    constant = Survival("random", np.array([4, 4]), np.array([True, True])).summary()
    assert constant["mean_ci"] == [4.0, 4.0]


def test_table_and_plot(tmp_path) -> None:
    rows = [
        Survival(name, np.array(x), np.ones(len(x), bool)).summary(n_bootstrap=100)
        for name, x in (("random", [2, 3, 4]), ("expert", [9, 12, 15]), ("irl", [14, 20, 26]))
    ]
    table = markdown_table(rows)
    assert table.count("\n") == 5 and "| irl | 3 | 20.0 |" in table
    png = plot_survival(rows, tmp_path / "fig3.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_command_end_to_end(tmp_path) -> None:
    from sb3_slamirl.commands import main
    from sb3_slamirl.io import read_json, write_json

    data = tmp_path / "data"
    write_json(data / "config.json", {"width": 160, "height": 120, "max_steps": 3, "maps": ["map1"]})
    out = tmp_path / "eval"
    args = ["evaluate", "--agents", "random", "--episodes", "2", "--data", str(data), "--out", str(out)]
    assert main(args) == 0
    summary = read_json(out / "survival.json")["agents"][0]
    assert summary["agent"] == "random" and summary["n"] == 2 and summary["seeds"] == [1000, 1001]
    assert all(1 <= n <= 3 for n in summary["lengths"])
    assert (out / "fig3_steps_to_failure.png").is_file() and "| random | 2 |" in (out / "survival.md").read_text()
    # A missing learnt agent names the command that makes it.
    assert main([*args[:2], "expert", "--expert", str(tmp_path / "none.zip"), *args[3:]]) == 2


def test_kaplan_meier_counts_capped_episodes_as_censored(tmp_path) -> None:
    expert = Survival("expert", np.array([60, 60, 12, 60, 30, 45]), np.array([0, 0, 1, 0, 1, 1], bool)).summary()
    curve = kaplan_meier(expert)
    # By hand: 6 at risk, failures at 12, 30 and 45 with 6, 5 and 4 at risk; the three capped at 60 stay.
    assert curve["steps"] == [0.0, 12.0, 30.0, 45.0, 60.0]
    assert curve["survival"] == pytest.approx([1.0, 5 / 6, 5 / 6 * 4 / 5, 5 / 6 * 4 / 5 * 3 / 4, 0.5])
    assert all(lo <= sv <= hi for lo, sv, hi in zip(curve["low"], curve["survival"], curve["high"]))
    # Counted as failures at the cap, the same episodes would end the curve at 0.
    as_failures = Survival("expert", np.array([60, 60, 12, 60, 30, 45]), np.ones(6, bool)).summary()
    assert kaplan_meier(as_failures)["survival"][-1] == 0.0
    never = Survival("irl", np.array([60, 60]), np.zeros(2, bool)).summary()
    assert kaplan_meier(never)["survival"] == [1.0, 1.0]
    random = Survival("random", np.array([2, 3, 5, 4, 6, 3]), np.ones(6, bool)).summary()
    assert logrank_p(expert, random) < 0.01 < logrank_p(expert, expert)
    assert np.isnan(logrank_p(never, never)) and "undefined" in logrank_sentence(never, never)
    assert "p = 0.0" in logrank_sentence(expert, random) and "different" in logrank_sentence(expert, random)
    assert plot_kaplan_meier([random, expert, never], tmp_path / "km.png").stat().st_size > 1000
