"""Vectorised descriptor matching: candidates in pixel windows or along epipolar lines, never all against all.

Guided matching is what keeps repetitive textures from producing confident wrong matches: a candidate must be
near where geometry predicts it, then have the smallest Hamming distance there by a margin (Lowe's ratio).
"""

from __future__ import annotations

import numpy as np


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamming distance between two equally long stacks of binary descriptors.

    :param a: (P, B) uint8 descriptors, B a multiple of 8 (32 for ORB).
    :param b: (P, B) uint8 descriptors.
    :return: (P,) int distances in bits.
    """
    x = np.ascontiguousarray(a).view(np.uint64) ^ np.ascontiguousarray(b).view(np.uint64)
    return np.bitwise_count(x).sum(axis=1, dtype=np.int64)


def window_pairs(query_uv: np.ndarray, kp_uv: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """All (query, keypoint) pairs whose pixel positions differ by at most ``radius`` in x and in y.

    Keypoints are bucketed on a grid of ``radius``-sized cells; each query looks at its 3×3 cell
    neighbourhood, found by binary search on the sorted cell keys.

    :param query_uv: (M, 2) predicted pixel positions.
    :param kp_uv: (N, 2) detected keypoint positions.
    :param radius: half-width of the square search window, pixels.
    :return: index arrays ``(qi, ki)`` of equal length.
    """
    empty = np.zeros(0, dtype=np.int64)
    if len(query_uv) == 0 or len(kp_uv) == 0:
        return empty, empty
    cell = float(max(radius, 1.0))
    kc = np.floor(kp_uv / cell).astype(np.int64)
    origin = kc.min(axis=0)
    kc -= origin
    ncols = int(kc[:, 0].max()) + 1
    nrows = int(kc[:, 1].max()) + 1
    keys = kc[:, 1] * ncols + kc[:, 0]
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    qc = np.floor(query_uv / cell).astype(np.int64) - origin
    c0 = np.maximum(qc[:, 0] - 1, 0)
    c1 = np.minimum(qc[:, 0] + 1, ncols - 1)
    queries = np.arange(len(query_uv))
    qx, qy = np.ascontiguousarray(query_uv[:, 0]), np.ascontiguousarray(query_uv[:, 1])
    kx, ky = np.ascontiguousarray(kp_uv[:, 0]), np.ascontiguousarray(kp_uv[:, 1])
    q_all, k_all = [], []
    for dy in (-1, 0, 1):
        row = qc[:, 1] + dy
        valid = (row >= 0) & (row < nrows) & (c1 >= c0)
        lo = np.searchsorted(sorted_keys, row * ncols + c0, side="left")
        hi = np.searchsorted(sorted_keys, row * ncols + c1, side="right")
        counts = np.where(valid, hi - lo, 0)
        total = int(counts.sum())
        if total == 0:
            continue
        qi = np.repeat(queries, counts)
        starts = np.cumsum(counts) - counts
        ki = order[np.arange(total) + np.repeat(lo - starts, counts)]
        # the window test per row of cells, before concatenating: fewer and smaller arrays, the same pairs
        keep = (np.abs(qx[qi] - kx[ki]) <= radius) & (np.abs(qy[qi] - ky[ki]) <= radius)
        q_all.append(qi[keep])
        k_all.append(ki[keep])
    if not q_all:
        return empty, empty
    return np.concatenate(q_all), np.concatenate(k_all)


def select_matches(
    qi: np.ndarray, ki: np.ndarray, dist: np.ndarray, max_distance: int, ratio: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-to-one matches from candidate pairs: best per query under a ratio test, then best per keypoint.

    :param qi: (P,) query index of each candidate pair.
    :param ki: (P,) keypoint index of each candidate pair.
    :param dist: (P,) descriptor distance of each pair.
    :param max_distance: largest accepted distance.
    :param ratio: the best distance must be below ``ratio`` times the second best of the same query.
    :return: ``(qi, ki, dist)`` of the accepted matches.
    """
    # a pair beyond max_distance / ratio can neither be accepted nor veto a best match under max_distance
    keep = dist <= max_distance / ratio
    qi, ki, dist = qi[keep], ki[keep], dist[keep]
    if len(qi) == 0:
        return qi, ki, dist
    order = np.argsort(qi * 1024 + dist, kind="stable")
    qs, ks, ds = qi[order], ki[order], dist[order]
    first = np.ones(len(qs), dtype=bool)
    first[1:] = qs[1:] != qs[:-1]
    idx = np.flatnonzero(first)
    nxt = idx + 1
    has_second = np.zeros(len(idx), dtype=bool)
    inside = nxt < len(qs)
    has_second[inside] = qs[nxt[inside]] == qs[idx[inside]]
    second = np.where(has_second, ds[np.minimum(nxt, len(qs) - 1)], np.iinfo(np.int64).max)
    best = ds[idx]
    ok = (best <= max_distance) & (best < ratio * second)
    qs, ks, ds = qs[idx[ok]], ks[idx[ok]], best[ok]
    # a keypoint claimed by several queries goes to the closest descriptor
    order = np.argsort(ks * 1024 + ds, kind="stable")
    qs, ks, ds = qs[order], ks[order], ds[order]
    first = np.ones(len(ks), dtype=bool)
    first[1:] = ks[1:] != ks[:-1]
    return qs[first], ks[first], ds[first]


