"""Top-down matplotlib pictures: a map's floor plan, and a recorded run drawn over it.

:func:`draw_floor_plan` is the one drawing of a floor plan: :meth:`sb3_slamirl.recording.Recorder.save_topdown`
draws runs over it and ``scripts/draw_maps.py`` draws the maps of ``docs/env.md`` with it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.envs.textures import TEXTURES
from sb3_slamirl.io import atomic_path

GT_COLOR = (40, 110, 255)
EST_COLOR = (255, 120, 0)
SAFE_COLOR = (0, 200, 80)
UNSAFE_COLOR = (230, 30, 30)
"""RGB colours of the true and estimated trajectories and of safe and unsafe decisions, in plots and recordings."""


def low_texture(texture: str | None) -> bool:
    """Whether a wall or floor texture gives a tracker little to hold on to (none, or a ``plain_*`` one)."""
    return texture is None or TEXTURES[texture].low_texture


def draw_floor_plan(ax: Any, spec: MapSpec, occupancy: bool = True) -> None:
    """Draw ``spec`` from above on a matplotlib axes.

    Textured floor is wheat; textured wall stretches black and plain ones silver (a wall of
    ``texture_density`` < 1 alternates them); starts are triangles with a heading arrow, goals stars.

    :param ax: the axes.
    :param spec: the map.
    :param occupancy: also shade the occupancy grid (walls inflated by the robot radius).
    """
    from matplotlib.patches import Rectangle

    xmin, xmax, ymin, ymax = spec.bounds
    if occupancy:
        ax.imshow(
            np.ma.masked_equal(np.asarray(spec.occupancy, dtype=float), 0.0),  # free cells stay transparent
            origin="lower",
            extent=(xmin, xmax, ymin, ymax),
            cmap="Greys",
            alpha=0.3,
            vmin=0,
            vmax=1,
        )
    floor = [(spec.bounds, spec.floor_texture), *((p.bounds, p.texture) for p in spec.floor_patches)]
    for (x0, x1, y0, y1), texture in floor:
        if not low_texture(texture):
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="wheat", alpha=0.5, lw=0, zorder=0))
    for wall in spec.walls:
        a, b = np.asarray(wall.start), np.asarray(wall.end)
        for s0, s1, texture in wall.pieces():
            p0, p1 = a + (b - a) * s0 / wall.length, a + (b - a) * s1 / wall.length
            ax.plot(*zip(p0, p1), color="silver" if low_texture(texture) else "black", lw=2.5, solid_capstyle="butt")
    for name, (x, y, yaw) in spec.starts.items():
        ax.annotate("", (x + 0.4 * np.cos(yaw), y + 0.4 * np.sin(yaw)), (x, y), arrowprops={"arrowstyle": "->"})
        ax.plot(x, y, "k^", ms=8)
        ax.annotate(name, (x, y), xytext=(6, -12), textcoords="offset points", fontsize=8)
    for name, (x, y) in spec.goals.items():
        ax.plot(x, y, "*", color="gold", mec="black", ms=14)
        ax.annotate(name, (x, y), xytext=(8, 6), textcoords="offset points", fontsize=8)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")


def save_run_topdown(
    png_path: str | os.PathLike,
    spec: MapSpec | None,
    episodes: Sequence[Any],
    path_xy: np.ndarray | None = None,
    decisions: Sequence[tuple[int, float, float, bool, str]] = (),
    title: str | None = None,
) -> Path:
    """Draw a run from above into a PNG, atomically: floor plan, global path, trajectories, map, decisions.

    :param png_path: the PNG to write.
    :param spec: the floor plan (None: trajectories alone).
    :param episodes: recorded episodes with ``map_spec``, ``gt`` (true positions), ``aligned_est()``,
        ``alignment`` (or None), ``map_points``, ``map_colors`` and ``lost_xy``; those of another map
        than ``spec`` are left out, since drawn on the wrong floor plan they would mislead.
    :param path_xy: the global path, ``(N, 2)``.
    :param decisions: ``(step, x, y, safe, reason)`` of every planner decision.
    :param title: plot title; the map name when None.
    :return: the written path.
    """
    from matplotlib.figure import Figure

    # A bare Figure (no pyplot) leaves the caller's matplotlib backend and figure list alone.
    aspect = 1.0 if spec is None else (spec.bounds[3] - spec.bounds[2]) / (spec.bounds[1] - spec.bounds[0])
    fig = Figure(figsize=(6.0, 6.0 * min(max(aspect, 0.4), 1.6) + 1.0), dpi=120, layout="constrained")
    ax = fig.subplots()
    labelled: set[str] = set()

    def once(label: str) -> str | None:
        """The legend label the first time, None after (one legend entry per kind)."""
        if label in labelled:
            return None
        labelled.add(label)
        return label

    if spec is not None:
        draw_floor_plan(ax, spec)
    if path_xy is not None:
        ax.plot(path_xy[:, 0], path_xy[:, 1], "--", color="purple", lw=1.2, label="global path")
    for episode in episodes:
        if spec is not None and episode.map_spec is not None and episode.map_spec.name != spec.name:
            continue
        if episode.alignment is not None and len(episode.map_points):
            pts = episode.alignment.apply(episode.map_points)
            ax.scatter(pts[:, 0], pts[:, 1], s=2, c=episode.map_colors / 255.0, alpha=0.6, linewidths=0)
        if not episode.gt:
            continue
        gt = np.asarray(episode.gt, dtype=float).reshape(-1, 3)
        est = episode.aligned_est()
        ax.plot(gt[:, 0], gt[:, 1], color=np.array(GT_COLOR) / 255, lw=1.8, label=once("ground truth"))
        ax.plot(est[:, 0], est[:, 1], color=np.array(EST_COLOR) / 255, lw=1.2, label=once("estimate (Sim(3)-aligned)"))
        for x, y in episode.lost_xy:
            ax.plot(x, y, "kx", ms=10, mew=2, label=once("tracking lost"))
    for ok in (True, False):
        pts = np.array([(x, y) for _, x, y, safe, _ in decisions if safe == ok]).reshape(-1, 2)
        if len(pts):
            # Below the trajectories (zorder 2), so a run of safe decisions does not hide the path taken.
            ax.scatter(
                pts[:, 0],
                pts[:, 1],
                s=10 if ok else 30,
                marker="o" if ok else "X",
                color=np.array(SAFE_COLOR if ok else UNSAFE_COLOR) / 255,
                zorder=1.5,
                label="safe decision" if ok else "unsafe decision",
            )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title if title is not None else (spec.name if spec is not None else "run"))
    if ax.get_legend_handles_labels()[0]:
        fig.legend(loc="outside lower center", ncol=3, fontsize=7, frameon=False)
    png_path = Path(png_path)
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    return png_path
