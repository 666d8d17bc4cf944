"""Write ``docs/results.md`` and the README's short results table from ``docs/results/*_report.json``.

    python scripts/write_results_docs.py           # rewrite both
    python scripts/write_results_docs.py --check   # exit 1 if either differs from what it would write

Every figure in those two places comes from the published reports (``slamirl reproduce``'s
``report.json``, copied to ``docs/results/<profile>_report.json``), never from a hand-edited table:
``tests/test_docs.py`` fails when they disagree. The README's table lies between
:data:`BEGIN` and :data:`END`. A report may lack any key (older reports have only ``table2``,
``fig3`` and ``table3``; a stage may have no figure): what is missing is left out or shown as ``–``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
RESULTS_DIR = REPO / "docs" / "results"
RESULTS_MD = REPO / "docs" / "results.md"
README = REPO / "README.md"
BEGIN = "<!-- results:begin -->"
END = "<!-- results:end -->"

PLANNER_ORDER = (
    "regular",
    "paper",
    "rl",
    "irl",
    "irl-rich",
    "rules",
    "learnt",
    "learnt --no-q",
    "learnt --no-failure-model",
    "learnt+rules",
    "oracle",
)
"""The ladder's order, for reports that list Table 3 as rows (``table3``) rather than as ladder blocks."""

PLANNER_LABELS = {
    "regular": "regular (plain path follower)",
    "rl": "rl (the expert's Q)",
    "irl": "irl (Table 1 state)",
    "irl-rich": "irl-rich (tracked points × last motion)",
    "oracle": "oracle (upper bound)",
}
"""Labels for ``table3`` rows, which carry none; ladder rows bring their own ``label``."""

FIGURES = (("fig3_kaplan_meier.png", "Kaplan–Meier survival"), ("fig3_steps_to_failure.png", "steps to SLAM failure"))
"""Fig. 3's pictures, looked for as ``docs/results/img/<profile>_<name>``."""

PUBLISHED = "published_as"
"""Key :func:`load_reports` adds to each report: the name it was published under."""

STAGES = ("collect", "expert", "irl", "evaluate", "navigate", "total")
DASH = "–"


REPEATABILITY = [
    "## What repeats",
    "",
    "On one machine a reproduction repeats exactly: every stage is seeded, the tracker is deterministic,",
    "and a worker's results do not depend on which worker ran it (collections with 1 and 2 workers wrote",
    "the same chunks byte for byte; this 4,000-transition collection and one made at an earlier commit gave",
    "the same Table 2 weights to every printed digit; a certification run twice gave the same runs step",
    "for step). Another machine repeats only statistically: its collected data differ (why is not",
    "measured; floating-point differences between CPUs in rendering or OpenCV, which a tracker that keeps",
    "or loses one more point turns into another episode, are the likely cause). Measured once, on another",
    "2-core machine at an earlier commit: Table 2's cosine to the paper's weights 0.868 against 0.855 here,",
    "and Table 3 cells that differed by up to 25 points (the regular planner on map2: 85 % there, 60 % in",
    "the table then published), about what the Wilson intervals of 20 runs (±15 to ±20 points) allow.",
    "Read a cell's interval, not its point.",
    "",
]
"""A fixed section: what the reports' figures do and do not promise on another machine."""


def _order(planner: str) -> int:
    return PLANNER_ORDER.index(planner) if planner in PLANNER_ORDER else len(PLANNER_ORDER)


def published_name(report: dict[str, Any]) -> str:
    """The name a report was published under (``docs/results/<name>_report.json``), else its profile's."""
    return str(report.get(PUBLISHED, report.get("profile", "?")))


def load_reports(results_dir: Path = RESULTS_DIR) -> list[dict[str, Any]]:
    """Every ``*_report.json`` of ``results_dir``: the one published as ``full`` first, then by file name.

    Each report gets its published name under :data:`PUBLISHED`: a second robot's full reproduction is
    published beside the first under another name (``full_fps2``), with the same profile.

    :param results_dir: the folder of the published reports.
    """
    reports = []
    for path in sorted(results_dir.glob("*_report.json")):
        report = json.loads(path.read_text())
        name = path.name.removesuffix("_report.json")
        report.setdefault("profile", name)
        report[PUBLISHED] = name
        reports.append(report)
    return sorted(reports, key=lambda r: r[PUBLISHED] != "full")


def percent(rate: Any) -> str:
    """A success rate in [0, 1] as a whole percentage, ``–`` when unknown."""
    return DASH if not isinstance(rate, (int, float)) else f"{round(100 * rate)} %"


