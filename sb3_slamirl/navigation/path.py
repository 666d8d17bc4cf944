"""Global path: A* on the floor plan's occupancy grid, smoothed into piecewise quintic Bézier curves.

A 5th-order Bernstein (Bézier) segment is built per pair of key points as a quintic Hermite
curve: position, first and second derivative fixed at both ends. Neighbouring segments share
the derivatives at their join, so the curve is C2 in its local parameters. Tangents come from
the neighbouring key points (Catmull-Rom style), second derivatives are zero at the joins.
Every segment is sampled against the occupancy grid; one that clips an inflated wall is split at
the middle of the A* cells it spans, and a segment between two adjacent A* cells that still
clips is straightened (zero tangents), which keeps it on the collision-free A* polyline.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from sb3_slamirl.envs.map_spec import MapSpec

DEGREE = 5
_SQRT2 = math.sqrt(2.0)
_NEIGHBOURS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


class UnreachableGoalError(ValueError):
    """No collision-free path joins the start to the goal on the map's occupancy grid."""


def bernstein_basis(t: np.ndarray, degree: int = DEGREE) -> np.ndarray:
    """Bernstein polynomials ``B_{i,n}(t)`` for ``i = 0..n``.

    :param t: parameters in ``[0, 1]``, shape ``(m,)``.
    :param degree: polynomial degree ``n``.
    :return: shape ``(m, n + 1)``.
    """
    t = np.asarray(t, dtype=float)[:, None]
    i = np.arange(degree + 1)[None, :]
    binom = np.array([math.comb(degree, k) for k in range(degree + 1)], dtype=float)[None, :]
    return binom * t**i * (1.0 - t) ** (degree - i)


