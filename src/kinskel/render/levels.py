"""Level lines of a piecewise-linear function on a triangle mesh."""

from __future__ import annotations

import numpy as np

from ..geometry import level_segments as _crossing_segments

__all__ = ["level_segments"]


def level_segments(vertices: np.ndarray, faces: np.ndarray, f: np.ndarray, levels) -> tuple:
    """Segments of the level sets ``f = level`` of the PL function ``f``, for every level at once.

    Parameters
    ----------
    vertices : (..., n, 3) float, one frame or several
    faces : (m, 3) int
    f : (n,) float, one value per vertex
    levels : (L,) float

    Returns
    -------
    p1, p2 : (..., S, 3) float64, end points of the S segments
    level : (S,) int64, index into ``levels`` of each segment
    face : (S,) int64, the triangle each segment crosses

    Examples
    --------
    >>> v = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> p1, p2, level, face = level_segments(v, np.array([[0, 1, 2]]), np.array([0., 1, 1]), [0.5])
    >>> np.round(np.r_[p1[0], p2[0]], 2).tolist()
    [0.0, 0.5, 0.0, 0.5, 0.0, 0.0]
    """
    faces = np.asarray(faces, dtype=np.int64)
    f = np.asarray(f, dtype=np.float64)
    levels = np.sort(np.asarray(levels, dtype=np.float64).ravel())
    order = np.argsort(f[faces], axis=1, kind="stable")
    tri = np.take_along_axis(faces, order, axis=1)  # corners by increasing f
    lo, hi = tri[:, 0], tri[:, 2]
    # Levels strictly inside (f(lo), f(hi)) cross the triangle: one segment per (triangle, level).
    first = np.searchsorted(levels, f[lo], side="right")
    last = np.searchsorted(levels, f[hi], side="left")
    count = np.maximum(last - first, 0)
    face = np.repeat(np.arange(len(faces)), count)
    level = first[face] + np.arange(len(face)) - np.repeat(np.cumsum(count) - count, count)
    value = levels[level]
    corners = tri[face]
    segments = _crossing_segments(corners, f, value, value < f[corners[:, 1]], level, len(levels))
    p1, p2 = segments.points(np.asarray(vertices))
    return p1, p2, level.astype(np.int64), face.astype(np.int64)
