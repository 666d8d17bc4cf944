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

import importlib.util
import itertools
import json
import math
from collections import deque
from pathlib import Path

import numpy as np

from sb3_slamirl.envs.map_spec import FloorPatch, MapSpec, Wall

MAP_NAMES: tuple[str, ...] = ("map1", "map2", "map3", "map4", "random", "textureless")
"""Every name :func:`make_map` accepts."""

PAPER_MAPS: tuple[str, ...] = MAP_NAMES[:4]
"""The four hand-made, certified maps of the paper's experiments: ``map1`` to ``map4``."""

_TEXTURED = tuple(f"poster{i}" for i in range(12)) + tuple(f"brick{i}" for i in range(4))
_PLAIN_WALLS = ("plain_white", "plain_grey", "plain_beige")
_RANDOM_DENSITIES = (1.0, 0.5)
"""Texture densities of the random map's textured walls."""


def _w(x0: float, y0: float, x1: float, y1: float, texture: str | None, density: float = 1.0, **kwargs) -> Wall:
    return Wall((float(x0), float(y0)), (float(x1), float(y1)), texture, texture_density=density, **kwargs)


def _box(x0: float, y0: float, x1: float, y1: float, textures: list[str], density: float = 1.0) -> list[Wall]:
    """The four walls of a rectangular room, counter-clockwise from its south wall."""
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return [_w(*p, *q, t, density) for p, q, t in zip(corners, corners[1:] + corners[:1], textures)]


def _map1() -> MapSpec:
    # One textured hall; the goal lies nearly straight ahead: no turn a path follower makes breaks tracking.
    walls = _box(0, 0, 12, 8, ["poster0", "poster1", "poster2", "brick0"])
    return MapSpec(
        name="map1",
        walls=walls,
        bounds=(0.0, 12.0, 0.0, 8.0),
        floor_texture="checker0",
        starts={"S": (1.5, 2.5, 0.0)},
        goals={"G": (9.5, 3.5), "G2": (9.5, 6.0)},
    )


def _map2() -> MapSpec:
    # A textured hall with a partition to pass: the path bends twice, by about 30 degrees.
    walls = _box(0, 0, 13, 6, ["poster0", "poster1", "poster2", "brick0"])
    walls.append(_w(6, 6, 6, 3.5, "poster3"))
    return MapSpec(
        name="map2",
        walls=walls,
        bounds=(0.0, 13.0, 0.0, 6.0),
        floor_texture="checker1",
        starts={"S": (1.5, 3.0, 0.0)},
        goals={"G": (10.5, 4.5), "G2": (11.0, 1.5)},
    )


def _map3() -> MapSpec:
    # An L-shaped hall: the bottom lane ends at a wall of sparse posters, and a 90-degree corner turns
    # into a 3.5 m lane of sparse posters over a plain floor.
    walls = [
        _w(0, 0, 13, 0, "poster0"),
        _w(13, 0, 13, 12, "poster1", 0.15),
        _w(13, 12, 9.5, 12, "poster2", 0.25),
        _w(9.5, 12, 9.5, 6.5, "poster3", 0.25),
        # The inner corner is cut at 45 degrees: a path round it needs no tighter turn than the robot's.
        _w(9.5, 6.5, 8.0, 5, "poster5", 0.3),
        _w(8.0, 5, 0, 5, "poster4"),
        _w(0, 5, 0, 0, "brick0"),
    ]
    return MapSpec(
        name="map3",
        walls=walls,
        bounds=(0.0, 13.0, 0.0, 12.0),
        floor_texture="plain_floor",
        floor_patches=[FloorPatch((0, 9.5, 0, 5), "checker0")],
        starts={"S": (1.5, 2.5, 0.0)},
        goals={"G": (11.25, 10.5), "G2": (11.25, 7.0)},
    )


