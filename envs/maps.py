"""The four maps of graded difficulty, a seeded procedural map and a diagnostic textureless room.

They mirror the paper's four Gazebo environments (Fig. 4): rooms joined by corridors, each map
with a start ``S`` and goals ``G`` (and ``G2``). Difficulty grows with the share of low-texture
wall and floor a route crosses, and with the sharpness of its turns:

- ``map1``: one textured room with a checkerboard floor; tracking survives almost anything.
- ``map2``: two textured rooms and a short corridor with one plain wall.
- ``map3``: an L-shaped route whose corridors have plain walls and a plain floor, one landmark
  poster at the corner.
- ``map4``: long plain corridors (2 m wide) and two sharp 90° turns between textured rooms;
  only two small posters on the way.
- ``random``: a seeded procedural room with interior walls, mixed textures.
- ``textureless``: a plain room where no tracker can initialise (used by tests).
"""

from __future__ import annotations

import itertools
import math
from collections import deque

import numpy as np

from sb3_slamirl.envs.map_spec import FloorPatch, MapSpec, Wall

MAP_NAMES: tuple[str, ...] = ("map1", "map2", "map3", "map4", "random", "textureless")
"""Every name :func:`make_map` accepts."""

_TEXTURED = tuple(f"poster{i}" for i in range(12)) + tuple(f"brick{i}" for i in range(4))
_PLAIN_WALLS = ("plain_white", "plain_grey", "plain_beige")


def _w(x0: float, y0: float, x1: float, y1: float, texture: str | None) -> Wall:
    return Wall((float(x0), float(y0)), (float(x1), float(y1)), texture)


def _map1() -> MapSpec:
    walls = [
        _w(0, 0, 5, 0, "poster0"),
        _w(5, 0, 10, 0, "poster1"),
        _w(10, 0, 10, 4, "poster2"),
        _w(10, 4, 10, 8, "brick0"),
        _w(10, 8, 5, 8, "poster3"),
        _w(5, 8, 0, 8, "poster4"),
        _w(0, 8, 0, 4, "brick1"),
        _w(0, 4, 0, 0, "poster5"),
        _w(5, 3, 5, 5.5, "poster6"),
    ]
    return MapSpec(
        name="map1",
        walls=walls,
        bounds=(0.0, 10.0, 0.0, 8.0),
        floor_texture="checker0",
        starts={"S": (1.5, 4.0, 0.0)},
        goals={"G": (8.5, 6.5), "G2": (8.5, 1.5)},
    )


def _map2() -> MapSpec:
    walls = [
        # Room A, x 0..6.
        _w(0, 0, 6, 0, "poster0"),
        _w(0, 8, 0, 0, "poster1"),
        _w(6, 8, 0, 8, "poster2"),
        _w(6, 0, 6, 3, "brick0"),
        _w(6, 5.5, 6, 8, "poster3"),
        # Corridor, y 3..5.5: one plain wall.
        _w(6, 3, 10, 3, "plain_white"),
        _w(10, 5.5, 6, 5.5, "poster4"),
        # Room B, x 10..16.
        _w(10, 0, 10, 3, "poster5"),
        _w(10, 5.5, 10, 8, "brick1"),
        _w(10, 0, 16, 0, "poster6"),
        _w(16, 0, 16, 8, "poster7"),
        _w(16, 8, 10, 8, "plain_beige"),
    ]
    return MapSpec(
        name="map2",
        walls=walls,
        bounds=(0.0, 16.0, 0.0, 8.0),
        floor_texture="checker1",
        starts={"S": (1.5, 4.0, 0.0)},
        goals={"G": (14.5, 4.0), "G2": (13.0, 7.0)},
    )


