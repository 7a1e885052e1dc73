"""Free functions on mesh arrays, each written once: edges, boundaries, areas, normals, a rigid (Kabsch)
fit, skinning, level sets, face labels.

Every function takes and returns plain arrays whose shapes its docstring states; the cached
:class:`kinskel.surface.Surface` calls them, as trimesh's ``Trimesh`` calls its free functions, and so do
the rig, the file readers and writers and the test animations, instead of their own copies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _scipy  # noqa: F401  (before scipy.sparse: its shim without numpy's unused submodules)
import scipy.sparse as sp  # noqa: E402
from scipy.sparse.csgraph import connected_components

from ._fits import kabsch_rotations

__all__ = ["mesh_edges", "edge_face_counts", "boundary_edges", "boundary_loops", "components",
           "face_areas", "face_normals", "vertex_normals", "rigid_motions", "kabsch_sums", "kabsch_trace",
           "row_norms", "sorted_quantiles", "sort_order",
           "point_major",
           "translation_matrices",
           "linear_blend_skinning", "ContourSet", "level_segments", "face_labels", "sorted_unique"]

FRAME_BLOCK = 256  # frames per block when contours are measured in every frame


def mesh_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges of a triangle mesh and the edge of every face side.

    Parameters
    ----------
    faces : (m, 3) int

    Returns
    -------
    edges : (E, 2) int64, each row sorted (``edges[:, 0] < edges[:, 1]``), rows in increasing order
    face_edges : (m, 3) int64, ``face_edges[f, k]`` is the edge from corner k to corner k+1 of face f

    Examples
    --------
    >>> mesh_edges(np.array([[0, 1, 2], [2, 1, 3]]))[0].tolist()
    [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]
    """
    faces = np.asarray(faces, dtype=np.int64)
    start, end = faces.ravel(), faces[:, [1, 2, 0]].ravel()  # side 3 f + k: corner k to corner k + 1
    n = max(int(faces.max(initial=-1)) + 1, 1)
    keys, inverse = _unique_inverse(np.minimum(start, end) * n + np.maximum(start, end), bound=n * n)
    return np.stack(np.divmod(keys, n), axis=1), inverse.reshape(-1, 3)


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique(values)`` of integers, or of floats without NaN, by one sort: numpy 2's own (a hash
    table of the values, then a sort of those found) costs 1.5-4x more on the tens to hundreds of
    values of the joint stage's many calls."""
    ordered = np.sort(np.ravel(values))
    keep = np.empty(len(ordered), dtype=bool)
    keep[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
    return ordered[keep]


def _unique_inverse(keys: np.ndarray, bound: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(U,) sorted unique values of int64 ``keys`` (k,) and (k,) int64 index of each key among them:
    np.unique(keys, return_inverse=True) with one unstable sort (the inverse does not depend on the
    order among equal keys); ``bound`` as for :func:`sort_order`."""
    order, ordered = sort_order(keys, bound)
    new = np.empty(len(keys), dtype=bool)
    new[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=new[1:])
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return ordered[new], inverse


def sort_order(keys: np.ndarray, bound: int | None = None, stable: bool = False):
    """(k,) int64 order that sorts int64 ``keys`` (k,), and the sorted keys.

    With ``bound`` (the keys are in [0, bound)), each key is packed with its position into one int64
    when both fit, and these are sorted as values: numpy sorts int64 values with SIMD, several times
    faster than it argsorts them (0.07 s against 0.47 s for the 6M sides of a 1M-vertex mesh); equal
    keys then keep their order. Else np.argsort, stable when ``stable``."""
    bits = max(len(keys) - 1, 1).bit_length()
    if bound is not None and len(keys) > _PACKED_SORT and bound <= 1 << (63 - bits):
        packed = np.left_shift(keys, bits)
        packed |= np.arange(len(keys))
        packed.sort()
        order = packed & ((1 << bits) - 1)
        return order, np.right_shift(packed, bits, out=packed)
    order = np.argsort(keys, kind="stable" if stable else None)
    return order, keys[order]


_PACKED_SORT = 1 << 12
"""Keys above which :func:`sort_order` packs them with their positions (below, argsort is as fast)."""


def edge_face_counts(face_edges: np.ndarray, n_edges: int) -> np.ndarray:
    """(E,) int64 number of faces on every edge: 1 on a boundary, 2 inside, more where non-manifold."""
    return np.bincount(np.asarray(face_edges).ravel(), minlength=n_edges)


def boundary_edges(edges: np.ndarray, face_edges: np.ndarray) -> np.ndarray:
    """(B, 2) int64 the edges (from :func:`mesh_edges`) that belong to a single face."""
    return edges[edge_face_counts(face_edges, len(edges)) == 1]


def components(edges: np.ndarray, n_vertices: int) -> tuple[int, np.ndarray]:
    """Connected components of the graph of ``edges`` (E, 2) on ``n_vertices`` vertices: their count and
    the (n,) int label of every vertex (labels in order of each component's lowest vertex)."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if n_vertices + len(edges) <= _SMALL_GRAPH:
        return _small_components(edges, n_vertices)
    graph = sp.coo_matrix((np.ones(len(edges), dtype=np.int8), (edges[:, 0], edges[:, 1])),
                          shape=(n_vertices, n_vertices))
    return connected_components(graph, directed=False)


_SMALL_GRAPH = 256
"""Vertices plus edges up to which :func:`components` joins the edges one by one (a skeleton's graph):
scipy's sparse matrix and validation cost some 100 us a call, ten times the few joins."""


def _small_components(edges: np.ndarray, n_vertices: int) -> tuple[int, np.ndarray]:
    """:func:`components` of a small graph, as scipy gives them (int32 labels in order of each
    component's lowest vertex), by union-find with the lower root kept."""
    root = list(range(n_vertices))

    def find(x):
        while root[x] != x:
            root[x] = root[root[x]]
            x = root[x]
        return x
    for a, b in edges.tolist():  # a loop over the few edges of a small graph
        ra, rb = find(a), find(b)
        if ra != rb:
            root[max(ra, rb)] = min(ra, rb)
    lowest = np.array([find(v) for v in range(n_vertices)], dtype=np.int64)
    ids, label = _unique_inverse(lowest)
    return len(ids), label.astype(np.int32)


def boundary_loops(rim: np.ndarray, n_vertices: int) -> tuple[np.ndarray, int]:
    """The loops that the boundary edges ``rim`` (B, 2) form on a manifold mesh.

    Returns
    -------
    vertex_loop : (n,) int64, loop of every vertex (-1: not on the boundary), loops numbered in order of
        their lowest vertex
    n_loops : int
    """
    vertex_loop = np.full(n_vertices, -1, dtype=np.int64)
    if len(rim) == 0:
        return vertex_loop, 0
    label = components(rim, n_vertices)[1]
    on_rim = np.unique(rim)
    ids, compact = np.unique(label[on_rim], return_inverse=True)
    vertex_loop[on_rim] = compact
    return vertex_loop, len(ids)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1], u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(..., m, 3) float64 cross product of the two sides at every face's first corner."""
    faces = np.asarray(faces, dtype=np.int64)
    p = [np.asarray(vertices)[..., faces[:, k], :].astype(np.float64) for k in range(3)]
    return _cross(p[1] - p[0], p[2] - p[0])


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(..., m) float64 area of every face of ``vertices`` (..., n, 3).

    Examples
    --------
    >>> face_areas(np.array([[0., 0, 0], [2, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]])).tolist()
    [1.0]
    """
    c = _face_cross(vertices, faces)
    return 0.5 * np.sqrt(np.einsum("...k,...k->...", c, c))


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(..., m, 3) float64 unit normals of the faces (right-hand rule); degenerate faces get (0, 0, 0)."""
    c = _face_cross(vertices, faces)
    # np.linalg.norm, not face_areas' einsum (which rounds differently in the last bit): the renderer's
    # shading stays bit for bit what it was when it had its own copy
    length = np.linalg.norm(c, axis=-1, keepdims=True)
    return c / np.where(length > 0, length, 1.0)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) float64 unit area-weighted vertex normals of ``vertices`` (n, 3); a vertex in no face of
    positive area gets +Z."""
    faces = np.asarray(faces, dtype=np.int64)
    c = _face_cross(vertices, faces)
    normals = np.zeros((len(vertices), 3))
    for corner in range(3):  # three scatter-adds, one per corner
        np.add.at(normals, faces[:, corner], c)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 1e-30, normals / np.maximum(length, 1e-300), [0.0, 0.0, 1.0])


def row_norms(x: np.ndarray) -> np.ndarray:
    """(...,) float64 Euclidean lengths of the rows of ``x`` (..., 3): ``np.linalg.norm(x, axis=-1)`` to
    the last bit (the same sum, (x0^2 + x1^2) + x2^2), four times faster on many rows (numpy's
    reductions over an axis of length 3 are slow)."""
    x = np.asarray(x)
    return np.sqrt(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1] + x[..., 2] * x[..., 2])


def sorted_quantiles(values: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(Q,) ``np.quantile(values, q)`` (linear interpolation) of values (k,) float64 already sorted and
    free of NaN, for quantiles ``q`` (Q,) in [0, 1], to the last bit: numpy's virtual indices, bounds
    and lerp, without the partition (on sorted values a no-op) that costs most of its call."""
    n = len(values)
    virtual = (n - 1) * np.asarray(q, dtype=np.float64)
    previous = np.floor(virtual)
    following = previous + 1
    previous[virtual >= n - 1] = following[virtual >= n - 1] = -1
    previous[virtual < 0] = following[virtual < 0] = 0
    previous, following = previous.astype(np.intp), following.astype(np.intp)
    a, b = values[previous], values[following]
    gamma = virtual - previous
    step = b - a
    return np.where(gamma >= 0.5, b - step * (1 - gamma), a + step * gamma)


def point_major(vertices: np.ndarray, max_bytes: int = 32 << 20, max_frames: int = 256):
    """(n, T, 3) ``vertices`` (T, n, 3) copied point-major in their own precision, or None when they
    are over ``max_bytes`` or ``max_frames`` (a long or large animation is not copied whole: the
    joint fits and the embedding hold one copy each, 64 MB at most). A point set is then read in rows
    of T * 3 values, not in T strided pieces."""
    vertices = np.asarray(vertices)
    if vertices.ndim != 3 or len(vertices) > max_frames or vertices.nbytes > max_bytes:
        return None
    if vertices.shape[2] != 3 or vertices.dtype.hasobject:
        return np.ascontiguousarray(np.swapaxes(vertices, 0, 1))
    # each point's three coordinates moved as one item: a third of the element copies
    T, n = vertices.shape[:2]
    items = np.ascontiguousarray(vertices).view(np.dtype((np.void, 3 * vertices.itemsize)))[..., 0]
    return np.ascontiguousarray(items.T).view(vertices.dtype).reshape(n, T, 3)


def rigid_motions(rest: np.ndarray, moving: np.ndarray, weights: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transforms from ``rest`` (n, 3) to every frame of ``moving`` (T, n, 3).

    Kabsch's method batched over frames: ``moving[t] ~ rest @ R[t].T + trans[t]``, optionally weighted
    by ``weights`` (n,).

    Returns
    -------
    R : (T, 3, 3) rotations (det +1)
    trans : (T, 3)
    """
    H, q0, p0 = kabsch_sums(rest, moving, weights)
    R = kabsch_rotations(H)                          # V diag(1,1,d) U^T of H = U S V^T
    return R, q0 - np.matmul(R, p0)


def kabsch_sums(rest: np.ndarray, moving: np.ndarray, weights: np.ndarray | None = None):
    """What :func:`rigid_motions` fits its rotations to: the weighted cross-covariances H (T, 3, 3) of
    ``rest`` (n, 3) with every frame of ``moving`` (T, n, 3), the frames' weighted centroids q0 (T, 3)
    and the rest's p0 (3,); the transform of frame t is ``R_t = kabsch_rotations(H)[t]``,
    ``trans_t = q0_t - R_t p0``. Fits of several point sets stack their H for one batch of rotations."""
    rest = np.asarray(rest, dtype=np.float64)
    moving = np.asarray(moving)
    # ones / n, as ones / ones.sum() gives them
    w = np.full(len(rest), 1.0 / max(len(rest), 1)) if weights is None else np.asarray(weights, dtype=np.float64)
    if weights is not None:
        w = w / max(w.sum(), 1e-300)
    p0 = w @ rest                                     # (3,)
    # the weighted centroid q0 (T, 3) and the cross-covariance sum_n w_n P_n (Q_tn - q0_t)^T (T, 3, 3) in
    # one matrix product; the q0 term of the latter vanishes since sum_n w_n P_n = 0, so no centred copy
    # of the frames is needed
    weighted = np.concatenate([w[:, None] * (rest - p0), w[:, None]], axis=1)     # (n, 4)
    if len(moving) <= _CAST_FRAMES:
        sums = _weighted_sums(weighted, moving)
    else:
        sums = np.concatenate([_weighted_sums(weighted, moving[begin:begin + _CAST_FRAMES])
                               for begin in range(0, len(moving), _CAST_FRAMES)])  # (T, 4, 3)
    return sums[:, :3], sums[:, 3], p0


def kabsch_trace(H: np.ndarray) -> np.ndarray:
    """(...,) float64: the largest ``trace(R^T H)`` over rotations R (det +1) of the 3 x 3 matrices ``H``
    (..., 3, 3): the sum of their singular values, the smallest negated where det H < 0 (Kabsch's
    correction). A least-squares rigid fit leaves ``spread - 2 kabsch_trace(H)`` of squared residual
    (H its cross-covariance), so a fit's quality needs no rotation and no SVD.

    The value is the largest root p of ``((p^2 - |H|^2) / 2)^2 - 2 det(H) p - |cof H|^2`` (the
    characteristic quartic of Horn's quaternion matrix, as Theobald's QCP method solves it; its roots
    are S1 + S2 + S3', S1 - S2 - S3', -S1 + S2 - S3', -S1 - S2 + S3' with S3' = sign(det H) S3), by
    Newton's method from the upper bound ``sqrt(|H|^2 + 2 sqrt(3) |cof H|)``: the quartic is convex
    beyond its largest root, so p falls monotonically to it, to the last bits in a few vectorised steps,
    where LAPACK's SVD loops over the matrices one by one. Where det H < 0 the root is double when
    S2 = S3, and Newton's method finds only half its digits: those matrices, and any not converged, are
    left to the SVD.

    Examples
    --------
    >>> kabsch_trace(np.diag([3.0, 2.0, -1.0])[None]).round(12).tolist()
    [4.0]
    """
    H = np.asarray(H, dtype=np.float64)
    shape, H = H.shape[:-2], H.reshape(-1, 3, 3)
    a, b, c, d, e, f, g, h, i = np.ascontiguousarray(H.reshape(-1, 9).T)  # entries, row by row
    cof = (e * i - f * h, f * g - d * i, d * h - e * g, c * h - b * i, a * i - c * g, b * g - a * h,
           b * f - c * e, c * d - a * f, a * e - b * d)
    two_det = 2.0 * (a * cof[0] + b * cof[1] + c * cof[2])
    norm2 = sum(x * x for x in (a, b, c, d, e, f, g, h, i))
    cof2 = sum(x * x for x in cof)
    p = np.sqrt(norm2 + 2.0 * np.sqrt(3.0 * cof2))
    reflected = two_det < 0  # left to the SVD
    done = reflected.copy()
    for _ in range(_NEWTON_STEPS):  # a loop over Newton steps, each on every matrix
        excess = p * p - norm2
        slope = p * excess - two_det
        step = np.divide(0.25 * excess * excess - two_det * p - cof2, slope, out=np.zeros_like(p), where=slope > 0)
        p = np.where(done, p, p - step)
        # quadratic convergence: a step below 1e-13 of p leaves an error far below the last bit
        done |= ~(np.abs(step) > 1e-13 * p)
        if done.all():
            break
    redo = ~done | reflected
    if redo.any():
        S = np.linalg.svd(H[redo], compute_uv=False)
        p[redo] = S[:, 0] + S[:, 1] + np.where(reflected[redo], -1.0, 1.0) * S[:, 2]
    return p.reshape(shape)


_NEWTON_STEPS = 30


_CAST_FRAMES = 256  # frames cast to float64 at a time: a long float32 animation is not copied whole


def _weighted_sums(weighted: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(T, k, 3): ``weighted.T @ frames[t]`` for ``weighted`` (n, k) and ``frames`` (T, n, 3), one matrix
    product in float64 (BLAS, unlike einsum on mixed precisions)."""
    block = np.asarray(frames, dtype=np.float64)
    return np.tensordot(weighted, block, axes=([0], [1])).transpose(1, 0, 2)


def translation_matrices(offsets: np.ndarray) -> np.ndarray:
    """(..., 4, 4) float64 homogeneous translations by ``offsets`` (..., 3).

    Examples
    --------
    >>> translation_matrices([[1.0, 2.0, 3.0]])[0, :3, 3].tolist()
    [1.0, 2.0, 3.0]
    """
    offsets = np.asarray(offsets, dtype=np.float64)
    M = np.broadcast_to(np.eye(4), offsets.shape[:-1] + (4, 4)).copy()
    M[..., :3, 3] = offsets
    return M


def linear_blend_skinning(rest: np.ndarray, indices: np.ndarray, weights: np.ndarray,
                          transforms: np.ndarray) -> np.ndarray:
    """Linear blend skinning: every vertex moved by the weighted sum of its bones' transforms.

    Parameters
    ----------
    rest : (n, 3) float, the rest pose
    indices, weights : (n, k) int / float, every vertex's influences (bone index, weight)
    transforms : (T, K, 4, 4) float, every bone's transform from the rest pose in every frame

    Returns
    -------
    (T, n, 3) float64 skinned positions

    Examples
    --------
    >>> move = np.eye(4)[None, None].repeat(2, axis=1)
    >>> move[0, 1, :3, 3] = [2.0, 0.0, 0.0]              # bone 1 moves by +2 along x
    >>> linear_blend_skinning(np.zeros((1, 3)), [[0, 1]], [[0.5, 0.5]], move)
    array([[[1., 0., 0.]]])
    """
    rest = np.asarray(rest, dtype=np.float64)
    indices, weights = np.asarray(indices), np.asarray(weights)
    n, T, K = len(rest), transforms.shape[0], transforms.shape[1]
    W = sp.csr_matrix((np.ravel(weights), (np.repeat(np.arange(n), indices.shape[1]), np.ravel(indices))),
                      shape=(n, K))
    # one sparse product for all frames: the blended 3 x 4 matrix of every vertex in every frame
    rows = np.ascontiguousarray(np.moveaxis(transforms[:, :, :3, :], 1, 0)).reshape(K, T * 12)
    blended = np.moveaxis(np.asarray(W @ rows).reshape(n, T, 3, 4), 1, 0)  # (T, n, 3, 4)
    return np.einsum("tnab,nb->tna", blended[..., :3], rest) + blended[..., 3]


@dataclass
class ContourSet:
    """Contours given as line segments across triangles.

    Segment s lies in a triangle and joins the point ``(1 - t1[s]) p[a1[s]] + t1[s] p[b1[s]]`` to
    ``(1 - t2[s]) p[a2[s]] + t2[s] p[b2[s]]`` (p: vertex positions in any frame); it belongs to contour
    ``segment_contour[s]``.
    """

    segment_contour: np.ndarray
    a1: np.ndarray
    b1: np.ndarray
    t1: np.ndarray
    a2: np.ndarray
    b2: np.ndarray
    t2: np.ndarray
    n_contours: int

    def points(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment end points: two (..., S, 3) float64 arrays for positions (..., n, 3)."""
        t1 = self.t1[:, None]
        t2 = self.t2[:, None]
        positions = np.asarray(positions)

        def at(index):  # np.take: the same gather as positions[..., index, :], several times faster
            return np.take(positions, index, axis=-2)
        p1 = (1 - t1) * at(self.a1) + t1 * at(self.b1)
        p2 = (1 - t2) * at(self.a2) + t2 * at(self.b2)
        return p1, p2

    def _matrix(self) -> sp.csr_matrix:
        """(C, S) sparse indicator of the contour of every segment."""
        matrix = getattr(self, "_indicator", None)
        if matrix is None or matrix.shape[1] != len(self.segment_contour):
            n_segments = len(self.segment_contour)
            # the rows' columns in increasing order, as converting from coordinates lays them out
            columns = np.argsort(self.segment_contour, kind="stable")
            indptr = np.concatenate([[0], np.cumsum(np.bincount(self.segment_contour, minlength=self.n_contours))])
            matrix = sp.csr_matrix((np.ones(n_segments), columns, indptr), shape=(self.n_contours, n_segments))
            self._indicator = matrix
        return matrix

    def _sums(self, values: np.ndarray) -> np.ndarray:
        """Per-contour sums over segments: (F, C, k) for values (F, S, k), one sparse product."""
        F, S, k = values.shape
        flat = np.ascontiguousarray(values.transpose(1, 0, 2)).reshape(S, F * k)
        return np.asarray(self._matrix() @ flat).reshape(self.n_contours, F, k).transpose(1, 0, 2)

    def _per_frame(self, positions: np.ndarray, compute) -> np.ndarray:
        """``compute(block)`` on blocks of frames of ``positions`` (..., n, 3), concatenated: the (block,
        S, 3) temporaries stay small on long sequences (a loop over blocks of frames, not frames)."""
        positions = np.asarray(positions)
        if positions.ndim == 2:
            return compute(positions[None])[0]
        lead = positions.shape[:-2]
        frames = positions.reshape(-1, *positions.shape[-2:])
        blocks = [compute(frames[i:i + FRAME_BLOCK]) for i in range(0, len(frames), FRAME_BLOCK)]
        out = np.concatenate(blocks) if blocks else compute(frames)
        return out.reshape(*lead, *out.shape[1:])

    def lengths(self, positions: np.ndarray) -> np.ndarray:
        """(..., C) length of each contour."""
        def compute(block):
            p1, p2 = self.points(block)
            return self._sums(row_norms(p2 - p1)[..., None])[..., 0]
        return self._per_frame(positions, compute)

    def barycenters(self, positions: np.ndarray, by_point: np.ndarray | None = None) -> np.ndarray:
        """(..., C, 3) barycenter of each contour as a curve (segments weighted by length).

        A contour of zero length (a single point) gives the mean of its points. ``by_point``, optional:
        the same positions (T, n, 3) point-major, (n, T, 3) (:func:`point_major`), read instead of
        them: the segments' points are gathered in rows and summed without transposed copies.
        """
        count = np.bincount(self.segment_contour, minlength=self.n_contours)
        if by_point is not None:
            ends = [np.take(by_point, index, axis=0) for index in (self.a1, self.b1, self.a2, self.b2)]
            p1 = (1 - self.t1[:, None, None]) * ends[0] + self.t1[:, None, None] * ends[1]
            p2 = (1 - self.t2[:, None, None]) * ends[2] + self.t2[:, None, None] * ends[3]
            n_frames = by_point.shape[1]

            def by_segment(values):  # (S, T, k) -> (C, T, k): the sums of _sums, in the same order
                flat = values.reshape(len(values), n_frames * values.shape[-1])
                return np.asarray(self._matrix() @ flat).reshape(self.n_contours, n_frames, values.shape[-1])
            return self._curve_barycenters(p1, p2, by_segment, count[:, None, None]).transpose(1, 0, 2)
        return self._per_frame(positions, lambda block: self._curve_barycenters(
            *self.points(block), self._sums, count[:, None]))

    @staticmethod
    def _curve_barycenters(p1, p2, sums, count) -> np.ndarray:
        """Barycenters from the segments' end points ``p1``, ``p2`` by the per-contour ``sums`` (which
        sum over the segments' axis), ``count`` the segments per contour shaped to broadcast."""
        seg = row_norms(p2 - p1)[..., None]
        mid = 0.5 * (p1 + p2)
        # the weighted sums and the weights in one product; the plain means only for the contours of
        # zero length, if any
        both = sums(np.concatenate([seg * mid, seg], axis=-1))
        num, den = both[..., :3], both[..., 3:]
        if (den > 1e-300).all():
            return num / den
        plain = sums(mid) / np.maximum(count, 1)
        return np.where(den > 1e-300, num / np.maximum(den, 1e-300), plain)

    def mean(self, positions: np.ndarray, values: np.ndarray) -> np.ndarray:
        """(C,) length-weighted mean over each contour of a per-vertex field ``values`` (n,)."""
        p1, p2 = self.points(positions)
        seg = row_norms(p2 - p1)
        v1 = (1 - self.t1) * values[self.a1] + self.t1 * values[self.b1]
        v2 = (1 - self.t2) * values[self.a2] + self.t2 * values[self.b2]
        v = 0.5 * (v1 + v2)
        num = np.bincount(self.segment_contour, seg * v, minlength=self.n_contours)
        den = np.bincount(self.segment_contour, seg, minlength=self.n_contours)
        cnt = np.bincount(self.segment_contour, minlength=self.n_contours)
        plain = np.bincount(self.segment_contour, v, minlength=self.n_contours) / np.maximum(cnt, 1)
        return np.where(den > 0, num / np.where(den > 0, den, 1), plain)

    def subset(self, contours: np.ndarray) -> "ContourSet":
        """The contours listed in ``contours``, renumbered 0..len(contours)-1 in that order."""
        contours = np.asarray(contours, dtype=np.int64)
        remap = np.full(self.n_contours, -1, dtype=np.int64)
        remap[contours] = np.arange(len(contours))
        keep = remap[self.segment_contour] >= 0
        return ContourSet(remap[self.segment_contour[keep]], self.a1[keep], self.b1[keep],
                          self.t1[keep], self.a2[keep], self.b2[keep], self.t2[keep], len(contours))

    def renumbered(self, vertex_map: np.ndarray) -> "ContourSet":
        """The same segments with every vertex index ``v`` replaced by ``vertex_map[v]``."""
        return ContourSet(self.segment_contour, vertex_map[self.a1], vertex_map[self.b1], self.t1,
                          vertex_map[self.a2], vertex_map[self.b2], self.t2, self.n_contours)

    @classmethod
    def empty(cls) -> "ContourSet":
        return cls(*(np.zeros(0, dtype=np.int64),) * 7, n_contours=0)


def level_segments(corners: np.ndarray, f: np.ndarray, value: np.ndarray, mid_above: np.ndarray,
                   contour: np.ndarray, n_contours: int) -> ContourSet:
    """The segments where levels of the PL function ``f`` cross triangles.

    Parameters
    ----------
    corners : (S, 3) int, the corners of each crossed triangle in increasing order of f
    f : (n,) float
    value : (S,) float, the level crossing each triangle (between the values of its first and last corner)
    mid_above : (S,) bool, whether the middle corner lies above the level (which ties decide)
    contour : (S,) int, the contour of each segment
    n_contours : int

    Returns
    -------
    ContourSet: end 1 on the side from the lowest to the highest corner, end 2 on the side that the
    middle corner shares with the one on its other side of the level
    """
    lo, mid, hi = corners[:, 0], corners[:, 1], corners[:, 2]
    a2 = np.where(mid_above, lo, mid)
    b2 = np.where(mid_above, mid, hi)

    def param(a, b):
        span = f[b] - f[a]
        safe = np.where(span > 0, span, 1.0)
        return np.where(span > 0, np.clip((value - f[a]) / safe, 0.0, 1.0), 0.5)

    return ContourSet(np.asarray(contour, dtype=np.int64), lo, hi, param(lo, hi), a2, b2, param(a2, b2),
                      n_contours)


def face_labels(labels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) the label of every face from per-vertex ``labels`` (n,): the one two or three of its corners
    carry, else its first corner's.

    Examples
    --------
    >>> face_labels(np.array([0, 1, 1, 2]), np.array([[0, 1, 2], [0, 1, 3]])).tolist()
    [1, 0]
    """
    corner = np.asarray(labels)[np.asarray(faces, dtype=np.int64)]
    return np.where(corner[:, 1] == corner[:, 2], corner[:, 1], corner[:, 0])
