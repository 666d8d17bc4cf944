"""Rerun recordings of a run: floor plan, trajectories, map, the tracker's view and per-step metrics.

One :class:`Recorder` writes one ``.rrd`` file, without a viewer; ``rerun PATH`` opens it. The env
(``ActiveSlamEnv(recorder=...)``) and the planners call its hooks duck-typed:

- :meth:`Recorder.log_map` on every env reset,
- :meth:`Recorder.log_frame` for every rendered frame,
- :meth:`Recorder.log_step` after every MDP step,
- :meth:`Recorder.log_path` and :meth:`Recorder.log_decision` from the navigation planners.

The recorder also keeps the (small) geometric data it logged, so :meth:`Recorder.save_topdown` can draw
a top-down PNG of the same run. See ``docs/recording.md`` for the entity tree and the blueprint.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from types import TracebackType
from typing import Any

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from sb3_slamirl.envs.map_spec import MapSpec
from sb3_slamirl.slam.evaluation import Sim3
from sb3_slamirl.slam.types import TrackingResult, TrackingState
from sb3_slamirl.topdown import EST_COLOR, GT_COLOR, SAFE_COLOR, UNSAFE_COLOR, low_texture

__all__ = ["METRICS", "Recorder", "default_blueprint"]

#: Scalar time series logged by :meth:`Recorder.log_step`, each under ``/metrics/<name>``.
METRICS = ("delta_fov", "n_inliers", "n_matches", "tracker_state", "reward", "q_value", "collision")

# Keypoint classes of /world/camera/image/keypoints, shown with a legend through an AnnotationContext.
_UNMATCHED, _MATCHED, _INLIER = 0, 1, 2
_KEYPOINT_CLASSES = [
    (_UNMATCHED, "unmatched", (160, 160, 160)),
    (_MATCHED, "matched (outlier)", (255, 150, 0)),
    (_INLIER, "inlier", (0, 220, 60)),
]


@dataclass
class _Episode:
    """Geometry of one episode (between two ``log_map`` calls), kept for alignment and the top-down plot."""

    map_spec: MapSpec | None = None
    gt: list[np.ndarray] = field(default_factory=list)
    est: list[np.ndarray] = field(default_factory=list)
    # The first frame's (T_wc_gt, T_wc_est) pair with an estimate, for straight trajectories.
    first_pair: tuple[np.ndarray, np.ndarray] | None = None
    map_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    map_colors: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.uint8))
    alignment: Sim3 | None = None
    lost_xy: list[tuple[float, float]] = field(default_factory=list)
    last_state: str | None = None
    # Offsets that keep the timelines increasing when the env restarts its counters after a reset.
    frame_offset: int | None = None
    step_offset: int | None = None

    def fit_alignment(self) -> Sim3 | None:
        """Umeyama over the known pose pairs; the first-pose alignment while the path is a line."""
        gt, est = np.asarray(self.gt).reshape(-1, 3), np.asarray(self.est).reshape(-1, 3)
        known = np.all(np.isfinite(est), axis=1)
        fitted = Sim3.fit(est[known], gt[known])
        if fitted is None and self.first_pair is not None:
            fitted = Sim3.from_first_pose(self.first_pair[1], self.first_pair[0], est[known], gt[known])
        return fitted

    def aligned_est(self) -> np.ndarray:
        """(N, 3) estimated positions in the world frame, NaN where unknown or not yet alignable."""
        est = np.asarray(self.est, dtype=float).reshape(-1, 3)
        if self.alignment is None:
            return np.full_like(est, np.nan)
        return self.alignment.apply(est)


def default_blueprint() -> rrb.Blueprint:
    """The layout sent with every recording: 3D world on the left, camera and plots on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="World", origin="/world"),
            rrb.Vertical(
                rrb.Spatial2DView(name="Camera", origin="/world/camera/image"),
                rrb.TimeSeriesView(
                    name="ΔFOV and inliers",
                    origin="/metrics",
                    contents=["/metrics/delta_fov", "/metrics/n_inliers", "/metrics/n_matches"],
                ),
                rrb.TimeSeriesView(
                    name="Reward and Q", origin="/metrics", contents=["/metrics/reward", "/metrics/q_value"]
                ),
                rrb.TimeSeriesView(
                    name="Tracker state", origin="/metrics", contents=["/metrics/tracker_state", "/metrics/collision"]
                ),
                row_shares=[3, 2, 2, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="step"),
        rrb.SelectionPanel(expanded=False),
    )