def _map3() -> MapSpec:
    walls = [
        # Room A, 0..6 × 0..6, door east at y 2..4.5.
        _w(0, 0, 6, 0, "poster0"),
        _w(0, 6, 0, 0, "poster1"),
        _w(6, 6, 0, 6, "poster2"),
        _w(6, 0, 6, 2, "brick0"),
        _w(6, 4.5, 6, 6, "poster3"),
        # Corridor east (y 2..4.5) and north (x 9..11.5), plain but for a poster at the corner.
        _w(6, 2, 11.5, 2, "plain_grey"),
        _w(11.5, 2, 11.5, 4.5, "poster8"),
        _w(11.5, 4.5, 11.5, 10, "plain_grey"),
        _w(9, 4.5, 6, 4.5, "plain_white"),
        _w(9, 10, 9, 4.5, "plain_white"),
        # Room B, 7..14 × 10..14, door south at x 9..11.5.
        _w(7, 10, 9, 10, "poster4"),
        _w(11.5, 10, 14, 10, "poster5"),
        _w(7, 14, 7, 10, "brick1"),
        _w(14, 14, 7, 14, "poster6"),
        _w(14, 10, 14, 14, "poster7"),
    ]
    return MapSpec(
        name="map3",
        walls=walls,
        bounds=(0.0, 14.0, 0.0, 14.0),
        floor_texture="plain_floor",
        floor_patches=[FloorPatch((0, 6, 0, 6), "checker0"), FloorPatch((7, 14, 10, 14), "checker2")],
        starts={"S": (2.0, 1.5, math.pi / 2)},
        goals={"G": (12.0, 12.0), "G2": (8.5, 13.0)},
    )


def _map4() -> MapSpec:
    walls = [
        # Room A, 0..5 × 0..5, door east at y 1.5..3.5.
        _w(0, 0, 5, 0, "poster0"),
        _w(0, 5, 0, 0, "poster1"),
        _w(5, 5, 0, 5, "brick0"),
        _w(5, 0, 5, 1.5, "poster2"),
        _w(5, 3.5, 5, 5, "poster3"),
        # Corridor 1 east, y 1.5..3.5, 13 m of plain wall with one small poster.
        _w(5, 1.5, 18, 1.5, "plain_white"),
        _w(10, 3.5, 5, 3.5, "plain_white"),
        _w(11, 3.5, 10, 3.5, "poster8"),
        _w(16, 3.5, 11, 3.5, "plain_white"),
        # Sharp turn north: corridor 2, x 16..18, y 3.5..14.
        _w(18, 1.5, 18, 14, "plain_grey"),
        _w(16, 7, 16, 3.5, "plain_grey"),
        _w(16, 8, 16, 7, "poster9"),
        _w(16, 12, 16, 8, "plain_grey"),
        # Sharp turn west: corridor 3, y 12..14, x 6..16.
        _w(18, 14, 6, 14, "plain_beige"),
        _w(6, 12, 16, 12, "plain_beige"),
        # Room B, 0..6 × 10..16, door east at y 12..14.
        _w(6, 10, 6, 12, "poster4"),
        _w(6, 16, 6, 14, "poster5"),
        _w(0, 10, 6, 10, "brick1"),
        _w(0, 16, 0, 10, "poster6"),
        _w(6, 16, 0, 16, "poster7"),
    ]
    return MapSpec(
        name="map4",
        walls=walls,
        bounds=(0.0, 18.0, 0.0, 16.0),
        floor_texture="plain_floor",
        floor_patches=[FloorPatch((0, 5, 0, 5), "checker0"), FloorPatch((0, 6, 10, 16), "checker1")],
        starts={"S": (2.5, 1.2, math.pi / 2)},
        goals={"G": (3.0, 13.0), "G2": (17.0, 8.0)},
    )


def _textureless() -> MapSpec:
    walls = [
        _w(0, 0, 6, 0, "plain_grey"),
        _w(6, 0, 6, 6, "plain_white"),
        _w(6, 6, 0, 6, "plain_grey"),
        _w(0, 6, 0, 0, "plain_white"),
    ]
    return MapSpec(
        name="textureless",
        walls=walls,
        bounds=(0.0, 6.0, 0.0, 6.0),
        floor_texture="plain_floor",
        starts={"S": (1.5, 3.0, 0.0)},
        goals={"G": (4.5, 4.5)},
    )


