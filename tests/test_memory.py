"""Memory stays flat when the world changes maps (issue 16): ``scripts/bench_memory.py`` has the figures.

pybullet never frees a visual shape's vertices, so the world reuses its shapes: a map built again costs
nothing, and ``random`` maps are built from a finite set of pieces (``MapSpec.tiled``), so that once
those exist new random maps cost nothing either.
"""

import ctypes

import numpy as np
import pytest

from sb3_slamirl.envs.maps import make_map
from sb3_slamirl.envs.world import CameraWorld


def rss_mb() -> float:
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) / 1024.0 for line in status if line.startswith("VmRSS:"))


@pytest.fixture(scope="module")
def world():
    with CameraWorld("map1", 96, 72) as w:
        yield w


def test_a_map_built_again_reuses_its_shapes(world):
    """Maps built before, fixed or random, create no new visual shape: memory stays flat."""
    specs = [make_map("map1"), make_map("map3"), make_map("random", seed=3)]
    for spec in specs:
        world.set_map(spec)
    image = world.render(*specs[-1].starts["S"])
    created, start = world.vertices_created, rss_mb()
    for _ in range(10):
        for spec in specs:
            world.set_map(spec)
            world.render(*spec.starts["S"])
    assert world.vertices_created == created
    assert rss_mb() - start < 3.0
    assert np.array_equal(world.render(*specs[-1].starts["S"]), image)


def test_new_random_maps_create_no_vertices_once_their_pieces_exist(world):
    """After the first few dozen random maps every piece exists (4,331 vertices in all, the last of them
    from seed 38 of seeds 0-299): 20 new maps, built and seen, create no vertex and leave RSS flat, where
    each new map cost 1.4 MB before its walls and floors were tiled (28 MB for 20)."""
    reference = make_map("map1")

    def rss_on_reference() -> float:
        # RSS swings by 10-30 MiB with the map on show (its bodies' render data): measure it on one map,
        # with the allocator's free memory handed back to the system.
        world.set_map(reference)
        world.render(*reference.starts["S"])
        ctypes.CDLL("libc.so.6").malloc_trim(0)
        return rss_mb()

    before = world.vertices_created
    for seed in range(40):  # warm-up: every piece, the textures and the allocator's first arenas
        world.set_map(make_map("random", seed=seed))
        world.render(*world.map_spec.starts["S"])
    warm = world.vertices_created
    assert warm - before < 6_000, f"{warm - before} vertices for the random maps' pieces"
    start, maps = rss_on_reference(), 20
    for seed in range(1000, 1000 + maps):
        world.set_map(make_map("random", seed=seed))
        world.render(*world.map_spec.starts["S"])
    assert world.vertices_created == warm, f"{world.vertices_created - warm} new vertices over {maps} new maps"
    growth = rss_on_reference() - start
    assert growth < 3.0, f"RSS grew {growth:.2f} MiB over {maps} new random maps"