def interval(bounds: Any) -> str:
    """A Wilson interval in [0, 1] as ``[lo, hi]`` in whole percent, empty when unknown."""
    if not isinstance(bounds, (list, tuple)) or len(bounds) != 2 or None in bounds:
        return ""
    return f" [{round(100 * bounds[0])}, {round(100 * bounds[1])}]"


def p_value(p: Any) -> str:
    """A p value: two decimals from 0.01, one significant digit below, ``< 0.0001`` below that."""
    if not isinstance(p, (int, float)) or math.isnan(p):
        return DASH
    if p < 1e-4:
        return "< 0.0001"
    return f"{p:.2f}" if p >= 0.01 else f"{p:.1g}"


def number(x: Any, digits: int = 1) -> str:
    """A float with ``digits`` decimals, ``–`` when unknown."""
    return DASH if not isinstance(x, (int, float)) else f"{x:.{digits}f}"


def row(cells: list[str]) -> str:
    """One Markdown table row."""
    return "| " + " | ".join(cells) + " |"


def label(ladder_row: dict[str, Any]) -> str:
    """A ladder row's label, else its planner's name."""
    return ladder_row.get("label") or ladder_row.get("planner", "?")


def cell_text(cell: dict[str, Any] | None) -> str:
    """A ladder cell: its success rate with its Wilson interval, ``–`` for a cell the block lacks."""
    if not cell:
        return DASH
    return percent(cell.get("rate")) + interval(cell.get("wilson95"))


