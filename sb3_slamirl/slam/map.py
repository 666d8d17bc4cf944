"""The map: points in structure-of-arrays form (so projection and matching stay vectorised) and keyframes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Keyframe:
    """A frame kept for triangulation and bundle adjustment.

    :param index: position in the tracker's keyframe list.
    :param T_cw: 4×4 world-to-camera pose.
    :param uv: (N, 2) keypoint positions.
    :param desc: (N, 32) uint8 ORB descriptors.
    :param colors: (N, 3) uint8 image colour at each keypoint.
    :param point_ids: (N,) int64 id of the map point each keypoint observes, -1 for none.
    """

    index: int
    T_cw: np.ndarray
    uv: np.ndarray
    desc: np.ndarray
    colors: np.ndarray
    point_ids: np.ndarray


class MapPoints:
    """Map points stored as parallel arrays, ordered by id (ids only grow, so lookups are binary searches)."""

    def __init__(self) -> None:
        self.ids = np.zeros(0, dtype=np.int64)
        self.xyz = np.zeros((0, 3))
        self.desc = np.zeros((0, 32), dtype=np.uint8)
        self.colors = np.zeros((0, 3), dtype=np.uint8)
        self.normals = np.zeros((0, 3))  # unit mean viewing direction, for the view-angle visibility test
        self.n_visible = np.zeros(0, dtype=np.int64)  # frames in which the point was predicted in view
        self.n_found = np.zeros(0, dtype=np.int64)  # frames in which it was a pose inlier
        self.first_keyframe = np.zeros(0, dtype=np.int64)
        self.normal_eq = np.zeros((0, 4, 4))  # summed DLT AᵀA of the keyframe observations
        self._next_id = 0

    def __len__(self) -> int:
        return len(self.ids)

    def add(
        self,
        xyz: np.ndarray,
        desc: np.ndarray,
        colors: np.ndarray,
        normals: np.ndarray,
        keyframe: int,
        normal_eq: np.ndarray,
    ) -> np.ndarray:
        """Append points and return their new ids.

        :param xyz: (P, 3) positions.
        :param desc: (P, 32) uint8 descriptors.
        :param colors: (P, 3) uint8 colours.
        :param normals: (P, 3) unit viewing directions.
        :param keyframe: index of the keyframe that created them.
        :param normal_eq: (P, 4, 4) DLT normal equations of their observations so far.
        :return: (P,) int64 ids.
        """
        p = len(xyz)
        new_ids = np.arange(self._next_id, self._next_id + p, dtype=np.int64)
        self._next_id += p
        self.ids = np.concatenate([self.ids, new_ids])
        self.xyz = np.concatenate([self.xyz, xyz])
        self.desc = np.concatenate([self.desc, desc])
        self.colors = np.concatenate([self.colors, colors])
        self.normals = np.concatenate([self.normals, normals])
        self.n_visible = np.concatenate([self.n_visible, np.ones(p, dtype=np.int64)])
        self.n_found = np.concatenate([self.n_found, np.ones(p, dtype=np.int64)])
        self.first_keyframe = np.concatenate([self.first_keyframe, np.full(p, keyframe, dtype=np.int64)])
        self.normal_eq = np.concatenate([self.normal_eq, normal_eq])
        return new_ids

    def keep(self, mask: np.ndarray) -> None:
        """Drop every point where ``mask`` is False.

        :param mask: (N,) bool, True for points to keep.
        """
        for name in ("ids", "xyz", "desc", "colors", "normals", "n_visible", "n_found", "first_keyframe", "normal_eq"):
            setattr(self, name, getattr(self, name)[mask])

    def index_of(self, ids: np.ndarray) -> np.ndarray:
        """Array index of each id, -1 for ids no longer in the map.

        :param ids: int64 ids.
        :return: int64 indices.
        """
        ids = np.asarray(ids, dtype=np.int64)
        if len(self.ids) == 0:
            return np.full(ids.shape, -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self.ids, ids), len(self.ids) - 1)
        return np.where(self.ids[pos] == ids, pos, -1)