def _map4() -> MapSpec:
    # A U-shaped hall: two 90-degree corners, the lanes after the first one sparse over a plain floor.
    walls = [
        _w(0, 0, 14, 0, "poster0"),
        _w(14, 0, 14, 14, "poster1", 0.15),
        _w(14, 14, 6, 14, "poster6", 0.2),
        _w(6, 14, 0, 14, "poster2", 0.4),
        _w(0, 14, 0, 9, "brick0", 0.4),
        _w(0, 9, 7.0, 9, "poster3", 0.4),
        # Both inner corners are cut at 45 degrees: a path round them needs no tighter turn than the robot's.
        _w(7.0, 9, 8.5, 7.5, "poster7", 0.4),
        _w(8.5, 7.5, 8.5, 6.5, "poster4", 0.4),
        _w(8.5, 6.5, 7.0, 5, "poster8", 0.4),
        _w(7.0, 5, 0, 5, "poster5"),
        _w(0, 5, 0, 0, "brick1"),
    ]
    return MapSpec(
        name="map4",
        walls=walls,
        bounds=(0.0, 14.0, 0.0, 14.0),
        floor_texture="plain_floor",
        floor_patches=[FloorPatch((0, 8.5, 0, 5), "checker0")],
        starts={"S": (1.5, 2.5, 0.0)},
        goals={"G": (2.5, 11.5), "G2": (11.25, 7.0)},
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

        def texture(pool: list[str] = textures) -> tuple[str, float]:
            # Mostly textured, each texture at most once while any remain, half of them as sparse posters
            # (the texture_density knob); some plain stretches.
            if rng.random() < 0.3 or not pool:
                return str(rng.choice(_PLAIN_WALLS)), 1.0
            return str(pool.pop()), float(rng.choice(_RANDOM_DENSITIES))

        corners = [(0.0, 0.0), (xmax, 0.0), (xmax, ymax), (0.0, ymax)]
        for (x0, y0), (x1, y1) in zip(corners, corners[1:] + corners[:1]):
            length = math.hypot(x1 - x0, y1 - y0)
            cuts = np.sort(rng.uniform(0, length, size=max(1, int(length // 4))))
            points = [0.0, *cuts.tolist(), length]
            for s0, s1 in itertools.pairwise(points):
                if s1 - s0 > 1e-6:
                    a, b = s0 / length, s1 / length
                    walls.append(
                        _w(x0 + a * (x1 - x0), y0 + a * (y1 - y0), x0 + b * (x1 - x0), y0 + b * (y1 - y0), *texture())
                    )
        for _ in range(int(rng.integers(2, 5))):
            length = float(rng.uniform(2.0, 5.0))
            x, y = float(rng.uniform(2.0, xmax - 2.0)), float(rng.uniform(2.0, ymax - 2.0))
            if rng.random() < 0.5:
                walls.append(_w(x, y, min(x + length, xmax - 1.5), y, *texture()))
            else:
                walls.append(_w(x, y, x, min(y + length, ymax - 1.5), *texture()))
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
    """A pose 3 m in front of a fully textured wall, facing it with nothing in between, so a tracker can
    initialise there (it then glides towards the wall); None when no wall qualifies."""
    candidates = []
    for wall in spec.walls:
        a, b = np.asarray(wall.start), np.asarray(wall.end)
        length = float(np.linalg.norm(b - a))
        if wall.texture not in _TEXTURED or wall.texture_density < 1.0 or length < 2.0:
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


def load_map_spec(source: MapSpec | str | Path, seed: int = 0) -> MapSpec:
    """A map from a built-in name, a :class:`MapSpec`, or a file of your own.

    :param source: a name of :data:`MAP_NAMES`; a ``MapSpec``; the path of a ``.json`` file holding
        :meth:`MapSpec.to_dict`'s fields; or the path of a ``.py`` file that defines ``MAP_SPEC``, a
        ``MapSpec`` (see ``docs/env.md`` for an example with the ``texture_density`` knob).
    :param seed: seed of the ``random`` map.
    :raises ValueError: an unknown name, a malformed file or a map whose textures or poses are invalid.
    :raises FileNotFoundError: a path that does not exist.
    """
    if isinstance(source, MapSpec):
        source.check()
        return source
    text = str(source)
    if text in MAP_NAMES:
        return make_map(text, seed=seed)
    path = Path(text)
    if path.suffix not in (".json", ".py"):
        raise ValueError(f"unknown map {text!r}: expected one of {list(MAP_NAMES)} or a .json or .py map file")
    if not path.is_file():
        raise FileNotFoundError(f"map file {path} does not exist")
    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"map file {path} is not valid JSON: {err}") from err
        return MapSpec.from_dict(data)
    module_spec = importlib.util.spec_from_file_location(f"_slamirl_map_{path.stem}", path)
    assert module_spec is not None and module_spec.loader is not None
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    spec = getattr(module, "MAP_SPEC", None)
    if not isinstance(spec, MapSpec):
        raise ValueError(f"map file {path} must define MAP_SPEC, a sb3_slamirl.envs.MapSpec; got {type(spec).__name__}")
    spec.check()
    return spec
