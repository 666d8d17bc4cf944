"""The ablation ladder: every planner of Table 3 and the parts of the SLAM-safe decision, from one run.

Each row is a planner with one configuration of its :class:`~sb3_slamirl.navigation.run.Safety`; every row
drives the same maps and seeds, so a row earns its place only against the rows beside it. A block is a set
of maps: the certified maps the models were made on, and the held-out maps nothing was chosen on. Each
cell holds the successes with a Wilson 95 % interval, Fisher's exact test against the regular planner and
against the row above it; the pooled cell sums the block's maps.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Any

from scipy.stats import fisher_exact

from sb3_slamirl.navigation.certify import wilson_interval
from sb3_slamirl.navigation.run import PLANNER_SAFETY, Safety


@dataclass(frozen=True)
class LadderRow:
    """One row: a planner and, for a SLAM-safe one, the parts of its decision that are on.

    :param name: the row's name, its runs' ``label`` (and, as :attr:`slug`, their file names).
    :param planner: one of :data:`~sb3_slamirl.navigation.run.PLANNERS`.
    :param description: what the row is, for the report.
    :param safety: the SLAM-safe planner's parts; None: the planner's own
        (:data:`~sb3_slamirl.navigation.run.PLANNER_SAFETY`).
    """

    name: str
    planner: str
    description: str
    safety: Safety | None = None

    @property
    def slug(self) -> str:
        """The row's name in file names: ``learnt --no-q`` → ``learnt-no-q``."""
        return "-".join(self.name.replace("--", "").split())


LADDER: tuple[LadderRow, ...] = (
    LadderRow("regular", "regular", "the plain path follower: no safety check"),
    LadderRow("paper", "paper", "the paper's planner: the IRL agent's Q gate (Table 1), detour to the best-aligned"),
    LadderRow("rl", "rl", "the expert's Q with the rules: turn rule, overlap gate, Q ranking, look-ahead"),
    LadderRow("irl", "irl", "the IRL agent's Q (Table 1 state) with the rules"),
    LadderRow("irl-rich", "irl-rich", "the IRL reward over tracked points × last motion, with the rules"),
    LadderRow("rules", "rules", "the rules with --no-q: rl, irl and irl-rich without Q are this one planner"),
    LadderRow(
        "learnt",
        "learnt",
        "the IRL reward's Q over turn change, reversal, predicted overlap, tracked points gates; a failure model "
        "of the same features prices each action's loss probability; no rule",
    ),
    LadderRow(
        "learnt --no-q",
        "learnt",
        "learnt without its Q and failure model: what is left is the look-ahead and loop memory",
        PLANNER_SAFETY["learnt"].without(("q",)),
    ),
    LadderRow(
        "learnt --no-failure-model",
        "learnt",
        "learnt without its failure model: the IRL reward's Q gates, nothing prices",
        PLANNER_SAFETY["learnt"].without(("failure_model",)),
    ),
    LadderRow("learnt+rules", "learnt", "learnt with the hand rules: turn rule, overlap gate, Q ranking", Safety()),
    LadderRow("oracle", "oracle", "upper bound: drives on the truth and simulates its moves; not a robot"),
)
"""The rows, in the order the report compares neighbours."""

_DESCRIPTIONS = {row.name: row.description for row in LADDER}


def _counts(runs: list[dict[str, Any]]) -> tuple[int, int]:
    return sum(bool(r["success"]) for r in runs), len(runs)


def _fisher(a: tuple[int, int], b: tuple[int, int]) -> float:
    """Two-sided Fisher's exact test of successes ``a`` against ``b``, each ``(successes, runs)``."""
    return float(fisher_exact([[a[0], a[1] - a[0]], [b[0], b[1] - b[0]]]).pvalue)


def cell(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Runs, successes, rate, Wilson 95 % interval and how the runs ended, of a set of navigation results.

    :param runs: ``NavigationResult.to_dict()`` results (at least one).
    """
    success, n = _counts(runs)
    reasons: dict[str, int] = defaultdict(int)
    for r in runs:
        reasons[r["reason"]] += 1
    return {
        "runs": n,
        "success": success,
        "rate": success / n,
        "wilson95": list(wilson_interval(success, n)),
        "reasons": dict(sorted(reasons.items())),
    }


def ladder_block(
    name: str, maps: list[str], rows: list[str], results: list[dict[str, Any]], baseline: str = "regular"
) -> dict[str, Any]:
    """One block of the ladder (:mod:`report.json <sb3_slamirl.report>`'s schema).

    :param name: the block's name, e.g. ``"certified maps"``.
    :param maps: its maps, in order.
    :param rows: row names (the results' ``label``), in ladder order; rows without runs are left out.
    :param results: navigation results; those of other maps or rows are ignored.
    :param baseline: the row every other is tested against.
    :raises ValueError: a row with runs on some of the block's maps only.
    """
    by_cell: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in results:
        if r["map_name"] in maps:
            by_cell[(r.get("label") or r["planner"], r["map_name"])].append(r)
    present = [row for row in rows if any((row, m) in by_cell for m in maps)]
    for row in present:
        missing = [m for m in maps if (row, m) not in by_cell]
        if missing:
            raise ValueError(f"ladder row {row!r} has runs on some maps of {name!r} but none on {missing}")
    block_rows = []
    for i, row in enumerate(present):
        cells: dict[str, Any] = {}
        for column in [*maps, "pooled"]:
            runs = by_cell[(row, column)] if column != "pooled" else [r for m in maps for r in by_cell[(row, m)]]

            def runs_of(other: str, column: str = column) -> list[dict[str, Any]]:
                if column != "pooled":
                    return by_cell[(other, column)]
                return [r for m in maps for r in by_cell[(other, m)]]

            entry = cell(runs)
            base = runs_of(baseline) if baseline in present and row != baseline else []
            entry["fisher_p_vs_regular"] = _fisher(_counts(runs), _counts(base)) if base else None
            entry["fisher_p_vs_previous"] = _fisher(_counts(runs), _counts(runs_of(present[i - 1]))) if i else None
            cells[column] = entry
        block_rows.append({"planner": row, "label": row, "description": _DESCRIPTIONS.get(row, ""), "cells": cells})
    return {"name": name, "maps": list(maps), "rows": block_rows}


def best_safe_row(block: dict[str, Any], exclude: tuple[str, ...] = ("regular", "oracle")) -> str | None:
    """The row of ``block`` with the most pooled successes, leaving out ``exclude``; the first in ladder order
    among equals; None when no other row has runs.

    :param block: a :func:`ladder_block`.
    :param exclude: rows that are not SLAM-safe robot planners.
    """
    candidates = [r for r in block["rows"] if r["planner"] not in exclude]
    if not candidates:
        return None
    return max(candidates, key=lambda r: r["cells"]["pooled"]["success"])["planner"]