def bezier(control_points: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Points (or derivatives) of a Bézier curve.

    :param control_points: shape ``(n + 1, d)``.
    :param t: parameters in ``[0, 1]``, shape ``(m,)``.
    :param derivative: order of the derivative with respect to ``t`` (0 gives positions).
    :return: shape ``(m, d)``.
    """
    ctrl = np.asarray(control_points, dtype=float)
    scale = 1.0
    for _ in range(derivative):
        # The derivative of a degree-n Bézier is a degree-(n-1) Bézier of the scaled differences.
        scale *= len(ctrl) - 1
        ctrl = np.diff(ctrl, axis=0)
    if len(ctrl) == 0:
        return np.zeros((len(np.atleast_1d(t)), control_points.shape[1]))
    return scale * bernstein_basis(np.atleast_1d(t), len(ctrl) - 1) @ ctrl


def quintic_hermite(
    p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray, v1: np.ndarray, a1: np.ndarray
) -> np.ndarray:
    """Control points of the quintic Bézier with the given end positions and derivatives.

    :param p0: start position.
    :param v0: first derivative at ``t = 0``.
    :param a0: second derivative at ``t = 0``.
    :param p1: end position.
    :param v1: first derivative at ``t = 1``.
    :param a1: second derivative at ``t = 1``.
    :return: shape ``(6, d)``.
    """
    return np.stack(
        [
            p0,
            p0 + v0 / 5.0,
            p0 + 2.0 * v0 / 5.0 + a0 / 20.0,
            p1 - 2.0 * v1 / 5.0 + a1 / 20.0,
            p1 - v1 / 5.0,
            p1,
        ]
    )


def astar(occupancy: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """Shortest 8-connected path of free cells; diagonal moves may not cut an occupied corner.

    :param occupancy: bool grid, True where blocked.
    :param start: ``(row, col)`` of the start cell.
    :param goal: ``(row, col)`` of the goal cell.
    :return: the cells from start to goal inclusive.
    :raises UnreachableGoalError: when start or goal is blocked or no path joins them.
    """
    rows, cols = occupancy.shape
    for name, (r, c) in (("start", start), ("goal", goal)):
        if not (0 <= r < rows and 0 <= c < cols) or occupancy[r, c]:
            raise UnreachableGoalError(f"the {name} cell {(r, c)} is outside the floor or inside an (inflated) wall")

    def heuristic(cell: tuple[int, int]) -> float:
        dr, dc = abs(cell[0] - goal[0]), abs(cell[1] - goal[1])
        return max(dr, dc) + (_SQRT2 - 1.0) * min(dr, dc)  # octile distance: exact on an empty grid

    g = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(heuristic(start), 0.0, start)]
    closed: set[tuple[int, int]] = set()
    while heap:
        _, cost, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        if cell == goal:
            path = [cell]
            while path[-1] in parent:
                path.append(parent[path[-1]])
            return path[::-1]
        closed.add(cell)
        r, c = cell
        for dr, dc in _NEIGHBOURS:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or occupancy[nr, nc] or (nr, nc) in closed:
                continue
            if dr and dc and (occupancy[r, nc] or occupancy[nr, c]):
                continue
            new_cost = cost + (_SQRT2 if dr and dc else 1.0)
            if new_cost < g.get((nr, nc), math.inf):
                g[(nr, nc)] = new_cost
                parent[(nr, nc)] = cell
                heapq.heappush(heap, (new_cost + heuristic((nr, nc)), new_cost, (nr, nc)))
    raise UnreachableGoalError(f"no collision-free path from cell {start} to cell {goal}")


def points_free(map_spec: MapSpec, points: np.ndarray) -> np.ndarray:
    """Whether each world point ``(x, y)`` lies on the floor and outside every inflated wall.

    :param map_spec: the floor plan.
    :param points: shape ``(m, 2)``.
    :return: bool array of shape ``(m,)``.
    """
    occ = map_spec.occupancy
    assert occ is not None
    xmin, _, ymin, _ = map_spec.bounds
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    cols = np.floor((pts[:, 0] - xmin) / map_spec.resolution).astype(int)
    rows = np.floor((pts[:, 1] - ymin) / map_spec.resolution).astype(int)
    inside = (rows >= 0) & (rows < occ.shape[0]) & (cols >= 0) & (cols < occ.shape[1])
    free = np.zeros(len(pts), dtype=bool)
    free[inside] = ~occ[rows[inside], cols[inside]]
    return free


def segment_free(map_spec: MapSpec, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the straight segment from ``a`` to ``b`` stays free (sampled at a quarter cell).

    :param map_spec: the floor plan.
    :param a: start point ``(x, y)``.
    :param b: end point ``(x, y)``.
    """
    n = max(2, math.ceil(float(np.hypot(*(np.asarray(b) - np.asarray(a)))) / (map_spec.resolution / 4)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return bool(points_free(map_spec, (1 - t) * np.asarray(a) + t * np.asarray(b)).all())


def nearest_free_cell(map_spec: MapSpec, x: float, y: float, max_distance: float) -> tuple[int, int] | None:
    """The free cell nearest to ``(x, y)`` within ``max_distance`` metres, or None.

    :param map_spec: the floor plan.
    :param x: world x.
    :param y: world y.
    :param max_distance: search radius in metres.
    """
    occ = map_spec.occupancy
    assert occ is not None
    free_rc = np.argwhere(~occ)
    if len(free_rc) == 0:
        return None
    xmin, _, ymin, _ = map_spec.bounds
    centres = np.column_stack(
        [xmin + (free_rc[:, 1] + 0.5) * map_spec.resolution, ymin + (free_rc[:, 0] + 0.5) * map_spec.resolution]
    )
    d = np.hypot(centres[:, 0] - x, centres[:, 1] - y)
    i = int(np.argmin(d))
    return (int(free_rc[i, 0]), int(free_rc[i, 1])) if d[i] <= max_distance else None


def inflate(map_spec: MapSpec, clearance: float) -> MapSpec:
    """A copy of ``map_spec`` whose occupancy grid is dilated by ``clearance`` metres.

    :param map_spec: the floor plan.
    :param clearance: extra margin around the (already robot-inflated) walls, metres.
    """
    radius = math.ceil(clearance / map_spec.resolution)
    disk = np.hypot(*np.mgrid[-radius : radius + 1, -radius : radius + 1]) <= radius
    return dataclasses.replace(map_spec, occupancy=ndimage.binary_dilation(map_spec.occupancy, disk))


@dataclass
class GlobalPath:
    """A smoothed, collision-checked path from start to goal.

    :param control_points: quintic Bézier control points, shape ``(n_segments, 6, 2)``.
    :param key_points: the joins of the segments, shape ``(n_segments + 1, 2)``.
    :param grid_path: the A* polyline the curve was fitted to, shape ``(m, 2)``.
    :param points: dense samples of the curve, shape ``(k, 2)``.
    :param arc_length: cumulative length at each dense sample, shape ``(k,)``.
    :param waypoints: points every ``waypoint_spacing`` metres along the curve, ending at the goal.
    """

    control_points: np.ndarray
    key_points: np.ndarray
    grid_path: np.ndarray
    points: np.ndarray
    arc_length: np.ndarray
    waypoints: np.ndarray

    @property
    def length(self) -> float:
        """Length of the curve in metres."""
        return float(self.arc_length[-1])

    @property
    def goal(self) -> np.ndarray:
        """The last point of the path."""
        return self.points[-1]

    def project(self, xy: np.ndarray) -> tuple[float, float]:
        """Arc length of the curve's point nearest to ``xy``, and the distance to it.

        :param xy: a world point.
        """
        d = np.hypot(self.points[:, 0] - xy[0], self.points[:, 1] - xy[1])
        i = int(np.argmin(d))
        return float(self.arc_length[i]), float(d[i])

    def point_at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Point and unit tangent of the curve at arc length ``s`` (clipped to the curve).

        :param s: arc length in metres.
        """
        s = float(np.clip(s, 0.0, self.length))
        i = int(np.clip(np.searchsorted(self.arc_length, s), 1, len(self.points) - 1))
        a, b = self.points[i - 1], self.points[i]
        span = self.arc_length[i] - self.arc_length[i - 1]
        w = 0.0 if span <= 0 else (s - self.arc_length[i - 1]) / span
        tangent = b - a
        norm = float(np.hypot(*tangent))
        return a + w * (b - a), tangent / norm if norm > 0 else np.array([1.0, 0.0])


def _shortcut(map_spec: MapSpec, polyline: np.ndarray) -> list[int]:
    """Indices of a greedy line-of-sight subset of the polyline, first and last included."""
    keep = [0]
    i = 0
    while i < len(polyline) - 1:
        j = len(polyline) - 1
        while j > i + 1 and not segment_free(map_spec, polyline[i], polyline[j]):
            j -= 1
        keep.append(j)
        i = j
    return keep


def _tangents(points: np.ndarray, straight: set[int], tension: float) -> np.ndarray:
    """Catmull-Rom-like tangents, scaled by the shorter neighbouring segment; zero where straight."""
    n = len(points)
    v = np.zeros_like(points)
    for i in range(n):
        if i in straight or n < 2:
            continue
        prev_pt, next_pt = points[max(i - 1, 0)], points[min(i + 1, n - 1)]
        direction = next_pt - prev_pt
        norm = float(np.hypot(*direction))
        if norm == 0:
            continue
        lengths = [float(np.hypot(*(points[k + 1] - points[k]))) for k in (i - 1, i) if 0 <= k < n - 1]
        v[i] = tension * min(lengths) * direction / norm
    return v


def fit_bernstein(
    map_spec: MapSpec,
    polyline: np.ndarray,
    tension: float = 1.0,
    samples_per_metre: float = 40.0,
) -> np.ndarray:
    """Piecewise quintic Bézier through a shortcut of ``polyline``, collision-free on ``map_spec``.

    :param map_spec: the floor plan whose occupancy grid the curve must avoid.
    :param polyline: a collision-free polyline (e.g. A* cell centres), shape ``(m, 2)``.
    :param tension: scale of the join tangents; 0 gives the straight polyline.
    :param samples_per_metre: density of the collision check along each segment.
    :return: control points, shape ``(n_segments, 6, 2)``.
    """
    polyline = np.asarray(polyline, dtype=float)
    if len(polyline) < 2:
        polyline = np.vstack([polyline, polyline])
    keys = _shortcut(map_spec, polyline)
    straight: set[int] = set()  # positions in ``keys`` whose tangent is forced to zero
    zero = np.zeros(2)
    # Each pass either adds a key point or straightens one, so this ends within 2 * len(polyline) passes.
    for _ in range(2 * len(polyline) + 1):
        pts = polyline[keys]
        v = _tangents(pts, straight, tension)
        ctrl = np.stack([quintic_hermite(pts[i], v[i], zero, pts[i + 1], v[i + 1], zero) for i in range(len(pts) - 1)])
        bad = None
        for i, c in enumerate(ctrl):
            n = max(8, math.ceil(float(np.hypot(*(pts[i + 1] - pts[i]))) * samples_per_metre))
            if not points_free(map_spec, bezier(c, np.linspace(0.0, 1.0, n))).all():
                bad = i
                break
        if bad is None:
            return ctrl
        if keys[bad + 1] - keys[bad] > 1:
            keys.insert(bad + 1, (keys[bad] + keys[bad + 1]) // 2)
            straight = {k + 1 if k > bad else k for k in straight}
        else:
            straight |= {bad, bad + 1}
    raise RuntimeError("Bernstein smoothing did not converge")  # unreachable: see the pass bound above


def plan_path(
    map_spec: MapSpec,
    start: tuple[float, float],
    goal: tuple[float, float],
    waypoint_spacing: float = 0.5,
    tension: float = 1.0,
    snap_distance: float | None = None,
    clearance: float = 0.2,
) -> GlobalPath:
    """Plan a smoothed, collision-free path on the floor plan.

    The path is planned on the occupancy grid inflated by a further ``clearance``, so that noisy
    actuation near a wall does not scrape it; where that blocks the way (a narrow door, a start or
    goal near a wall) it falls back to the map's own grid.

    :param map_spec: the floor plan.
    :param start: start position ``(x, y)``, metres.
    :param goal: goal position ``(x, y)``, metres.
    :param waypoint_spacing: distance between waypoints along the curve, metres.
    :param tension: scale of the Bézier join tangents (0: straight polyline).
    :param snap_distance: a start inside an inflated wall is moved to the nearest free cell within this
        distance (default: the robot radius plus one cell), since odometry may place the robot there.
    :param clearance: extra margin around the inflated walls, metres (0 disables it).
    :raises UnreachableGoalError: when the goal is blocked or not connected to the start.
    """
    if snap_distance is None:
        snap_distance = map_spec.robot_radius + map_spec.resolution
    if clearance > 0:
        try:
            return plan_path(
                inflate(map_spec, clearance),
                start,
                goal,
                waypoint_spacing,
                tension,
                snap_distance + clearance,
                clearance=0.0,
            )
        except UnreachableGoalError:
            pass
    start_xy = np.asarray(start, dtype=float)
    goal_xy = np.asarray(goal, dtype=float)
    if not points_free(map_spec, goal_xy[None])[0]:
        raise UnreachableGoalError(
            f"goal {tuple(np.round(goal_xy, 3))} on {map_spec.name} is outside the floor or inside an inflated wall"
        )
    start_cell = map_spec.world_to_cell(*start_xy)
    if not points_free(map_spec, start_xy[None])[0]:
        snapped = nearest_free_cell(map_spec, *start_xy, snap_distance)
        if snapped is None:
            raise UnreachableGoalError(
                f"start {tuple(np.round(start_xy, 3))} on {map_spec.name} is more than {snap_distance:.2f} m "
                "from any free cell"
            )
        start_cell = snapped
        start_xy = np.asarray(map_spec.cell_to_world(*snapped))
    try:
        cells = astar(map_spec.occupancy, start_cell, map_spec.world_to_cell(*goal_xy))
    except UnreachableGoalError as err:
        raise UnreachableGoalError(f"on {map_spec.name}: {err}") from err
    polyline = np.array([map_spec.cell_to_world(r, c) for r, c in cells], dtype=float)
    # The exact start and goal replace their cell centres; both lie in those (free) cells.
    polyline[0], polyline[-1] = start_xy, goal_xy
    ctrl = fit_bernstein(map_spec, polyline, tension=tension)
    t = np.linspace(0.0, 1.0, 33)
    points = np.vstack([bezier(c, t)[: -1 if i < len(ctrl) - 1 else None] for i, c in enumerate(ctrl)])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    n_wp = max(1, math.ceil(arc[-1] / waypoint_spacing))
    targets = np.linspace(arc[-1] / n_wp, arc[-1], n_wp)
    waypoints = np.column_stack([np.interp(targets, arc, points[:, k]) for k in range(2)])
    return GlobalPath(
        control_points=ctrl,
        key_points=np.vstack([ctrl[:, 0], ctrl[-1:, -1]]),
        grid_path=polyline,
        points=points,
        arc_length=arc,
        waypoints=waypoints,
    )
