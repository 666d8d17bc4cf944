"""Floor-plan localisation from where the floor meets the walls in the camera image.

Odometry drifts: the actuation noise of every step adds up, and near the goal a drifted robot stops
short or shuttles beside it (docs/navigation.md). A ground robot with a camera at a known height
can measure how far the walls are without stereo: a wall's foot is a line on the floor, so in image
column ``u`` it meets the floor at row ``v = c_y + f_y h / z``, with ``z`` the depth of the wall
along the optical axis. The floor plan predicts that row for any pose by casting each column's ray
at its walls (:class:`FloorBoundaryModel`), and the image says how well it fits: the wall's foot is
an intensity edge across the rows.

:class:`FloorPlanLocaliser` keeps a Gaussian belief over ``(x, y, yaw)``. Each step it moves the
belief by the odometry's increment and widens it by the actuation noise model; then it weighs a
grid of poses around the prediction by the prior times ``exp(score / temperature)`` and takes their
mean and covariance. Where the fit is flat (a long corridor seen end-on) the prior keeps the pose.

A textured floor's lines are lines on the floor as well, and one image cannot tell them from a
wall's foot. So only columns whose floor, from the robot to the wall, is low-texture on the floor
plan (:attr:`~sb3_slamirl.envs.textures.TextureInfo.low_texture`) measure the wall's foot. A floor
whose texture draws known lines (a checkerboard's squares,
:attr:`~sb3_slamirl.envs.textures.TextureInfo.line_spacing_m`) is measured by those lines instead:
points on them, seen from the prediction, are projected from each candidate pose and scored by the
image's edge strength there. A line repeats every square, so a line closer to its neighbour in the
image than :data:`MIN_LINE_GAP_PX` is left out, and the grid of poses spans ±2.5 σ of a prediction
that each step keeps to a few centimetres. Without enough of either the step runs on odometry alone.

It uses what a robot has: its camera image, its odometry and its noise model, the floor plan and
its start pose; no ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.envs.textures import TEXTURES

TEMPERATURE = 3.0
"""Score units per unit of log-likelihood. The score sums, over the measured columns, the image's
vertical edge strength at the predicted wall foot, in units of the image's mean edge strength."""
MIN_COLUMNS = 8
"""Fewest measurements (columns of :attr:`FloorBoundaryModel.columns` and floor-line points) that update the belief."""
MIN_LINE_GAP_PX = 6.0
"""A floor line is measured only where the next line behind it lies this many rows further up the image:
closer, the edge blur (σ 2 px each side) merges the two, and a candidate pose cannot tell them apart."""
_RAY_SAMPLES = 12  # points along each column's ray where the floor plan's floor texture is checked
_GRID_SIGMAS = 2.5  # the pose grid spans this many standard deviations of the prediction per axis
_COVARIANCE_FLOOR = 0.02  # share of the prediction's covariance kept: the grid cannot resolve finer


def _wrap(angle: np.ndarray | float) -> np.ndarray | float:
    return np.remainder(np.asarray(angle) + np.pi, 2 * np.pi) - np.pi


def _low_texture(name: str | None) -> bool:
    """Whether a floor texture has no lines a wall's foot could be taken for (an untextured floor has none)."""
    return True if name is None else TEXTURES[name].low_texture


def _in_mean_units(strength: np.ndarray) -> np.ndarray:
    """An edge image divided by its mean, so that scores compare across images."""
    return strength / (float(strength.mean()) + 1e-6)


def _line_spacing(name: str | None) -> float | None:
    """The spacing of the lines a floor texture draws at known places, metres (None: none)."""
    return None if name is None else TEXTURES[name].line_spacing_m


def wall_faces(map_spec: MapSpec) -> tuple[np.ndarray, np.ndarray]:
    """The four faces of every wall's footprint (a ``thickness``-wide rectangle) as segments.

    :return: ``(starts, ends)``, each ``(n_faces, 2)`` in metres.
    """
    starts, ends = [], []
    for wall in map_spec.walls:
        a, b = np.asarray(wall.start, dtype=float), np.asarray(wall.end, dtype=float)
        along = (b - a) / np.linalg.norm(b - a) * wall.thickness / 2
        across = np.array([-along[1], along[0]])
        corners = [a - along + across, b + along + across, b + along - across, a - along - across]
        for i in range(4):
            starts.append(corners[i])
            ends.append(corners[(i + 1) % 4])
    return np.array(starts).reshape(-1, 2), np.array(ends).reshape(-1, 2)


