"""Memory stays bounded when the world changes maps (issue 16): ``scripts/bench_memory.py`` has the figures."""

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


def test_new_random_maps_grow_memory_by_their_vertices_only(world):
    """Each new ``random`` map (what an episode on ``random`` builds at its reset, once or a few times)
    costs only what pybullet keeps of its shapes' vertices: about 400 bytes each, 1.4 MB a map, where
    one vertex per quad corner cost 5.6 MB a map before issue 16."""
    for seed in range(3):  # warm-up: textures and the allocator's first arenas
        world.set_map(make_map("random", seed=1000 + seed))
        world.render(*world.map_spec.starts["S"])
    created, start, maps = world.vertices_created, rss_mb(), 25
    for seed in range(maps):
        world.set_map(make_map("random", seed=seed))
        world.render(*world.map_spec.starts["S"])
    new_vertices = world.vertices_created - created
    growth = (rss_mb() - start) * 2**20
    assert new_vertices / maps < 5_000, "a new random map should share its quads' corners"
    assert growth / maps < 2.5 * 2**20, f"{growth / maps / 2**20:.2f} MB per new map"
    assert growth < 700 * new_vertices + 4 * 2**20, f"{growth / 2**20:.1f} MB for {new_vertices} new vertices"