class Recorder:
    """Writes one rerun ``.rrd`` file of a run; use as a context manager or call :meth:`close`.

    Entities (all under the ``step`` and ``frame`` timelines):
    ``/world/floor_plan/{walls,occupancy,starts,goals}``, ``/world/camera`` (ground-truth
    camera-to-world ``Transform3D``), ``/world/camera/image`` (``Pinhole`` with the true K and a JPEG
    ``EncodedImage``), ``/world/camera/image/keypoints``, ``/world/map``, ``/world/gt_trajectory``,
    ``/world/est_trajectory``, ``/world/tracking_lost``, ``/world/plan/path``, ``/world/plan/decisions``,
    ``/metrics/<name>`` for each of :data:`METRICS`, and ``/events`` (text log).

    :param path: the ``.rrd`` file to write; its folder is created.
    :param application_id: rerun application id; the viewer keys the blueprint by it.
    :param recording_name: a name shown in the viewer, e.g. ``"navigate map1 regular seed 0"``.
    :param image_every: log the camera image and keypoints every this many frames (1: every frame).
    :param map_every: refit the display alignment and log the map points every this many frames, and on
        keyframes.
    :param jpeg_quality: JPEG quality of the logged images, 1-100.
    :param metrics_every: send the buffered ``/metrics`` series every this many steps (as columns, which
        is far cheaper than one log call per value); :meth:`close` sends the rest.
    :param blueprint: the layout sent with the recording; :func:`default_blueprint` when None.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        application_id: str = "sb3_slamirl",
        recording_name: str | None = None,
        image_every: int = 1,
        map_every: int = 5,
        jpeg_quality: int = 80,
        metrics_every: int = 25,
        blueprint: rrb.Blueprint | None = None,
    ) -> None:
        if min(image_every, map_every, metrics_every) < 1:
            raise ValueError(
                f"image_every, map_every, metrics_every must be >= 1, got {image_every}, {map_every}, {metrics_every}"
            )
        if not 1 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.image_every = image_every
        self.map_every = map_every
        self.jpeg_quality = jpeg_quality
        self.metrics_every = metrics_every
        self.map_spec: MapSpec | None = None
        self.camera_matrix: np.ndarray | None = None
        self.episodes: list[_Episode] = []
        self.path_xy: np.ndarray | None = None
        self.decisions: list[tuple[int, float, float, bool, str]] = []
        self._next_frame = 0
        self._next_step = 0
        self._last_map_frame: int | None = None
        self._pinhole_resolution: tuple[int, int] | None = None
        self._pending_metrics: dict[str, tuple[list[int], list[int], list[float]]] = {}
        self._closed = False

        # An explicit stream (not rr.init's global one) so several recorders can coexist in a process.
        # A run logs a few rows per frame, slower than rerun's default 0.2 s flush tick: without a longer
        # tick every row becomes its own chunk, which bloats the file and slows loading it.
        batching = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=5), flush_num_bytes=8 * 2**20)
        self._rec = rr.RecordingStream(application_id, batcher_config=batching)
        self._rec.save(self.path, default_blueprint=blueprint if blueprint is not None else default_blueprint())
        if recording_name is not None:
            self._rec.send_recording_name(recording_name)
        self._log_static_styles()

    # --- context manager -------------------------------------------------------------------------

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Flush and finalise the ``.rrd`` file (writes its footer). Idempotent; the kept data stays usable."""
        if self._closed:
            return
        self._closed = True
        self._send_metrics()
        self._rec.flush()
        self._rec.disconnect()

    # --- hooks -----------------------------------------------------------------------------------

    def log_map(self, map_spec: MapSpec, camera_matrix: np.ndarray) -> None:
        """Log the floor plan and start a new episode; called by the env on every reset.

        :param map_spec: the map: walls, occupancy grid, named starts and goals.
        :param camera_matrix: the true 3×3 intrinsics, used for the ``Pinhole``.
        """
        self._check_open()
        new_map = self.map_spec is not map_spec
        self.map_spec = map_spec
        self.camera_matrix = np.asarray(camera_matrix, dtype=float).reshape(3, 3)
        self._pinhole_resolution = None
        self._last_map_frame = None
        self.episodes.append(_Episode(map_spec=map_spec))
        # Anything logged before the first frame or step of this episode (e.g. the global path) lands here.
        self._rec.set_time("frame", sequence=self._next_frame)
        self._rec.set_time("step", sequence=self._next_step)
        if len(self.episodes) > 1:
            for entity in ("/world/map", "/world/gt_trajectory", "/world/est_trajectory", "/world/tracking_lost"):
                self._rec.log(entity, rr.Clear(recursive=False))
        if new_map:
            self._log_floor_plan(map_spec)

    def log_frame(
        self,
        frame_index: int,
        image: np.ndarray,
        tracking_result: TrackingResult,
        T_wc_gt: np.ndarray,
        T_wc_est: np.ndarray,
        map_points: np.ndarray,
        map_colors: np.ndarray,
    ) -> None:
        """Log one rendered frame: camera pose and view, keypoints, map and both trajectories.

        :param frame_index: the env's frame counter (restarting after a reset is fine).
        :param image: (H, W, 3) RGB uint8 frame as the tracker saw it.
        :param tracking_result: the tracker's result for this frame.
        :param T_wc_gt: 4×4 ground-truth camera-to-world pose (OpenCV camera axes, z-up world).
        :param T_wc_est: 4×4 tracker estimate in its own monocular frame and scale, NaN when unknown.
        :param map_points: (N, 3) map points in the tracker's frame.
        :param map_colors: (N, 3) uint8 RGB colours of the map points.
        """
        self._check_open()
        episode = self._episode()
        if episode.frame_offset is None:
            episode.frame_offset = max(0, self._next_frame - frame_index)
        frame = frame_index + episode.frame_offset
        self._next_frame = frame + 1
        self._rec.set_time("frame", sequence=frame)
        # A frame is rendered during the step not yet reported by log_step: stamp it with that step.
        self._rec.set_time("step", sequence=self._next_step)

        T_wc_gt = np.asarray(T_wc_gt, dtype=float)
        T_wc_est = np.asarray(T_wc_est, dtype=float)
        if np.all(np.isfinite(T_wc_gt)):
            self._rec.log("/world/camera", rr.Transform3D(translation=T_wc_gt[:3, 3], mat3x3=T_wc_gt[:3, :3]))
        known = bool(np.all(np.isfinite(T_wc_est)) and np.all(np.isfinite(T_wc_gt)))
        if known and episode.first_pair is None:
            episode.first_pair = (T_wc_gt.copy(), T_wc_est.copy())
        episode.gt.append(T_wc_gt[:3, 3].copy())
        episode.est.append(T_wc_est[:3, 3].copy() if known else np.full(3, np.nan))

        if frame % self.image_every == 0:
            self._log_image(image, tracking_result)

        map_points = np.asarray(map_points, dtype=float).reshape(-1, 3)
        episode.map_points = map_points
        episode.map_colors = np.asarray(map_colors, dtype=np.uint8).reshape(-1, 3)
        gt = np.asarray(episode.gt)
        # Refitting (evo's Umeyama loops in Python) and re-sending the map are the recorder's costly parts:
        # do both every map_every frames and on keyframes, and until a first alignment exists.
        due = self._last_map_frame is None or frame - self._last_map_frame >= self.map_every
        if due or tracking_result.is_keyframe:
            episode.alignment = episode.fit_alignment() or episode.alignment
            if episode.alignment is not None:
                self._rec.log(
                    "/world/map",
                    rr.Points3D(episode.alignment.apply(map_points), colors=episode.map_colors, radii=[0.02]),
                )
                self._last_map_frame = frame
        self._rec.log("/world/gt_trajectory", rr.LineStrips3D(_finite_runs(gt), colors=[GT_COLOR], radii=[0.015]))
        self._rec.log(
            "/world/est_trajectory",
            rr.LineStrips3D(_finite_runs(episode.aligned_est()), colors=[EST_COLOR], radii=[0.015]),
        )

    def log_step(self, step_index: int, info: Mapping[str, Any], reward: float, q_value: float | None = None) -> None:
        """Log one MDP step's metrics under ``/metrics/`` and mark where tracking was lost.

        :param step_index: the step counter (restarting after a reset is fine).
        :param info: the env's step ``info`` (keys per docs/architecture.md).
        :param reward: the step's reward.
        :param q_value: Q of the chosen action, when the caller has a Q function.
        """
        self._check_open()
        step = self._step_time(step_index)
        self._next_step = step + 1
        self._rec.set_time("step", sequence=step)

        episode = self._episode()
        state = str(info["tracker_state"])
        values = {
            "delta_fov": info["delta_fov"],
            "n_inliers": info["n_inliers"],
            "n_matches": info["n_matches"],
            "tracker_state": TrackingState[state].value,
            "reward": reward,
            "collision": float(bool(info["collision"])),
        }
        if q_value is not None:
            values["q_value"] = q_value
        for name, value in values.items():
            self._queue_metric(name, step, value)
        if len(self._pending_metrics["reward"][0]) >= self.metrics_every:
            self._send_metrics()

        if state != episode.last_state:
            level = rr.TextLogLevel.WARN if state == TrackingState.LOST.name else rr.TextLogLevel.INFO
            change = state if episode.last_state is None else f"{episode.last_state} -> {state}"
            self._rec.log("/events", rr.TextLog(f"step {step}: tracker {change}", level=level))
            if state == TrackingState.LOST.name:
                x, y, _ = info["pose_gt"]
                episode.lost_xy.append((float(x), float(y)))
                self._rec.log(
                    "/world/tracking_lost",
                    rr.Points3D(
                        [(px, py, 0.05) for px, py in episode.lost_xy],
                        colors=[(0, 0, 0)],
                        radii=[0.08],
                        labels=["LOST"],
                    ),
                )
            episode.last_state = state

    def log_path(self, points_xy: np.ndarray) -> None:
        """Log the global (Bernstein) path on the floor.

        :param points_xy: (N, 2) path samples, world metres.
        """
        self._check_open()
        self.path_xy = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        strip = np.column_stack([self.path_xy, np.full(len(self.path_xy), 0.02)])
        self._rec.log("/world/plan/path", rr.LineStrips3D([strip], colors=[(180, 0, 200)], radii=[0.02]))

    def log_decision(
        self, step_index: int, xy: Sequence[float], safe: bool, reason: str = "", q_value: float | None = None
    ) -> None:
        """Mark a planner decision where it happened; all decisions so far stay visible.

        :param step_index: the step the decision is for (the env's counter of the step it starts).
        :param xy: robot position ``(x, y)`` at the decision, world metres.
        :param safe: whether the action was judged SLAM-safe.
        :param reason: why, e.g. ``"Q below threshold"``; shown as the point's label and in ``/events``.
        :param q_value: Q of the chosen action, where the planner consulted a model: goes to
            ``/metrics/q_value`` (the env's ``log_step`` does not know it).
        """
        self._check_open()
        step = self._step_time(step_index)
        self._rec.set_time("step", sequence=step)
        if q_value is not None:
            self._queue_metric("q_value", step, q_value)
        self.decisions.append((step, float(xy[0]), float(xy[1]), bool(safe), reason))
        positions = [(x, y, 0.03) for _, x, y, _, _ in self.decisions]
        colors = [SAFE_COLOR if ok else UNSAFE_COLOR for _, _, _, ok, _ in self.decisions]
        labels = [("safe" if ok else "unsafe") + (f": {why}" if why else "") for _, _, _, ok, why in self.decisions]
        self._rec.log("/world/plan/decisions", rr.Points3D(positions, colors=colors, labels=labels, radii=[0.05]))
        if not safe:
            self._rec.log("/events", rr.TextLog(f"step {step}: unsafe {reason}".rstrip(), level=rr.TextLogLevel.WARN))

    # --- top-down picture ------------------------------------------------------------------------

    def save_topdown(self, png_path: str | os.PathLike, *, title: str | None = None) -> Path:
        """Draw the recorded run from above into a PNG (:func:`sb3_slamirl.topdown.save_run_topdown`).

        Shows the last map's floor plan and the episodes recorded on that map. Works before or after
        :meth:`close`.

        :param png_path: the PNG to write (atomically).
        :param title: plot title; the map name when None.
        :return: the written path.
        """
        from sb3_slamirl.topdown import save_run_topdown

        return save_run_topdown(png_path, self.map_spec, self.episodes, self.path_xy, self.decisions, title)

    # --- internals -------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"recorder for {self.path} is closed")

    def _episode(self) -> _Episode:
        # A frame before any log_map (e.g. a caller without a map) still gets an episode.
        if not self.episodes:
            self.episodes.append(_Episode())
        return self.episodes[-1]

    def _queue_metric(self, name: str, step: int, value: float) -> None:
        steps, frames, series = self._pending_metrics.setdefault(name, ([], [], []))
        steps.append(step)
        frames.append(max(self._next_frame - 1, 0))  # the latest frame, as a log call would stamp it
        series.append(float(value))

    def _send_metrics(self) -> None:
        # One columnar call per series instead of one log call per value: a log call costs ~0.1 ms.
        for name, (steps, frames, series) in self._pending_metrics.items():
            self._rec.send_columns(
                f"/metrics/{name}",
                indexes=[rr.TimeColumn("step", sequence=steps), rr.TimeColumn("frame", sequence=frames)],
                columns=rr.Scalars.columns(scalars=series),
            )
        self._pending_metrics.clear()

    def _step_time(self, step_index: int) -> int:
        """Time on the ``step`` timeline of the env's ``step_index``, shifted if the counter restarted."""
        episode = self._episode()
        if episode.step_offset is None:
            episode.step_offset = max(0, self._next_step - step_index)
        return step_index + episode.step_offset

    def _log_static_styles(self) -> None:
        self._rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._rec.log("/world/camera/image/keypoints", rr.AnnotationContext(_KEYPOINT_CLASSES), static=True)
        styles = {
            "delta_fov": ("ΔFOV", (0, 150, 255)),
            "n_inliers": ("inliers", (0, 200, 80)),
            "n_matches": ("matches", (255, 150, 0)),
            "tracker_state": ("tracker state (0 init, 1 OK, 2 poor, 3 lost)", (200, 0, 0)),
            "reward": ("reward", (120, 60, 220)),
            "q_value": ("Q(s, a)", (20, 20, 20)),
            "collision": ("collision", (120, 120, 120)),
        }
        for name, (label, color) in styles.items():
            self._rec.log(f"/metrics/{name}", rr.SeriesLines(names=[label], colors=[color]), static=True)

    def _log_floor_plan(self, spec: MapSpec) -> None:
        # Temporal, not static: one file may hold episodes on several maps (``slamirl evaluate``).
        self._rec.log("/world/floor_plan", rr.Clear(recursive=True))
        starts, ends = np.array([w.start for w in spec.walls]), np.array([w.end for w in spec.walls])
        if len(spec.walls):
            heights = np.array([w.height for w in spec.walls])
            delta = ends - starts
            centers = np.column_stack([(starts + ends) / 2, heights / 2])
            half_sizes = np.column_stack(
                [np.hypot(delta[:, 0], delta[:, 1]) / 2, [w.thickness / 2 for w in spec.walls], heights / 2]
            )
            yaw = np.arctan2(delta[:, 1], delta[:, 0])
            self._rec.log(
                "/world/floor_plan/walls",
                rr.Boxes3D(
                    centers=centers,
                    half_sizes=half_sizes,
                    rotation_axis_angles=[rr.RotationAxisAngle(axis=(0, 0, 1), radians=a) for a in yaw],
                    colors=[(200, 200, 200) if low_texture(w.texture) else (70, 70, 70) for w in spec.walls],
                    labels=[w.texture or "untextured" for w in spec.walls],
                    show_labels=False,
                ),
            )
        # Textured floor is what keeps a downward-looking view trackable: tint it, leave plain floor bare.
        floor = [(spec.bounds, spec.floor_texture), *((p.bounds, p.texture) for p in spec.floor_patches)]
        textured = [bounds for bounds, texture in floor if not low_texture(texture)]
        if textured:
            b = np.array(textured, dtype=float)
            self._rec.log(
                "/world/floor_plan/textured_floor",
                rr.Boxes3D(
                    centers=np.column_stack([(b[:, 0] + b[:, 1]) / 2, (b[:, 2] + b[:, 3]) / 2, np.full(len(b), -0.01)]),
                    half_sizes=np.column_stack(
                        [(b[:, 1] - b[:, 0]) / 2, (b[:, 3] - b[:, 2]) / 2, np.full(len(b), 0.005)]
                    ),
                    colors=[(235, 215, 170, 110)],
                    fill_mode="solid",
                ),
            )
        assert spec.occupancy is not None
        rows, cols = np.nonzero(spec.occupancy)
        xmin, _, ymin, _ = spec.bounds
        cells = np.column_stack(
            [xmin + (cols + 0.5) * spec.resolution, ymin + (rows + 0.5) * spec.resolution, np.zeros(len(rows))]
        )
        self._rec.log(
            "/world/floor_plan/occupancy",
            rr.Points3D(cells, colors=[(230, 120, 120, 90)], radii=[spec.resolution / 2]),
        )
        names, poses = list(spec.starts), np.array(list(spec.starts.values()), dtype=float).reshape(-1, 3)
        self._rec.log(
            "/world/floor_plan/starts",
            rr.Arrows3D(
                origins=np.column_stack([poses[:, :2], np.full(len(poses), 0.05)]),
                vectors=np.column_stack([0.5 * np.cos(poses[:, 2]), 0.5 * np.sin(poses[:, 2]), np.zeros(len(poses))]),
                colors=[(0, 120, 255)],
                labels=names,
            ),
        )
        goal_names, goals = list(spec.goals), np.array(list(spec.goals.values()), dtype=float).reshape(-1, 2)
        self._rec.log(
            "/world/floor_plan/goals",
            rr.Points3D(
                np.column_stack([goals, np.full(len(goals), 0.05)]),
                colors=[(255, 200, 0)],
                radii=[0.12],
                labels=goal_names,
            ),
        )

    def _log_image(self, image: np.ndarray, result: TrackingResult) -> None:
        image = np.asarray(image)
        height, width = image.shape[:2]
        if self.camera_matrix is not None and self._pinhole_resolution != (width, height):
            self._rec.log(
                "/world/camera/image",
                rr.Pinhole(image_from_camera=self.camera_matrix, resolution=[width, height], image_plane_distance=0.3),
            )
            self._pinhole_resolution = (width, height)
        # JPEG keeps the file (and the batcher's work) small; cv2 encodes BGR, the env renders RGB.
        bgr = cv2.cvtColor(image[..., :3], cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
        ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise ValueError(f"could not JPEG-encode a frame of shape {image.shape}")
        self._rec.log("/world/camera/image", rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"))
        keypoints = np.asarray(result.keypoints, dtype=np.float32).reshape(-1, 2)
        classes = np.full(len(keypoints), _UNMATCHED, dtype=np.uint16)
        if len(result.matched) == len(keypoints):
            classes[np.asarray(result.matched, dtype=bool)] = _MATCHED
        if len(result.inliers) == len(keypoints):
            classes[np.asarray(result.inliers, dtype=bool)] = _INLIER
        self._rec.log("/world/camera/image/keypoints", rr.Points2D(keypoints, class_ids=classes, radii=[1.5]))


def _finite_runs(points: np.ndarray) -> list[np.ndarray]:
    """Split (N, 3) points into strips of at least 2 consecutive finite rows (NaN rows break a line strip)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    finite = np.concatenate([[False], np.all(np.isfinite(points), axis=1), [False]])
    edges = np.flatnonzero(np.diff(finite.astype(np.int8)))
    return [points[a:b] for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2]