class FloorBoundaryModel:
    """Where the floor plan puts the walls' foot in the image, and how well an image agrees.

    :param map_spec: the floor plan.
    :param camera_matrix: the camera's 3×3 intrinsics (OpenCV convention, no lens distortion).
    :param width: image width, pixels.
    :param height: image height, pixels.
    :param camera_height: camera height above the floor, metres (a level camera).
    :param n_columns: image columns measured, evenly spread.
    :param edge_sigma: vertical blur of the edge image, pixels: how far off a predicted row may be and still score.
    """

    def __init__(
        self,
        map_spec: MapSpec,
        camera_matrix: np.ndarray,
        width: int,
        height: int,
        camera_height: float,
        n_columns: int = 80,
        edge_sigma: float = 2.0,
    ) -> None:
        if not map_spec.walls:
            raise ValueError(f"map {map_spec.name!r} has no walls: a floor boundary needs some")
        K = np.asarray(camera_matrix, dtype=float)
        if K.shape != (3, 3) or not np.isfinite(K).all():
            raise ValueError(f"camera_matrix must be a finite 3x3 matrix, got shape {K.shape}")
        if not camera_height > 0:
            raise ValueError(f"camera_height must be > 0 metres, got {camera_height}")
        self.camera_matrix, self.width, self.height = K, int(width), int(height)
        self.camera_height = float(camera_height)
        self.edge_sigma = float(edge_sigma)
        self._starts, self._ends = wall_faces(map_spec)
        self.columns = np.round(np.linspace(4, self.width - 5, n_columns)).astype(int)
        # Bearing of each column's ray, positive to the right of the optical axis (image u grows rightwards).
        self.bearings = np.arctan((self.columns - K[0, 2]) / K[0, 0])
        floors = [(map_spec.bounds, map_spec.floor_texture)] + [(p.bounds, p.texture) for p in map_spec.floor_patches]
        self._floors = [(bounds, _low_texture(texture), _line_spacing(texture)) for bounds, texture in floors]
        self._spacings = sorted({spacing for *_, spacing in self._floors if spacing is not None})
        # The deepest a line may lie, along the optical axis, with the next line MIN_LINE_GAP_PX rows behind:
        # f h g / (z (z + g)) >= gap.
        focal_height = K[1, 1] * self.camera_height
        self._line_depths = {
            g: (-g + math.sqrt(g * g + 4.0 * focal_height * g / MIN_LINE_GAP_PX)) / 2.0 for g in self._spacings
        }

    def ranges(self, poses: np.ndarray) -> np.ndarray:
        """Distance along each column's ray to the nearest wall face, ``inf`` where none is hit.

        :param poses: ``(n, 3)`` robot poses ``(x, y, yaw_rad)``.
        :return: ``(n, n_columns)`` metres.
        """
        poses = np.asarray(poses, dtype=float)
        return self._cast(poses[:, :2], poses[:, 2:3] - self.bearings[None])

    def _cast(self, origins: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Distance from each of ``origins`` ``(n, 2)`` along the rays at ``angle`` ``(n, m)`` radians to the
        nearest wall face, ``inf`` where none is hit: ``(n, m)``."""
        dx, dy = np.cos(angle)[..., None], np.sin(angle)[..., None]
        ex, ey = (self._ends - self._starts).T
        wx = self._starts[:, 0] - origins[:, 0, None, None]
        wy = self._starts[:, 1] - origins[:, 1, None, None]
        cross = dx * ey - dy * ex
        parallel = np.abs(cross) < 1e-12
        cross = np.where(parallel, 1.0, cross)
        t = (wx * ey - wy * ex) / cross  # along the ray
        s = (wx * dy - wy * dx) / cross  # along the face
        hit = ~parallel & (t > 1e-3) & (s >= 0.0) & (s <= 1.0)
        return np.where(hit, t, np.inf).min(-1)

    def rows(self, poses: np.ndarray) -> np.ndarray:
        """Image row of the walls' foot in each column, ``c_y`` (the horizon) where no wall is hit.

        :param poses: ``(n, 3)`` robot poses.
        :return: ``(n, n_columns)`` rows (may lie below the image for a near wall).
        """
        depth = self.ranges(poses) * np.cos(self.bearings)[None]
        K = self.camera_matrix
        return K[1, 2] + K[1, 1] * self.camera_height / depth

    def plain_floor_columns(self, pose: np.ndarray) -> np.ndarray:
        """Which columns see, from ``pose``, a wall across low-texture floor only (where a floor line is a wall's foot).

        :param pose: ``(x, y, yaw_rad)``.
        :return: ``(n_columns,)`` bool.
        """
        pose = np.asarray(pose, dtype=float)
        reach = self.ranges(pose[None])[0]
        hit = np.isfinite(reach)
        angle = pose[2] - self.bearings
        fractions = np.linspace(0.05, 1.0, _RAY_SAMPLES)[:, None]
        x = pose[0] + fractions * np.where(hit, reach, 0.0) * np.cos(angle)
        y = pose[1] + fractions * np.where(hit, reach, 0.0) * np.sin(angle)
        plain, _ = self._floor_at(x, y)
        return hit & plain.all(0)

    def _floor_at(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whether the floor plan's floor at the points ``(x, y)`` is low-texture, and its lines' spacing
        (NaN: none), as rendered: later patches lie on top."""
        (_, plain, spacing), *patches = self._floors
        plain = np.full(np.shape(x), plain)
        lines = np.full(np.shape(x), np.nan if spacing is None else spacing)
        for (x0, x1, y0, y1), patch_plain, patch_lines in patches:
            inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            plain = np.where(inside, patch_plain, plain)
            lines = np.where(inside, np.nan if patch_lines is None else patch_lines, lines)
        return plain, lines

    def line_points(self, pose: np.ndarray, n_points: int | None = None) -> np.ndarray:
        """Points on the floor's known lines (:attr:`~sb3_slamirl.envs.textures.TextureInfo.line_spacing_m`)
        that the camera sees from ``pose``, in front of every wall and no deeper than :data:`MIN_LINE_GAP_PX`
        allows: ``(k, 2)`` metres, at most ``n_points`` (default: as many as the columns), evenly chosen.

        :param pose: ``(x, y, yaw_rad)``.
        """
        pose = np.asarray(pose, dtype=float)
        n_points = len(self.columns) if n_points is None else int(n_points)
        found = []
        for spacing in self._spacings:
            reach = self._line_depths[spacing] / math.cos(abs(self.bearings).max())
            ticks = np.arange(-reach, reach + 1e-9, spacing / 5.0)  # five points a square's side
            lines = [
                np.arange(math.ceil((c - reach) / spacing), math.floor((c + reach) / spacing) + 1) * spacing
                for c in pose[:2]
            ]
            along_x = np.stack(np.meshgrid(pose[0] + ticks, lines[1]), -1).reshape(-1, 2)  # lines y = k g
            along_y = np.stack(np.meshgrid(lines[0], pose[1] + ticks), -1).reshape(-1, 2)  # lines x = k g
            points = np.concatenate([along_x, along_y])
            _, drawn = self._floor_at(points[:, 0], points[:, 1])
            points = points[drawn == spacing]
            depth, u, v = (values[0] for values in self._project(pose[None], points))
            seen = (
                (depth > 0.0)
                & (depth <= self._line_depths[spacing])
                & (u >= 2)
                & (u <= self.width - 3)
                & (v <= self.height - 3)
            )
            points = points[seen]
            offset = points - pose[:2]
            distance = np.hypot(offset[:, 0], offset[:, 1])
            wall = self._cast(pose[None, :2], np.arctan2(offset[:, 1], offset[:, 0])[None])[0]
            found.append(points[distance < wall - 0.05])  # a line just at a wall's foot is the wall's
        points = np.concatenate(found) if found else np.zeros((0, 2))
        if len(points) > n_points:
            points = points[np.round(np.linspace(0, len(points) - 1, n_points)).astype(int)]
        return points

    def _project(self, poses: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Depth along the optical axis and pixel ``(u, v)`` of floor ``points`` ``(k, 2)`` seen from each of
        ``poses`` ``(n, 3)``: each ``(n, k)``."""
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        dx, dy = points[None, :, 0] - poses[:, 0:1], points[None, :, 1] - poses[:, 1:2]
        depth, left = c * dx + s * dy, -s * dx + c * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            safe = np.where(depth > 1e-6, depth, np.nan)
            u = self.camera_matrix[0, 2] - self.camera_matrix[0, 0] * left / safe
            v = self.camera_matrix[1, 2] + self.camera_matrix[1, 1] * self.camera_height / safe
        return depth, u, v

    def check_image(self, image: np.ndarray) -> np.ndarray:
        """``image`` as an array, if it is the uint8 ``(height, width, 3)`` RGB image this model measures.

        :raises ValueError: another shape or dtype.
        """
        image = np.asarray(image)
        if image.shape != (self.height, self.width, 3) or image.dtype != np.uint8:
            raise ValueError(
                f"image must be uint8 of shape {(self.height, self.width, 3)}, got {image.dtype} {image.shape}"
            )
        return image

    def edges(self, image: np.ndarray) -> np.ndarray:
        """The image's vertical intensity edges, blurred across rows, in units of their mean.

        :param image: uint8 ``(height, width, 3)`` RGB.
        """
        grey = self._grey(image)
        strength = np.abs(cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3))
        return _in_mean_units(cv2.GaussianBlur(strength, (0, 0), sigmaX=0.1, sigmaY=self.edge_sigma))

    def _grey(self, image: np.ndarray) -> np.ndarray:
        """``image`` checked, in grey, lightly blurred: what both edge images are taken of."""
        image = self.check_image(image)
        return cv2.GaussianBlur(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32), (0, 0), 1.0)

    def line_edges(self, image: np.ndarray) -> np.ndarray:
        """The image's intensity edges in every direction, blurred by ``edge_sigma``, in units of their mean.

        :param image: uint8 ``(height, width, 3)`` RGB.
        """
        grey = self._grey(image)
        strength = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3))
        return _in_mean_units(cv2.GaussianBlur(strength, (0, 0), self.edge_sigma))

    def line_score(self, edges: np.ndarray, poses: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Sum over the floor-line ``points`` of the edge strength where each pose sees them; a point a pose
        sees outside the image scores nothing.

        :param edges: :meth:`line_edges` of the image.
        :param poses: ``(n, 3)`` candidate poses.
        :param points: ``(k, 2)`` floor points on known lines (:meth:`line_points`).
        :return: ``(n,)`` scores.
        """
        _, u, v = self._project(np.asarray(poses, dtype=float), np.asarray(points, dtype=float))
        inside = np.isfinite(u) & (u >= 0) & (u <= self.width - 2) & (v >= 0) & (v <= self.height - 2)
        u, v = np.where(inside, u, 0.0), np.where(inside, v, 0.0)
        u0, v0 = u.astype(int), v.astype(int)
        fu, fv = u - u0, v - v0
        value = (
            edges[v0, u0] * (1 - fu) * (1 - fv)
            + edges[v0, u0 + 1] * fu * (1 - fv)
            + edges[v0 + 1, u0] * (1 - fu) * fv
            + edges[v0 + 1, u0 + 1] * fu * fv
        )
        return np.where(inside, value, 0.0).sum(1)

    def score(self, edges: np.ndarray, poses: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """Sum over ``columns`` of the edge strength at each pose's predicted wall foot.

        A column whose foot falls outside the image below the horizon scores nothing.

        :param edges: :meth:`edges` of the image.
        :param poses: ``(n, 3)`` candidate poses.
        :param columns: ``(n_columns,)`` bool, the columns measured.
        :return: ``(n,)`` scores.
        """
        v = self.rows(poses)
        inside = (v > self.camera_matrix[1, 2] + 2) & (v < self.height - 2) & columns[None]
        v = np.clip(v, 0.0, self.height - 2.0)
        v0 = v.astype(int)
        frac = v - v0
        u = np.broadcast_to(self.columns, v.shape)
        value = edges[v0, u] * (1.0 - frac) + edges[v0 + 1, u] * frac
        return np.where(inside, value, 0.0).sum(1)


@dataclass
class LocaliserStep:
    """What one :meth:`FloorPlanLocaliser.update` did.

    :param measured_columns: image columns that measured the wall's foot.
    :param correction_m: how far the measurement moved the odometry prediction, metres.
    :param measured_points: points on the floor's known lines that measured it (fewer than
        :data:`MIN_COLUMNS` of both together: odometry only).
    """

    measured_columns: int
    correction_m: float
    measured_points: int = 0


START_COVARIANCE = np.diag([1e-4, 1e-4, math.radians(0.2) ** 2])
"""The belief's covariance at a start known to a centimetre and a fifth of a degree."""


def placement_covariance(placement_error: tuple[float, float]) -> np.ndarray:
    """The start belief's covariance for a placement error of σ ``(metres, degrees)``, floored at
    :data:`START_COVARIANCE`.

    :param placement_error: σ of the position (each axis) and of the heading.
    """
    metres, degrees = (float(v) for v in placement_error)
    return np.maximum(np.diag([metres**2, metres**2, math.radians(degrees) ** 2]), START_COVARIANCE)


class FloorPlanLocaliser:
    """A Gaussian pose belief, moved by odometry and corrected by :class:`FloorBoundaryModel`.

    :param model: the measurement model.
    :param actuation_noise: σ of the env's actuation noise (a step's length and turn are off by this
        fraction, plus ``2σ`` degrees of turn), which the robot's odometry noise model knows.
    :param temperature: :data:`TEMPERATURE`.
    :param grid: poses per axis of the grid the measurement weighs.
    """

    def __init__(
        self,
        model: FloorBoundaryModel,
        actuation_noise: float = 0.05,
        temperature: float = TEMPERATURE,
        grid: int = 7,
    ) -> None:
        if not (math.isfinite(actuation_noise) and actuation_noise >= 0):
            raise ValueError(f"actuation_noise must be finite and >= 0, got {actuation_noise}")
        if not temperature > 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        if grid < 3 or grid % 2 == 0:
            raise ValueError(f"grid must be an odd number >= 3, got {grid}")
        self.model = model
        self.actuation_noise = float(actuation_noise)
        self.temperature = float(temperature)
        axis = np.linspace(-_GRID_SIGMAS, _GRID_SIGMAS, grid)
        self._unit_grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
        self.pose = np.zeros(3)
        self.covariance = np.eye(3)
        self._odometry = np.zeros(3)
        self.last_step = LocaliserStep(0, 0.0)

    @classmethod
    def from_env(cls, env: object, actuation_noise: float = 0.05, **kwargs: object) -> FloorPlanLocaliser:
        """A localiser for an ``ActiveSlamEnv`` (or a wrapper around one): its map, camera and image size.

        :param env: the env.
        :param actuation_noise: the env's actuation noise σ.
        :param kwargs: further :class:`FloorPlanLocaliser` arguments.
        """
        world = getattr(env, "unwrapped", env).world
        model = FloorBoundaryModel(world.map_spec, world.camera_matrix, world.width, world.height, world.camera_height)
        return cls(model, actuation_noise, **kwargs)

    def reset(self, pose: np.ndarray, covariance: np.ndarray | None = None) -> None:
        """Start at the pose the robot believes it starts at, which is also the odometry's origin.

        :param pose: ``(x, y, yaw_rad)`` in the floor plan.
        :param covariance: the start belief's 3×3 covariance, e.g. of a placement error
            (:func:`placement_covariance`); None: :data:`START_COVARIANCE`, a start known to a centimetre.
        """
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.isfinite(pose).all():
            raise ValueError(f"pose must be a finite (x, y, yaw) triple, got {pose!r}")
        covariance = START_COVARIANCE if covariance is None else np.asarray(covariance, dtype=float)
        if (
            covariance.shape != (3, 3)
            or not np.isfinite(covariance).all()
            or np.any(np.linalg.eigvalsh(covariance) <= 0)
        ):
            raise ValueError(f"covariance must be a finite, positive definite 3×3 matrix, got {covariance!r}")
        self.pose, self._odometry = pose.copy(), pose.copy()
        self.covariance = covariance.copy()
        self.last_step = LocaliserStep(0, 0.0)

    def update(self, odometry_pose: np.ndarray, image: np.ndarray) -> np.ndarray:
        """Move by the odometry's increment since the last call, then correct with the image.

        :param odometry_pose: the odometry's ``(x, y, yaw_rad)`` in the floor plan's frame.
        :param image: the camera image at the end of the step, uint8 ``(height, width, 3)``.
        :return: the belief's mean ``(x, y, yaw_rad)``.
        """
        odometry_pose = np.asarray(odometry_pose, dtype=float)
        if odometry_pose.shape != (3,) or not np.isfinite(odometry_pose).all():
            raise ValueError(f"odometry_pose must be a finite (x, y, yaw) triple, got {odometry_pose!r}")
        image = self.model.check_image(image)  # before the belief moves: a bad image changes nothing
        predicted, covariance = self._predict(odometry_pose)
        columns = self.model.plain_floor_columns(predicted)
        points = self.model.line_points(predicted)
        n_columns, n_points = int(columns.sum()), len(points)
        if n_columns + n_points < MIN_COLUMNS:
            self.pose, self.covariance = predicted, covariance
            self.last_step = LocaliserStep(n_columns, 0.0, n_points)
            return self.pose.copy()
        offsets = self._unit_grid @ np.linalg.cholesky(covariance).T
        poses = predicted + offsets
        score = np.zeros(len(poses))
        if n_columns:
            score += self.model.score(self.model.edges(image), poses, columns)
        if n_points:
            score += self.model.line_score(self.model.line_edges(image), poses, points)
        log_weight = -0.5 * (self._unit_grid**2).sum(1) + score / self.temperature
        weight = np.exp(log_weight - log_weight.max())
        weight /= weight.sum()
        mean = weight @ offsets
        spread = offsets - mean
        self.covariance = (weight[:, None] * spread).T @ spread + _COVARIANCE_FLOOR * covariance
        self.pose = predicted + mean
        self.pose[2] = float(_wrap(self.pose[2]))
        self.last_step = LocaliserStep(n_columns, float(np.hypot(mean[0], mean[1])), n_points)
        return self.pose.copy()

    def _predict(self, odometry_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The belief moved by the odometry's increment, and its covariance widened by the noise model."""
        previous, self._odometry = self._odometry, odometry_pose.copy()
        c, s = math.cos(previous[2]), math.sin(previous[2])
        dx, dy = odometry_pose[:2] - previous[:2]
        forward, left = c * dx + s * dy, -s * dx + c * dy  # the increment, in the previous odometry pose's frame
        turn = float(_wrap(odometry_pose[2] - previous[2]))
        yaw = self.pose[2]
        cy, sy = math.cos(yaw), math.sin(yaw)
        predicted = np.array(
            [self.pose[0] + cy * forward - sy * left, self.pose[1] + sy * forward + cy * left, _wrap(yaw + turn)]
        )
        # A heading error swings the whole increment; the step's own noise acts along and across it.
        jacobian = np.array([[1.0, 0.0, -sy * forward - cy * left], [0.0, 1.0, cy * forward - sy * left], [0, 0, 1]])
        length = math.hypot(forward, left)
        sigma_length = self.actuation_noise * length
        sigma_turn = self.actuation_noise * abs(turn) + math.radians(2.0 * self.actuation_noise)
        heading = math.atan2(sy * forward + cy * left, cy * forward - sy * left) if length > 0 else yaw
        ch, sh = math.cos(heading), math.sin(heading)
        rotation = np.array([[ch, -sh, 0.0], [sh, ch, 0.0], [0.0, 0.0, 1.0]])
        noise = np.diag([sigma_length**2, (0.5 * sigma_length) ** 2 + (length * sigma_turn / 2) ** 2, sigma_turn**2])
        covariance = jacobian @ self.covariance @ jacobian.T + rotation @ noise @ rotation.T
        return predicted, covariance
