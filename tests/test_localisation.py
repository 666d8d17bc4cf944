"""The floor-plan localiser: its ray cast against the renderer, its edge measurement, its filter."""

import math

import numpy as np
import pytest

from sb3_slamirl.envs.world import CameraWorld
from sb3_slamirl.navigation.localisation import FloorBoundaryModel, FloorPlanLocaliser, placement_covariance

WIDTH, HEIGHT = 160, 120


@pytest.fixture(scope="module")
def map4_world():
    with CameraWorld("map4", WIDTH, HEIGHT) as world:
        yield world


def _model(world: CameraWorld) -> FloorBoundaryModel:
    return FloorBoundaryModel(world.map_spec, world.camera_matrix, WIDTH, HEIGHT, world.camera_height, n_columns=40)


def test_the_ray_cast_finds_the_walls_the_renderer_draws(map4_world) -> None:
    model = _model(map4_world)
    pose = np.array([11.0, 3.0, 0.4])  # map4's east corridor, facing its east wall at a slant
    depth = map4_world.render_depth(*pose)
    horizon = round(map4_world.camera_matrix[1, 2])  # a level camera sees the walls' mid-height there
    predicted = model.ranges(pose[None])[0] * np.cos(model.bearings)
    np.testing.assert_allclose(predicted, depth[horizon, model.columns], atol=0.03)


def test_the_image_edge_lies_on_the_predicted_wall_foot(map4_world) -> None:
    model = _model(map4_world)
    pose = np.array([11.0, 3.0, 0.4])
    edges = model.edges(map4_world.render(*pose))
    rows = model.rows(pose[None])[0]
    seen = rows < HEIGHT - 2
    below_horizon = np.arange(HEIGHT) > model.camera_matrix[1, 2] + 2
    strongest = np.array([np.argmax(np.where(below_horizon, edges[:, u], 0.0)) for u in model.columns])
    assert seen.sum() >= 30
    assert np.mean(np.abs(strongest[seen] - rows[seen]) <= 2.0) >= 0.8


def test_the_localiser_holds_a_biased_odometry_to_the_walls(map4_world) -> None:
    localiser = FloorPlanLocaliser(_model(map4_world), actuation_noise=0.05)
    # North up map4's east corridor towards its north wall, on plain floor. Far from a wall ahead, its foot
    # hardly moves in the image, and the position along a corridor seen end-on stays the odometry's.
    truth = np.array([11.0, 8.0, math.pi / 2])
    localiser.reset(truth)
    odometry = truth.copy()
    for _ in range(4):
        truth = truth + np.array([0.0, 1.0, 0.0])
        odometry = odometry + np.array([0.0, 1.06, math.radians(0.3)])  # each step really drives 6 % short and veers
        belief = localiser.update(odometry, map4_world.render(*truth))
        assert localiser.last_step.measured_columns >= 8
    assert math.dist(odometry[:2], truth[:2]) > 0.2
    assert math.dist(belief[:2], truth[:2]) < 0.08


def test_a_checkered_floor_is_measured_by_its_lines_not_by_a_wall_foot() -> None:
    with CameraWorld("map1", WIDTH, HEIGHT) as world:  # a checkered floor: its lines look like a wall's foot
        model = _model(world)
        start = np.array(world.map_spec.starts["S"], dtype=float)
        truth = start + np.array([-0.10, 0.10, math.radians(-3.0)])  # put down off the start it is told
        points = model.line_points(truth)
        _, u, v = (values[0] for values in model._project(truth[None], points))
        edges = model.line_edges(world.render(*truth))
        localiser = FloorPlanLocaliser(model, actuation_noise=0.05)
        localiser.reset(start, placement_covariance((0.05, 2.0)))
        odometry = start.copy()
        for _ in range(3):
            truth = truth + np.array([0.9 * math.cos(truth[2]), 0.9 * math.sin(truth[2]), 0.0])
            # Each step really drives 8 % short and veers (within the noise model's few tenths of a degree).
            odometry = odometry + np.array([0.98 * math.cos(odometry[2]), 0.98 * math.sin(odometry[2]), 0.005])
            belief = localiser.update(odometry, world.render(*truth))
            assert localiser.last_step.measured_columns == 0
            assert localiser.last_step.measured_points >= 8
    # The points lie on the lines the renderer draws: their edges stand well above the image's mean.
    assert len(points) >= 30
    assert np.median(edges[np.round(v).astype(int), np.round(u).astype(int)]) > 2.0
    assert math.dist(odometry[:2], truth[:2]) > 0.2
    assert math.dist(belief[:2], truth[:2]) < 0.06
    assert abs(belief[2] - truth[2]) < math.radians(2.0)


def test_a_plain_floor_has_no_lines_to_measure(map4_world) -> None:
    model = _model(map4_world)
    assert len(model.line_points(np.array([11.0, 3.0, 0.4]))) == 0  # map4's east corridor: a plain floor
    # Its checkered start corridor has them, seen only in front of the walls and not too deep to tell apart.
    start = np.array(map4_world.map_spec.starts["S"], dtype=float)
    points = model.line_points(start)
    depth, _, _ = model._project(start[None], points)
    assert len(points) >= 8
    assert depth.max() <= max(model._line_depths.values()) + 1e-9


def test_bad_inputs_are_clear_errors(map4_world) -> None:
    localiser = FloorPlanLocaliser(_model(map4_world))
    with pytest.raises(ValueError, match="finite"):
        localiser.reset(np.array([1.0, np.nan, 0.0]))
    localiser.reset(np.array([11.0, 3.0, 0.0]))
    with pytest.raises(ValueError, match=r"uint8 of shape \(120, 160, 3\), got uint8 \(240, 320, 3\)"):
        localiser.update(np.array([11.5, 3.0, 0.0]), np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="odometry_pose"):
        localiser.update(np.array([np.inf, 3.0, 0.0]), np.zeros((HEIGHT, WIDTH, 3), np.uint8))
    with pytest.raises(ValueError, match="grid"):
        FloorPlanLocaliser(_model(map4_world), grid=4)
