import cv2
import numpy as np
import pytest

from sb3_slamirl.envs.maps import MAP_NAMES, make_map
from sb3_slamirl.envs.textures import TEXTURES, texture_path
from sb3_slamirl.envs.world import FAR_M, CameraWorld


@pytest.fixture(scope="module")
def world():
    with CameraWorld("map1", 96, 72) as w:
        yield w


def test_render_is_rgb_uint8_and_deterministic(world):
    image = world.render(1.5, 4.0, 0.0)
    assert image.shape == (72, 96, 3) and image.dtype == np.uint8
    assert np.array_equal(image, world.render(1.5, 4.0, 0.0))
    assert image.std() > 20, "a textured room should not render flat"


def test_camera_matrix_and_pose_reproject_the_rendered_geometry(world):
    """Unprojecting the depth buffer with K and T_wc lands every pixel on the floor or the walls."""
    x, y, yaw = 2.0, 2.0, -0.6
    depth = world.render_depth(x, y, yaw)
    K, T = world.camera_matrix, world.camera_pose(x, y, yaw)
    v, u = np.mgrid[0 : world.height, 0 : world.width]
    rays = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    points = (T[:3, :3] @ (rays * depth.ravel()) + T[:3, 3:]).T
    hit = depth.ravel() < FAR_M * 0.99
    # Facing south-east from (2, 2): the floor, the south wall's face (y = 0.05), the east wall's (x = 11.95).
    explained = (
        (np.abs(points[:, 2]) < 1e-3) | (np.abs(points[:, 1] - 0.05) < 1e-3) | (np.abs(points[:, 0] - 11.95) < 1e-3)
    )
    assert explained[hit].mean() > 0.99
    assert np.allclose(T[:3, 3], [x, y, world.camera_height])


def test_set_map_reuses_the_client_textures(world):
    loaded = dict(world._texture_ids)
    world.set_map("map1")
    assert world._texture_ids == loaded
    world.set_map("map1")


@pytest.mark.parametrize("width,height", [(10, 72), (96, 5000), (96.5, 72)])
def test_impossible_resolution_is_rejected(width, height):
    with pytest.raises(ValueError, match=r"resolution|integer"):
        CameraWorld("map1", width, height)


def test_textures_are_distinct_and_low_texture_ones_are_flat():
    # The cached PNGs the worlds load (generated on first use).
    images = {name: cv2.imread(texture_path(name)) for name in TEXTURES}
    textured = [name for name, info in TEXTURES.items() if not info.low_texture and name.startswith("poster")]
    for a in textured:
        for b in textured:
            if a < b:
                assert np.abs(images[a].astype(int) - images[b].astype(int)).mean() > 10
    for name, info in TEXTURES.items():
        if info.low_texture:
            assert images[name].std(axis=(0, 1)).max() < 5, name


def test_every_map_has_free_starts_and_goals():
    for name in MAP_NAMES:
        spec = make_map(name, seed=3)
        assert spec.starts and spec.goals
        for x, y, *_ in [*spec.starts.values(), *spec.goals.values()]:
            assert spec.is_free(x, y), (name, x, y)
        for wall in spec.walls:
            assert wall.texture is None or wall.texture in TEXTURES


def test_unknown_map_names_the_choices():
    with pytest.raises(ValueError, match=r"map9.*map1"):
        make_map("map9")
