"""The reproduction report: Table 2, Fig. 3 and Table 3 from the artefacts of ``slamirl reproduce``."""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.stats import fisher_exact

from sb3_slamirl.io import atomic_path, read_json
from sb3_slamirl.navigation.certify import success_table

if TYPE_CHECKING:
    from sb3_slamirl.reproduce import Reproduction

PAPER_TABLE3 = {  # success % over 10 runs (paper, Table 3); the paper has no regular-planner row
    ("map1", "rl"): 90,
    ("map1", "irl"): 100,
    ("map2", "rl"): 80,
    ("map2", "irl"): 90,
    ("map3", "rl"): 80,
    ("map3", "irl"): 70,
    ("map4", "rl"): 60,
    ("map4", "irl"): 80,
}


def table3(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Success counts, rates and Wilson 95 % intervals per (map, planner), with the end reasons and the paper's rate.

    :param results: navigation results (``NavigationResult.to_dict()``).
    """
    return [{**row, "paper_rate": PAPER_TABLE3.get((row["map"], row["planner"]))} for row in success_table(results)]


def table3_markdown(rows: list[dict[str, Any]]) -> str:
    """Table 3 as Markdown, the paper's success % beside ours."""
    lines = [
        "| map | planner | runs | success | failures | success % | Wilson 95 % CI | paper % | mean steps | ended by |",
        "| --- | --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | --- |",
    ]
    for r in rows:
        paper = "–" if r["paper_rate"] is None else f"{r['paper_rate']}"
        reasons = ", ".join(f"{why}: {n}" for why, n in sorted(r["reasons"].items()))
        lines.append(
            f"| {r['map']} | {r['planner']} | {r['runs']} | {r['success']} | {r['failures']} | {100 * r['rate']:.0f} "
            f"| [{100 * r['wilson95'][0]:.0f}, {100 * r['wilson95'][1]:.0f}] | {paper} | {r['mean_steps']:.1f} "
            f"| {reasons} |"
        )
    return "\n".join(lines) + "\n"


def fisher_p(row: dict[str, Any], regular: dict[str, Any]) -> float:
    """Two-sided Fisher's exact test of a planner's successes against the regular planner's on one map.

    :param row: a :func:`table3` row.
    :param regular: the regular planner's row of the same map.
    """
    return float(fisher_exact([[row["success"], row["failures"]], [regular["success"], regular["failures"]]]).pvalue)


def report_data(
    label: str, table2: dict[str, Any], survival: dict[str, Any], rows: list[dict[str, Any]]
) -> dict[str, Any]:
    """The report's numbers, machine-readable (``report.json``): Table 2, Fig. 3 and Table 3.

    :param label: the profile's name.
    :param table2: ``slamirl irl``'s ``table2.json`` (the learnt and the paper's weight of each feature).
    :param survival: ``slamirl evaluate``'s ``survival.json``.
    :param rows: the :func:`table3` rows.
    """
    from sb3_slamirl.evaluation import logrank_p

    agents = {s["agent"]: s for s in survival["agents"]}
    logrank = None
    if {"irl", "expert"} <= set(agents):
        p_value = logrank_p(agents["irl"], agents["expert"])
        logrank = p_value if np.isfinite(p_value) else None
    keys = ("agent", "n", "mean", "mean_ci", "median", "median_ci", "n_censored")
    regular = {r["map"]: r for r in rows if r["planner"] == "regular"}
    table3_rows = []
    for r in rows:
        against = regular.get(r["map"]) if r["planner"] != "regular" else None
        table3_rows.append(
            {
                **{k: r[k] for k in ("map", "planner", "runs", "success", "rate", "wilson95", "reasons", "paper_rate")},
                "fisher_p_vs_regular": None if against is None else fisher_p(r, against),
            }
        )
    return {
        "profile": label,
        "table2": table2,
        "fig3": {
            "agents": [{k: s[k] for k in keys} for s in survival["agents"]],
            "logrank_p_irl_vs_expert": logrank,
        },
        "table3": table3_rows,
    }


def comparisons(rows: list[dict[str, Any]]) -> list[str]:
    """Plain statements of where the SLAM-safe planners did and did not beat the regular one, with a Fisher test."""
    by_map: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        by_map[r["map"]][r["planner"]] = r
    lines = []
    for map_name, planners in sorted(by_map.items()):
        regular = planners.get("regular")
        for name in ("rl", "irl", "irl-rich"):
            safe = planners.get(name)
            if regular is None or safe is None:
                continue
            diff = safe["rate"] - regular["rate"]
            verdict = "beat" if diff > 0 else ("tied with" if diff == 0 else "did worse than")
            rates = f"{100 * safe['rate']:.0f} % vs {100 * regular['rate']:.0f} %"
            if diff != 0:
                # Small run counts: a point difference alone would overstate it.
                p_value = fisher_p(safe, regular)
                significance = "significant" if p_value < 0.05 else "not significant"
                rates += f"; Fisher's exact test p = {p_value:.2f}, {significance} at the 5 % level"
            lines.append(f"- {map_name}: the {name.upper()} SLAM-safe planner {verdict} the regular planner ({rates}).")
    return lines


def fig3_survival_lines(summaries: list[dict[str, Any]], eval_dir: Path, out: Path) -> list[str]:
    """The Kaplan–Meier figure and the log-rank test of IRL against the expert, capped episodes censored."""
    from sb3_slamirl.evaluation import logrank_sentence

    lines = []
    curves = eval_dir / "fig3_kaplan_meier.png"
    if curves.is_file():
        lines += ["", f"![Kaplan–Meier survival]({os.path.relpath(curves, out)})", ""]
    by_agent = {s["agent"]: s for s in summaries}
    if {"irl", "expert"} <= set(by_agent):
        lines.append(logrank_sentence(by_agent["irl"], by_agent["expert"]))
    return lines


def write_report(reproduction: Reproduction, navigation: list[dict[str, Any]]) -> Path:
    """Write ``report.md``, and ``table3.json`` and ``report.json`` beside it; return the report's path."""
    from sb3_slamirl.evaluation import markdown_table
    from sb3_slamirl.io import write_json

    out = reproduction.out
    profile = reproduction.profile
    table2 = (reproduction.irl_dir / "table2.md").read_text()
    irl_summary = read_json(reproduction.irl_dir / "summary.json", "IRL summary")
    survival = read_json(reproduction.eval_dir / "survival.json", "survival table")
    rows = table3(navigation)
    write_json(out / "table3.json", rows)
    table2_data = read_json(reproduction.irl_dir / "table2.json", "Table 2")
    write_json(out / "report.json", report_data(reproduction.label, table2_data, survival, rows))
    fig3 = reproduction.eval_dir / "fig3_steps_to_failure.png"
    lines = [
        "# sb3-slamirl reproduction report",
        "",
        f"Profile: **{reproduction.label}** ({profile.n_transitions} logged transitions at "
        f"{profile.width}×{profile.height}, "
        f"{profile.nav_runs} navigation run(s) per map and planner). Every number below comes from the runs in "
        f"this folder.",
        "",
        "Stages reused from earlier runs: " + (", ".join(reproduction.reused) if reproduction.reused else "none") + ".",
        "",
        "Wall time spent computing each stage, summed over every invocation that computed it (s): "
        + ", ".join(f"{name} {seconds:.0f}" for name, seconds in reproduction.compute_seconds.items())
        + f", total {sum(reproduction.compute_seconds.values()):.0f}. This invocation: "
        + ", ".join(f"{name} {seconds:.0f}" for name, seconds in reproduction.timings.items())
        + ".",
        "",
        "## Table 2: learned reward weights",
        "",
        f"IRL stopped after {irl_summary['iterations']} iterations ({irl_summary['stop_reason']}); the weights "
        f"of iteration {irl_summary['best_iteration']} were chosen (the paper chose by hand; it took 6 to 7 "
        "iterations).",
        "",
        table2,
        "## Fig. 3: steps to SLAM failure",
        "",
        f"![steps to SLAM failure]({os.path.relpath(fig3, out)})",
        "",
        markdown_table(survival["agents"]),
        *fig3_survival_lines(survival["agents"], reproduction.eval_dir, out),
        "The paper's Fig. 3 shows the IRL agent surviving longer than the RL expert.",
        "",
        "## Table 3: goal navigation",
        "",
        "Success: the true position ends within the goal radius before the tracker is LOST. Run k starts from "
        "the map's start jittered by its seed. The paper ran 10 runs per map and had no regular-planner row. "
        "The oracle row is an upper bound, not a robot's planner: it drives on the true pose and simulates each "
        "candidate motion, tracker included, before taking it.",
        "",
        table3_markdown(rows),
        *comparisons(rows),
        "",
    ]
    path = out / "report.md"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))
    return path
