"""Floor plans: walls, occupancy grid and named start/goal poses, shared by the world and the planners."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Wall:
    """A vertical wall segment from ``start`` to ``end`` (metres, world frame) with a texture name.

    ``texture`` names a generated texture; ``None`` means an untextured (flat grey) wall.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    texture: str | None
    height: float = 2.5
    thickness: float = 0.1


@dataclass(frozen=True)
class FloorPatch:
    """A floor rectangle ``(xmin, xmax, ymin, ymax)`` carrying its own texture over the base floor."""

    bounds: tuple[float, float, float, float]
    texture: str | None


@dataclass
class MapSpec:
    """Everything a map defines: its walls, floor, occupancy grid and named locations.

    :param name: map name, e.g. ``"map1"``.
    :param walls: wall segments.
    :param bounds: ``(xmin, xmax, ymin, ymax)`` of the floor, metres.
    :param floor_texture: texture name of the floor, or ``None`` for a plain floor.
    :param starts: named start poses ``(x, y, yaw_rad)``.
    :param goals: named goal positions ``(x, y)``.
    :param resolution: occupancy cell size in metres.
    :param occupancy: bool grid, ``occupancy[row, col]`` is True where a wall (inflated by the
        robot radius) blocks; row ``i`` spans ``y = ymin + i * resolution``, column ``j`` spans
        ``x = xmin + j * resolution``. Filled by :meth:`rasterize` when not given.
    :param robot_radius: radius used to inflate walls in the occupancy grid, metres.
    :param floor_patches: floor rectangles drawn over the base floor with their own texture, e.g.
        a checkerboard room next to a plain corridor.
    """

    name: str
    walls: list[Wall]
    bounds: tuple[float, float, float, float]
    floor_texture: str | None = None
    starts: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    goals: dict[str, tuple[float, float]] = field(default_factory=dict)
    resolution: float = 0.1
    robot_radius: float = 0.2
    occupancy: np.ndarray | None = None
    floor_patches: list[FloorPatch] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.occupancy is None:
            self.occupancy = self.rasterize()

    def rasterize(self) -> np.ndarray:
        """Occupancy grid of the walls inflated by ``robot_radius`` (and the floor's border)."""
        xmin, xmax, ymin, ymax = self.bounds
        cols = round((xmax - xmin) / self.resolution)
        rows = round((ymax - ymin) / self.resolution)
        xs = xmin + (np.arange(cols) + 0.5) * self.resolution
        ys = ymin + (np.arange(rows) + 0.5) * self.resolution
        px, py = np.meshgrid(xs, ys)
        occupied = np.zeros((rows, cols), dtype=bool)
        for wall in self.walls:
            a = np.asarray(wall.start, dtype=float)
            b = np.asarray(wall.end, dtype=float)
            ab = b - a
            t = np.clip(((px - a[0]) * ab[0] + (py - a[1]) * ab[1]) / max(ab @ ab, 1e-12), 0.0, 1.0)
            dist = np.hypot(px - (a[0] + t * ab[0]), py - (a[1] + t * ab[1]))
            occupied |= dist <= wall.thickness / 2 + self.robot_radius
        margin = self.robot_radius
        occupied |= (px < xmin + margin) | (px > xmax - margin) | (py < ymin + margin) | (py > ymax - margin)
        return occupied

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """``(row, col)`` of the cell holding world point ``(x, y)``."""
        xmin, _, ymin, _ = self.bounds
        return int(np.floor((y - ymin) / self.resolution)), int(np.floor((x - xmin) / self.resolution))

    def cell_to_world(self, row: int, col: int) -> tuple[float, float]:
        """World ``(x, y)`` of the centre of cell ``(row, col)``."""
        xmin, _, ymin, _ = self.bounds
        return xmin + (col + 0.5) * self.resolution, ymin + (row + 0.5) * self.resolution

    def is_free(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies inside the floor and outside every inflated wall."""
        row, col = self.world_to_cell(x, y)
        assert self.occupancy is not None
        rows, cols = self.occupancy.shape
        return 0 <= row < rows and 0 <= col < cols and not bool(self.occupancy[row, col])