def _random_map(seed: int) -> MapSpec:
    """A rectangular hall with axis-aligned interior walls; start and goal in one connected free region."""
    rng = np.random.default_rng(seed)
    # Redraw the layout in the rare case no textured wall has room in front of it for the start.
    while True:
        xmax, ymax = float(rng.integers(10, 17)), float(rng.integers(8, 14))
        textures = list(rng.permutation(_TEXTURED))
        walls: list[Wall] = []

        def texture(pool: list[str] = textures) -> str:
            # Mostly textured, each texture at most once while any remain; some plain stretches.
            if rng.random() < 0.3 or not pool:
                return str(rng.choice(_PLAIN_WALLS))
            return str(pool.pop())

        corners = [(0.0, 0.0), (xmax, 0.0), (xmax, ymax), (0.0, ymax)]
        for (x0, y0), (x1, y1) in zip(corners, corners[1:] + corners[:1]):
            length = math.hypot(x1 - x0, y1 - y0)
            cuts = np.sort(rng.uniform(0, length, size=max(1, int(length // 4))))
            points = [0.0, *cuts.tolist(), length]
            for s0, s1 in itertools.pairwise(points):
                if s1 - s0 > 1e-6:
                    a, b = s0 / length, s1 / length
                    walls.append(
                        _w(x0 + a * (x1 - x0), y0 + a * (y1 - y0), x0 + b * (x1 - x0), y0 + b * (y1 - y0), texture())
                    )
        for _ in range(int(rng.integers(2, 5))):
            length = float(rng.uniform(2.0, 5.0))
            x, y = float(rng.uniform(2.0, xmax - 2.0)), float(rng.uniform(2.0, ymax - 2.0))
            if rng.random() < 0.5:
                walls.append(_w(x, y, min(x + length, xmax - 1.5), y, texture()))
            else:
                walls.append(_w(x, y, x, min(y + length, ymax - 1.5), texture()))
        floor = "checker0" if rng.random() < 0.5 else "plain_floor"
        patches = [] if floor == "checker0" else [FloorPatch((0.0, xmax / 2, 0.0, ymax), "checker1")]
        spec = MapSpec(
            name="random", walls=walls, bounds=(0.0, xmax, 0.0, ymax), floor_texture=floor, floor_patches=patches
        )
        start = _start_facing_texture(spec, rng)
        if start is not None:
            break
    spec.starts["S"] = start
    spec.goals["G"] = _farthest_reachable(spec, start[0], start[1])
    return spec


def _start_facing_texture(spec: MapSpec, rng: np.random.Generator) -> tuple[float, float, float] | None:
    """A pose 3 m in front of a textured wall, facing it with nothing in between, so a tracker can
    initialise there (it then glides towards the wall); None when no wall qualifies."""
    candidates = []
    for wall in spec.walls:
        a, b = np.asarray(wall.start), np.asarray(wall.end)
        length = float(np.linalg.norm(b - a))
        if wall.texture not in _TEXTURED or length < 2.0:
            continue
        mid, normal = (a + b) / 2, np.array([a[1] - b[1], b[0] - a[0]]) / length
        for side in (1.0, -1.0):
            ray = [mid + side * normal * d for d in np.arange(0.4, 4.01, 0.2)]
            if all(spec.is_free(*p) for p in ray):
                x, y = mid + side * normal * 3.0
                candidates.append((float(x), float(y), math.atan2(-side * normal[1], -side * normal[0])))
    return candidates[rng.integers(len(candidates))] if candidates else None


def _farthest_reachable(spec: MapSpec, x: float, y: float) -> tuple[float, float]:
    """The free cell farthest (in 4-connected grid steps) from ``(x, y)`` within its free region."""
    assert spec.occupancy is not None
    free = ~spec.occupancy
    rows, cols = free.shape
    r0, c0 = spec.world_to_cell(x, y)
    dist = np.full(free.shape, -1, dtype=int)
    dist[r0, c0] = 0
    queue = deque([(r0, c0)])
    while queue:
        r, c = queue.popleft()
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < rows and 0 <= cc < cols and free[rr, cc] and dist[rr, cc] < 0:
                dist[rr, cc] = dist[r, c] + 1
                queue.append((rr, cc))
    r1, c1 = np.unravel_index(np.argmax(dist), dist.shape)
    return spec.cell_to_world(int(r1), int(c1))


def make_map(name: str, seed: int = 0) -> MapSpec:
    """Build the map called ``name``.

    :param name: one of :data:`MAP_NAMES`.
    :param seed: seed of the procedural ``random`` map (ignored by the fixed maps).
    :return: a fresh :class:`MapSpec`.
    """
    builders = {"map1": _map1, "map2": _map2, "map3": _map3, "map4": _map4, "textureless": _textureless}
    if name == "random":
        return _random_map(seed)
    if name not in builders:
        raise ValueError(f"unknown map_name {name!r}; valid choices: {list(MAP_NAMES)}")
    return builders[name]()