def ladder_blocks(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Table 3 as ladder blocks: the report's own, or one block built from its ``table3`` rows.

    :param report: one parsed report.
    """
    blocks = (report.get("ladder") or {}).get("blocks")
    if blocks:
        return blocks
    rows = report.get("table3") or []
    maps = list(dict.fromkeys(r["map"] for r in rows if "map" in r))
    planners = list(dict.fromkeys(r["planner"] for r in rows if "planner" in r))
    planners.sort(key=_order)
    block_rows = []
    for planner in planners:
        cells = {r["map"]: r for r in rows if r.get("planner") == planner and "map" in r}
        block_rows.append({"planner": planner, "label": PLANNER_LABELS.get(planner, planner), "cells": cells})
    return [{"name": "Table 3", "maps": maps, "rows": block_rows}] if block_rows else []


def paper_rates(report: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The paper's Table 3 success rates (percent) by planner and map, from ``table3``'s ``paper_rate``."""
    rates: dict[str, dict[str, Any]] = {}
    for r in report.get("table3") or []:
        if r.get("paper_rate") is not None and "map" in r and "planner" in r:
            rates.setdefault(r["planner"], {})[r["map"]] = r["paper_rate"]
    return rates


def render_block(block: dict[str, Any], paper: dict[str, dict[str, Any]]) -> list[str]:
    """One ladder block: success with Wilson intervals, Fisher's p values, and how the failures ended."""
    maps = list(block.get("maps") or [])
    rows = block.get("rows") or []
    pooled = any("pooled" in (r.get("cells") or {}) for r in rows)
    columns = maps + (["pooled"] if pooled else [])
    lines = [f"### {block.get('name', 'Table 3')}", ""]
    lines += [row(["planner", *columns]), row(["---"] * (len(columns) + 1))]
    for r in rows:
        cells = r.get("cells") or {}
        lines.append(row([label(r), *(cell_text(cells.get(c)) for c in columns)]))
    for planner, by_map in sorted(paper.items(), key=lambda item: _order(item[0])):
        if any(m in by_map for m in maps):
            name = f"the paper's {planner} planner (its Table 3)"
            lines.append(row([name, *(f"{by_map[m]} %" if m in by_map else DASH for m in maps), *([DASH] * pooled)]))
    runs = sorted({((r.get("cells") or {}).get(m) or {}).get("runs") for r in rows for m in maps} - {None})
    runs_text = " or ".join(str(n) for n in runs) if runs else "the"
    pooled_text = "; pooled: over the block's maps" if pooled else ""
    lines += ["", f"Success of {runs_text} runs per map and planner{pooled_text}; Wilson 95 % intervals."]

    def p_pair(cell: dict[str, Any] | None) -> str:
        if not cell:
            return DASH
        pair = [p_value(cell.get("fisher_p_vs_regular"))]
        if "fisher_p_vs_previous" in cell:
            pair.append(p_value(cell.get("fisher_p_vs_previous")))
        return " / ".join(pair)

    tested = [
        r
        for r in rows
        if any((c or {}).get("fisher_p_vs_regular") is not None for c in (r.get("cells") or {}).values())
    ]
    if tested:
        has_previous = any("fisher_p_vs_previous" in (c or {}) for r in rows for c in (r.get("cells") or {}).values())
        against = "the regular planner / the row above" if has_previous else "the regular planner"
        lines += ["", f"Fisher's exact test, p against {against}:", ""]
        lines += [row(["planner", *columns]), row(["---"] * (len(columns) + 1))]
        for r in tested:
            cells = r.get("cells") or {}
            lines.append(row([label(r), *(p_pair(cells.get(c)) for c in columns)]))

    def failures(cell: dict[str, Any] | None) -> str:
        if not cell or not isinstance(cell.get("reasons"), dict):
            return DASH
        ended = [f"{reason} {n}" for reason, n in cell["reasons"].items() if reason != "goal reached" and n]
        return ", ".join(ended) or "none"

    if any(isinstance((c or {}).get("reasons"), dict) for r in rows for c in (r.get("cells") or {}).values()):
        lines += ["", "How the failed runs ended:", "", row(["planner", *maps]), row(["---"] * (len(maps) + 1))]
        for r in rows:
            cells = r.get("cells") or {}
            lines.append(row([label(r), *(failures(cells.get(m)) for m in maps)]))
    return [*lines, ""]


def table2_parts(table2: dict[str, Any]) -> tuple[list[str], list[Any], list[Any], dict[str, Any]]:
    """Feature names, learnt and paper weights, and the loop's figures, from either schema of ``table2``."""
    if "rows" in table2:  # reports written before the ladder schema
        rows = table2["rows"]
        names = [r.get("feature", "?") for r in rows]
        learnt = [r.get("learnt") for r in rows]
        paper = [r.get("paper") for r in rows]
        extra = {"best_iteration": table2.get("iteration"), "select_by": table2.get("select_by")}
    else:
        names = list(table2.get("features") or [])
        learnt = list(table2.get("learnt") or [])
        paper = list(table2.get("paper") or [])
        extra = {k: table2.get(k) for k in ("iterations", "best_iteration", "stop_reason")}
    cosine = table2.get("cosine")
    if cosine is None and learnt and len(learnt) == len(paper) and None not in learnt + paper:
        norm = math.sqrt(sum(x * x for x in learnt)) * math.sqrt(sum(x * x for x in paper))
        cosine = sum(a * b for a, b in zip(learnt, paper)) / norm if norm else None
    return names, learnt, paper, {**extra, "cosine": cosine}


def render_table2(table2: dict[str, Any]) -> list[str]:
    names, learnt, paper, extra = table2_parts(table2)
    if not names:
        return []
    lines = ["### Table 2: learnt reward weights", ""]
    lines += [row(["weights", *names]), row(["---", *["---:"] * len(names)])]
    lines.append(row(["learnt", *(number(w, 4) for w in learnt)]))
    lines.append(row(["paper", *(number(w, 4) for w in paper)]))
    facts = [f"cosine(learnt, paper) = {number(extra['cosine'], 3)}"]
    if extra.get("best_iteration") is not None:
        facts.append(f"weights of iteration {extra['best_iteration']}")
    if extra.get("iterations") is not None:
        facts.append(f"{extra['iterations']} iterations")
    if extra.get("stop_reason"):
        facts.append(f"stopped: {extra['stop_reason']}")
    return [*lines, "", "; ".join(facts) + ".", ""]


def render_fig3(fig3: dict[str, Any], profile: str, results_dir: Path) -> list[str]:
    agents = fig3.get("agents") or []
    if not agents:
        return []
    lines = ["### Fig. 3: steps to SLAM failure", ""]
    for name, alt in FIGURES:
        if (results_dir / "img" / f"{profile}_{name}").is_file():
            lines += [f"![{alt}]({results_dir.name}/img/{profile}_{name})", ""]
    lines += [
        row(["agent", "episodes", "mean", "95 % CI (t)", "median", "95 % CI (bootstrap)", "hit the step cap"]),
        row(["---", "---:", "---:", "---", "---:", "---", "---:"]),
    ]
    for a in agents:
        ci = a.get("mean_ci") or [None, None]
        mci = a.get("median_ci") or [None, None]
        lines.append(
            row(
                [
                    str(a.get("agent", "?")),
                    str(a.get("n", DASH)),
                    number(a.get("mean")),
                    f"[{number(ci[0])}, {number(ci[1])}]",
                    number(a.get("median")),
                    f"[{number(mci[0])}, {number(mci[1])}]",
                    str(a.get("n_censored", DASH)),
                ]
            )
        )
    tests = (
        ("irl", "expert", "logrank_p_irl_vs_expert"),
        ("learnt", "learnt-expert", "logrank_p_learnt_vs_learnt_expert"),
    )
    tail = [
        f"Log-rank test of {agent} against {reference} (the same state), capped episodes censored: "
        f"p = {p_value(fig3[key])}."
        for agent, reference, key in tests
        if fig3.get(key) is not None
    ]
    return [*lines, "", *(line for test in tail for line in (test, ""))]


def render_fig4(fig4: dict[str, Any], profile: str, results_dir: Path) -> list[str]:
    """Fig. 4 of each ladder block: the regular planner's runs beside the best SLAM-safe row's."""
    lines = []
    for block, figure in fig4.items():
        name = f"{profile}_{figure.get('png', '')}"
        if (results_dir / "img" / name).is_file():
            rows = " and ".join(figure.get("rows") or [])
            lines += [f"### Fig. 4, {block}: {rows}", "", f"![Fig. 4, {block}]({results_dir.name}/img/{name})", ""]
    return lines


def provenance_line(report: dict[str, Any]) -> str:
    """The report's one provenance line: the only line of these docs that may name a commit."""
    prov = report.get("provenance")
    if not isinstance(prov, dict):
        return "Provenance: not recorded (the report predates provenance records)."
    parts = []
    if prov.get("commit"):
        parts.append(f"commit {prov['commit']}" + (" (with uncommitted changes)" if prov.get("dirty") else ""))
    fingerprint = prov.get("code_fingerprint")
    if isinstance(fingerprint, dict) and fingerprint:  # hex digests that read as commits: the JSON holds them
        parts.append(f"Fingerprints of the deciding code ({', '.join(fingerprint)}) in the report's JSON")
    machine = [str(prov[k]) for k in ("cpu", "platform") if prov.get(k)]
    if prov.get("cores"):
        machine.append(f"{prov['cores']} cores")
    if prov.get("python"):
        machine.append(f"Python {prov['python']}")
    if machine:
        parts.append("; ".join(machine))
    versions = prov.get("versions")
    if isinstance(versions, dict) and versions:
        parts.append(", ".join(f"{k} {v}" for k, v in versions.items()))
    if prov.get("started") or prov.get("finished"):
        parts.append(f"from {prov.get('started') or '?'} to {prov.get('finished') or '?'}")
    return "Provenance: " + (". ".join(parts) if parts else "not recorded") + "."


def render_settings(report: dict[str, Any]) -> list[str]:
    settings = (report.get("provenance") or {}).get("settings")
    if not isinstance(settings, dict):
        return []
    plain = [f"`{k}` {v}" for k, v in settings.items() if not isinstance(v, (dict, list))]
    return [f"Settings: {', '.join(plain)}.", ""] if plain else []


def render_report(report: dict[str, Any], results_dir: Path = RESULTS_DIR) -> list[str]:
    """One report's section of ``docs/results.md``.

    :param report: one parsed report.
    :param results_dir: where its pictures are looked for.
    """
    profile, name = str(report.get("profile", "?")), published_name(report)
    title = f"The {profile} profile" if name == profile else f"`{name}`: the {profile} profile for another robot"
    lines = [f"## {title}", "", provenance_line(report), ""]
    source = results_dir / f"{name}_report.md"  # its files are published under its name
    if source.is_file():
        lines += [f"The report itself: [`{results_dir.name}/{source.name}`]({results_dir.name}/{source.name}).", ""]
    lines += render_settings(report)
    seconds = report.get("stage_seconds")
    if isinstance(seconds, dict) and seconds:
        keys = [k for k in STAGES if k in seconds] + [k for k in seconds if k not in STAGES]
        lines += ["Computing time of each stage (s):", "", row(keys), row(["---:"] * len(keys))]
        lines += [row([number(seconds[k], 0) for k in keys]), ""]
    reused = report.get("reused")
    if reused:
        lines += ["Reused from earlier runs:", ""]
        for item in reused:
            where = f" from `{item['source']}`" if item.get("source") else ""
            lines.append(f"- {item.get('what', '?')}: {item.get('count', '?')}{where}")
        lines.append("")
    paper = paper_rates(report)
    for block in ladder_blocks(report):
        lines += render_block(block, paper)
    lines += render_fig4(report.get("fig4") or {}, name, results_dir)
    lines += render_table2(report.get("table2") or {})
    lines += render_fig3(report.get("fig3") or {}, name, results_dir)
    return lines


def render_results(reports: list[dict[str, Any]], results_dir: Path = RESULTS_DIR) -> str:
    """The whole of ``docs/results.md``.

    :param reports: as :func:`load_reports` gives them.
    :param results_dir: where their pictures are looked for.
    """
    lines = [
        "# Results",
        "",
        "<!-- Generated by scripts/write_results_docs.py from docs/results/*_report.json: do not edit. -->",
        "",
        "What `slamirl reproduce` measured, per published profile. Success in Table 3: the true position",
        "within 0.5 m of the goal before the tracker is LOST. The oracle is an upper bound, not a robot's",
        "planner: it drives on the true pose and simulates each candidate motion before taking it.",
        "What else was measured on the way, and what did not work, is in [ablations.md](ablations.md).",
        "",
    ]
    if not reports:
        lines += ["No report has been published yet (`docs/results/` holds none).", ""]
    for report in reports:
        lines += render_report(report, results_dir)
    lines += REPEATABILITY
    return "\n".join(lines).rstrip("\n") + "\n"


def render_readme_block(reports: list[dict[str, Any]]) -> str:
    """The README's short results table, from the first report (the full profile's where there is one).

    :param reports: as :func:`load_reports` gives them.
    """
    if not reports:
        return "No results have been published yet.\n"
    report = reports[0]
    blocks = ladder_blocks(report)[:2]
    paper = paper_rates(report)
    # One table, the blocks side by side: each block's maps, then its pooled column where it has several.
    columns = [(i, m) for i, block in enumerate(blocks) for m in [*(block.get("maps") or []), "pooled"]]
    columns = [(i, m) for i, m in columns if m != "pooled" or len(blocks[i].get("maps") or []) > 1]

    def head(i: int, m: str) -> str:
        return f"{blocks[i].get('name', 'Table 3')}, pooled" if m == "pooled" else m

    lines = [row(["planner", *(head(i, m) for i, m in columns)]), row(["---", *["---:"] * len(columns)])]
    by_label = [{label(r): r for r in block.get("rows") or []} for block in blocks]
    for name in by_label[0] if by_label else []:
        rates = []
        for i, m in columns:
            cells = (by_label[i].get(name) or {}).get("cells") or {}
            rates.append(percent((cells.get(m) or {}).get("rate")))
        lines.append(row([name, *rates]))
    if "irl" in paper and blocks:
        lines.append(
            row(
                [
                    "the paper's IRL planner (its Table 3)",
                    *(f"{paper['irl'][m]} %" if i == 0 and m in paper["irl"] else DASH for i, m in columns),
                ]
            )
        )
    lines.append("")
    *_, extra = table2_parts(report.get("table2") or {})
    facts = []
    if extra.get("cosine") is not None:
        facts.append(f"the learnt reward weights point the paper's way (cosine {number(extra['cosine'], 3)})")
    agents = (report.get("fig3") or {}).get("agents") or []
    if agents:
        means = ", ".join(f"{a.get('agent')} {number(a.get('mean'))}" for a in agents)
        facts.append(f"mean steps to SLAM failure: {means}")
    if facts:
        lines += [f"Profile `{report.get('profile', '?')}`: " + "; ".join(facts) + ".", ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def replace_block(text: str, block: str) -> str:
    """``text`` with what lies between :data:`BEGIN` and :data:`END` replaced by ``block``.

    :raises ValueError: the markers are missing or out of order.
    """
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the README has no {BEGIN} ... {END} block")
    return text[: start + len(BEGIN)] + "\n" + block + text[end:]


def readme_block(text: str) -> str:
    """What lies between the markers of ``text`` (the README's generated table).

    :raises ValueError: the markers are missing or out of order.
    """
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the README has no {BEGIN} ... {END} block")
    return text[start + len(BEGIN) + 1 : end]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a file is out of date")
    args = parser.parse_args()
    reports = load_reports()
    wanted = {
        RESULTS_MD: render_results(reports),
        README: replace_block(README.read_text(), render_readme_block(reports)),
    }
    stale = [path for path, text in wanted.items() if not path.is_file() or path.read_text() != text]
    if args.check:
        for path in stale:
            print(f"{path.relative_to(REPO)} is out of date: run python scripts/write_results_docs.py", file=sys.stderr)
        return 1 if stale else 0
    for path in stale:
        path.write_text(wanted[path])
        print(f"wrote {path.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