def match_in_windows(
    query_uv: np.ndarray,
    query_desc: np.ndarray,
    kp_uv: np.ndarray,
    kp_desc: np.ndarray,
    radius: float,
    max_distance: int = 64,
    ratio: float = 0.9,
) -> tuple[np.ndarray, np.ndarray]:
    """Match predicted features to detected keypoints within a pixel window around each prediction.

    :param query_uv: (M, 2) predicted pixel positions (projected map points, or previous positions).
    :param query_desc: (M, 32) uint8 descriptors of the queries.
    :param kp_uv: (N, 2) keypoint positions.
    :param kp_desc: (N, 32) uint8 keypoint descriptors.
    :param radius: half-width of the search window, pixels.
    :param max_distance: largest accepted Hamming distance, bits.
    :param ratio: Lowe's ratio between best and second-best distance inside the window.
    :return: index arrays ``(qi, ki)`` of one-to-one matches.
    """
    qi, ki = window_pairs(query_uv, kp_uv, radius)
    if len(qi) == 0:
        return qi, ki
    qi, ki, _ = select_matches(qi, ki, hamming(query_desc[qi], kp_desc[ki]), max_distance, ratio)
    return qi, ki


def fundamental_from_poses(K: np.ndarray, T_cw1: np.ndarray, T_cw2: np.ndarray) -> np.ndarray:
    """Fundamental matrix ``F`` with ``x2ᵀ F x1 = 0`` between two posed views of one camera.

    :param K: 3×3 camera matrix.
    :param T_cw1: 4×4 pose of view 1.
    :param T_cw2: 4×4 pose of view 2.
    :return: 3×3 fundamental matrix.
    """
    T21 = T_cw2 @ np.linalg.inv(T_cw1)
    R, t = T21[:3, :3], T21[:3, 3]
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    Kinv = np.linalg.inv(K)
    return Kinv.T @ tx @ R @ Kinv


def match_epipolar(
    F: np.ndarray,
    uv1: np.ndarray,
    desc1: np.ndarray,
    uv2: np.ndarray,
    desc2: np.ndarray,
    max_epipolar_px: float = 2.0,
    max_distance: int = 50,
    ratio: float = 0.8,
) -> tuple[np.ndarray, np.ndarray]:
    """Match features of two posed views among pairs close to each other's epipolar line.

    :param F: 3×3 fundamental matrix from view 1 to view 2.
    :param uv1: (N1, 2) keypoints of view 1.
    :param desc1: (N1, 32) descriptors of view 1.
    :param uv2: (N2, 2) keypoints of view 2.
    :param desc2: (N2, 32) descriptors of view 2.
    :param max_epipolar_px: largest distance of ``uv2`` to the epipolar line of ``uv1``, pixels.
    :param max_distance: largest accepted Hamming distance, bits.
    :param ratio: Lowe's ratio among the candidates of one feature of view 1.
    :return: index arrays ``(i1, i2)`` of one-to-one matches.
    """
    empty = np.zeros(0, dtype=np.int64)
    if len(uv1) == 0 or len(uv2) == 0:
        return empty, empty
    lines = (np.c_[uv1, np.ones(len(uv1))] @ F.T).astype(np.float32)  # (N1, 3) epipolar lines in view 2
    band = max_epipolar_px * np.hypot(lines[:, 0], lines[:, 1])
    residual = lines @ np.c_[uv2, np.ones(len(uv2))].T.astype(np.float32)  # (N1, N2) unnormalised distances
    np.abs(residual, out=residual)
    i1, i2 = np.nonzero(residual <= band[:, None])
    if len(i1) == 0:
        return empty, empty
    i1, i2, _ = select_matches(i1, i2, hamming(desc1[i1], desc2[i2]), max_distance, ratio)
    return i1, i2
