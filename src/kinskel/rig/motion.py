"""Bone motion: the best rigid transform of every segment from frame 0 (weighted Procrustes), vectorised
over frames with a batched SVD."""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from ..geometry import rigid_motions

__all__ = ["rigid_fit", "local_rotations", "rotation_angles", "refit_transforms", "skinning_moments",
           "segment_moments", "track_rows"]


def rigid_fit(rest: np.ndarray, frames: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Best rigid transforms (weighted Kabsch, :func:`kinskel.geometry.rigid_motions`) taking ``rest`` to
    every frame, as 4 x 4 matrices.

    Parameters
    ----------
    rest : (m, 3) float, points at frame 0
    frames : (T, m, 3) float, the same points in every frame
    weights : (m,) float >= 0, optional

    Returns
    -------
    (T, 4, 4) float64 transforms M with M @ [rest, 1] ~ frames (least squares, rotation det +1)
    """
    R, trans = rigid_motions(rest, frames, weights)
    M = np.zeros((len(R), 4, 4))
    M[:, :3, :3] = R
    M[:, :3, 3] = trans
    M[:, 3, 3] = 1.0
    return M


def local_rotations(rotations: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(T, J, 3, 3) rotation of every joint relative to its parent (the root's own rotation):
    ``R_parent^T R_joint`` of the world rotations ``rotations`` (T, J, 3, 3)."""
    parent_rot = np.where((parents < 0)[None, :, None, None], np.eye(3),
                          rotations[:, np.maximum(parents, 0)])
    return np.matmul(np.swapaxes(parent_rot, -1, -2), rotations)


def rotation_angles(R: np.ndarray) -> np.ndarray:
    """Angle in degrees of rotation matrices (..., 3, 3)."""
    cos = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def track_rows(frames: np.ndarray) -> np.ndarray:
    """(n, T * 3) float64: the vertex tracks of ``frames`` (T, n, 3), one row per vertex (the layout of
    the least-squares fits); a copy made by blocks of vertices in parallel (on samba a transpose of 42
    MB, which numpy makes in one thread)."""
    frames = np.ascontiguousarray(frames, dtype=np.float64)
    T, n = frames.shape[:2]
    out = np.empty((n, 3 * T))
    _track_copy(frames, out)
    return out


TRACK_BLOCK = 256
"""Vertices per block of :func:`_track_copy` (their rows of every frame, a few kB each, stay in cache)."""


@numba.njit(cache=True, nogil=True, parallel=True)
def _track_copy(frames, out):  # pragma: no cover - compiled
    """``out[i, 3 t + e] = frames[t, i, e]``, blocks of :data:`TRACK_BLOCK` vertices in parallel."""
    T, n = frames.shape[:2]
    for b in numba.prange((n + TRACK_BLOCK - 1) // TRACK_BLOCK):
        lo, hi = b * TRACK_BLOCK, min(n, (b + 1) * TRACK_BLOCK)
        for t in range(T):
            f = frames[t]
            for i in range(lo, hi):
                o = out[i]
                o[3 * t], o[3 * t + 1], o[3 * t + 2] = f[i, 0], f[i, 1], f[i, 2]


def frame_sums(frames: np.ndarray) -> np.ndarray:
    """(T, 3) every frame's sum of the vertices of ``frames`` (T, n, 3), ``frames.sum(axis=1)``: numpy adds
    a C-contiguous float64 array's vertices one after the other (samba: 34 ms in one thread), as the
    compiled loop does, frames in parallel (the same bits); any other array goes to numpy."""
    frames = np.asarray(frames)
    if frames.dtype != np.float64 or not frames.flags.c_contiguous or frames.ndim != 3 or frames.shape[2] != 3:
        return frames.sum(axis=1)
    return _frame_sums(frames)


@numba.njit(cache=True, nogil=True, parallel=True)
def _frame_sums(frames):  # pragma: no cover - compiled
    T, n = frames.shape[:2]
    out = np.zeros((T, 3))
    for t in numba.prange(T):
        f = frames[t]
        a0 = a1 = a2 = 0.0
        for i in range(n):
            a0 += f[i, 0]
            a1 += f[i, 1]
            a2 += f[i, 2]
        out[t, 0], out[t, 1], out[t, 2] = a0, a1, a2
    return out


def skinning_moments(rest: np.ndarray, tracks: np.ndarray, indices: np.ndarray, weights: np.ndarray,
                     n_bones: int) -> tuple[np.ndarray, np.ndarray]:
    """The sums over vertices that the linear-blend-skinning objective needs, for fixed weights.

    With homogeneous rest points ``p_i`` and frames ``y_i(t)``,
    ``sum_i |sum_j w_ij M_j(t) p_i - y_i(t)|^2`` depends on the data only through
    ``Q_jk = sum_i w_ij w_ik p_i p_i^T`` and ``A_j(t) = sum_i w_ij y_i(t) p_i^T`` (one compiled pass over
    the vertices, skipping zero weights).

    Parameters
    ----------
    rest : (n, 3), tracks : (n, T * 3) (see :func:`track_rows`), indices, weights : (n, k)
    n_bones : int

    Returns
    -------
    Q : (K, K, 4, 4), A : (K, T, 3, 4)
    """
    Q, A = _skinning_moments(np.ascontiguousarray(rest, dtype=np.float64),
                             np.ascontiguousarray(tracks, dtype=np.float64),
                             np.ascontiguousarray(indices, dtype=np.int64),
                             np.ascontiguousarray(weights, dtype=np.float64), n_bones)
    return Q, moments_layout(A)


def moments_layout(A: np.ndarray) -> np.ndarray:
    """(K, T, 3, 4) the moments ``A`` accumulated laid out (K, 4, T * 3) by :func:`add_moments`."""
    K, T = A.shape[0], A.shape[2] // 3
    return np.ascontiguousarray(A.reshape(K, 4, T, 3).transpose(0, 2, 3, 1))


@numba.njit(cache=True, nogil=True)
def _skinning_moments(rest, tracks, indices, weights, K):  # pragma: no cover - compiled
    n = indices.shape[0]
    Q = np.zeros((K, K, 4, 4))
    A = np.zeros((K, 4, tracks.shape[1]))
    p = np.ones(4)
    for i in range(n):
        p[0], p[1], p[2] = rest[i, 0], rest[i, 1], rest[i, 2]
        add_moments(Q, A, p, tracks[i], indices[i], weights[i])
    return Q, A


@numba.njit(cache=True, nogil=True, inline="always")
def add_moments(Q, A, p, track, bones, weights):  # pragma: no cover - compiled
    """Add one vertex (homogeneous rest point ``p`` (4,), ``track`` (T * 3,), influences ``bones``,
    ``weights`` (k,)) to the moments ``Q`` (K, K, 4, 4) and ``A`` of :func:`skinning_moments`, the
    latter laid out (K, 4, T * 3) (see :func:`moments_layout`); zero weights are skipped."""
    k = len(bones)
    for c in range(k):
        w = weights[c]
        if w == 0.0:
            continue
        A0, A1, A2, A3 = A[bones[c], 0], A[bones[c], 1], A[bones[c], 2], A[bones[c], 3]
        y0, y1, y2, y3 = w * p[0], w * p[1], w * p[2], w * p[3]
        for q in range(len(track)):  # the four rows in one pass: the track read once
            t = track[q]
            A0[q] += y0 * t
            A1[q] += y1 * t
            A2[q] += y2 * t
            A3[q] += y3 * t
        for d in range(k):
            wd = w * weights[d]
            if wd == 0.0:
                continue
            Qjd = Q[bones[c], bones[d]]
            for e in range(4):
                for f in range(4):
                    Qjd[e, f] += wd * p[e] * p[f]


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def dot(x, y):  # pragma: no cover - compiled
    """``x . y`` of two 1-D arrays (summed in SIMD lanes)."""
    total = 0.0
    for q in range(len(x)):
        total += x[q] * y[q]
    return total


def segment_moments(rest: np.ndarray, tracks: np.ndarray, segments: np.ndarray, weights: np.ndarray,
                    n_bones: int) -> tuple[np.ndarray, np.ndarray]:
    """Moments of every segment's own weighted rigid fit, ``sum_i c_i |M_j p_i - y_i|^2`` over the
    vertices i of segment j: ``Q_j = sum_i c_i p_i p_i^T`` (K, 4, 4), ``A_j(t) = sum_i c_i y_i(t) p_i^T``
    (K, T, 3, 4), for the ``anchor`` of :func:`refit_transforms`.

    Parameters
    ----------
    rest : (n, 3), tracks : (n, T * 3), segments : (n,) bone of every vertex, weights : (n,) c_i >= 0
    """
    n, K, T = len(rest), n_bones, tracks.shape[1] // 3
    rest_h = np.append(np.asarray(rest, dtype=np.float64), np.ones((n, 1)), axis=1)
    Q = np.zeros((K, 16))
    np.add.at(Q, segments, weights[:, None] * (rest_h[:, :, None] * rest_h[:, None, :]).reshape(n, 16))
    columns = 4 * segments[:, None] + np.arange(4)
    Z = sp.csr_matrix(((weights[:, None] * rest_h).ravel(), (np.repeat(np.arange(n), 4), columns.ravel())),
                      shape=(n, 4 * K))
    A = np.asarray(Z.T.tocsr() @ tracks).reshape(K, 4, T, 3).transpose(0, 2, 3, 1)
    return Q.reshape(K, 4, 4), A


def refit_transforms(rest: np.ndarray, frames: np.ndarray, transforms: np.ndarray, indices: np.ndarray,
                     weights: np.ndarray, order=None, min_vertices: int = 4, sweeps: int = 1,
                     tracks: np.ndarray | None = None, anchor: tuple | None = None,
                     moments: tuple | None = None) -> np.ndarray:
    """Bone transforms refitted to the animation under fixed skin weights (Gauss-Seidel over bones).

    With the other bones fixed, bone j's best rigid motion minimises
    ``sum_i |w_ij M_j p_i - q_i|^2`` with ``q_i = y_i - sum_{k != j} w_ik M_k p_i``: a weighted Procrustes
    of the rest points onto ``q_i / w_ij`` with weights ``w_ij^2`` (the transformation update of Le &
    Deng's SSDR, as Dem Bones does it). Its centroids and cross-covariance come from the moments of
    :func:`skinning_moments` (``sum_i w_ij^2 q_i/w_ij p_i^T = A_j - sum_{k != j} M_k Q_kj``), so a sweep
    over all bones costs O(T K^2), independent of the number of vertices.

    Parameters
    ----------
    rest : (n, 3), frames : (T, n, 3), transforms : (T, K, 4, 4)
    indices, weights : (n, k) influences
    order : bones in the order to update (default 0..K-1)
    min_vertices : a bone that influences fewer vertices (or only a line of them) keeps its motion
    sweeps : passes over the bones
    tracks : (n, T * 3), optional, :func:`track_rows` of ``frames`` when already computed
    anchor : (Q, A) of shapes (K, 4, 4), (K, T, 3, 4), optional: moments of an extra rigid-fit term per
        bone (see :func:`segment_moments`), added to each bone's Procrustes problem, so that a bone
        the weights barely use keeps the motion of its own segment instead of drifting
    moments : (Q, A), optional, :func:`skinning_moments` of ``weights`` when already computed (as
        :func:`kinskel.rig.refine_weights` can return them)

    Returns
    -------
    (T, K, 4, 4) the updated transforms (a new array)
    """
    transforms = np.array(transforms, dtype=np.float64)
    K = transforms.shape[1]
    if tracks is None and moments is None:
        tracks = track_rows(frames)
    if moments is None:
        moments = skinning_moments(rest, tracks, indices, np.asarray(weights, dtype=np.float64), K)
    Q, A = moments
    support = np.bincount(indices[weights > 1e-6], minlength=K)
    own_Q, own_A = np.zeros((K, 4, 4)), np.zeros_like(A)
    if anchor is not None:
        own_Q, own_A = anchor
        support = np.maximum(support, np.where(own_Q[:, 3, 3] > 0, min_vertices, 0))  # spread decides
    M = np.ascontiguousarray(transforms[:, :, :3, :])                      # (T, K, 3, 4)
    order = np.arange(K) if order is None else np.asarray(order, dtype=np.int64)
    _refit_sweeps(M, Q, A, np.ascontiguousarray(own_Q, dtype=np.float64),
                  np.ascontiguousarray(own_A, dtype=np.float64), support, order, min_vertices, sweeps)
    transforms[:, :, :3, :] = M
    return transforms


@numba.njit(cache=True, nogil=True)
def _refit_sweeps(M, Q, A, own_Q, own_A, support, order, min_vertices, sweeps):  # pragma: no cover - compiled
    """:func:`refit_transforms`' Gauss-Seidel passes, updating the bones' rows ``M`` (T, K, 3, 4) in place:
    for bone j, ``N(t) = A_j(t) + own_A_j(t) - sum_{k != j} M_k(t) Q_kj`` (3, 4) gives the centroids
    and cross-covariance of its weighted Procrustes problem, solved per frame by a 3 x 3 SVD. Which
    bones move, their rest centroids and their neighbours depend on ``Q`` only, and the frames are
    independent (frame t's updates read only frame t's rows), so the frames run in parallel."""
    K = M.shape[1]
    moving = np.zeros(len(order), np.bool_)
    mass = np.zeros(K)
    centroids = np.zeros((K, 3))
    near = np.zeros((K, K), np.int64)
    count = np.zeros(K, np.int64)
    for r in range(len(order)):
        j = order[r]
        Qj = Q[j, j] + own_Q[j]
        S = Qj[3, 3]
        if support[j] < min_vertices or S <= 0:
            continue
        cx = Qj[:3, 3] / S
        spread = np.linalg.eigvalsh(Qj[:3, :3] / S - np.outer(cx, cx))
        if spread[1] <= 1e-12 * max(spread[2], 1e-300):
            continue
        moving[r], mass[j], centroids[j] = True, S, cx
        for q in range(K):
            if q != j and np.any(Q[q, j] != 0):
                near[j, count[j]] = q
                count[j] += 1
    _refit_frames(M, Q, A, own_A, order, moving, mass, centroids, near, count, sweeps)


@numba.njit(cache=True, nogil=True, parallel=True)
def _refit_frames(M, Q, A, own_A, order, moving, mass, centroids, near, count, sweeps):  # pragma: no cover
    """The bone updates of :func:`_refit_sweeps`, frame by frame (in parallel)."""
    for t in numba.prange(M.shape[0]):
        N = np.empty((3, 4))
        H = np.empty((3, 3))
        for _ in range(sweeps):
            for r in range(len(order)):  # a loop over bones
                if not moving[r]:
                    continue
                j = order[r]
                S, cx = mass[j], centroids[j]
                for e in range(3):
                    for f in range(4):
                        v = A[j, t, e, f] + own_A[j, t, e, f]
                        for m in range(count[j]):
                            q = near[j, m]
                            for g in range(4):
                                v -= M[t, q, e, g] * Q[q, j, g, f]
                        N[e, f] = v
                for e in range(3):  # sum w (p - cx)(q - cy)^T, with cy = N[:, 3] / S
                    for f in range(3):
                        H[f, e] = N[e, f] - N[e, 3] * cx[f]
                R = _kabsch_rotation(H)
                for e in range(3):
                    for f in range(3):
                        M[t, j, e, f] = R[e, f]
                    M[t, j, e, 3] = N[e, 3] / S - (R[e, 0] * cx[0] + R[e, 1] * cx[1] + R[e, 2] * cx[2])


@numba.njit(cache=True, nogil=True)
def _kabsch_rotation(H):  # pragma: no cover - compiled
    """The rotation R (det +1) maximising ``tr(R H)`` for a cross-covariance ``H`` = sum (x - cx)(y - cy)^T,
    as Kabsch's SVD gives it, from the unit quaternion of the largest eigenvalue of Horn's symmetric
    4 x 4 matrix (B. Horn 1987), found by cyclic Jacobi rotations to machine precision (no LAPACK call
    and no allocation beyond three small arrays: about 3x faster than a 3 x 3 SVD)."""
    Sxx, Sxy, Sxz = H[0, 0], H[0, 1], H[0, 2]
    Syx, Syy, Syz = H[1, 0], H[1, 1], H[1, 2]
    Szx, Szy, Szz = H[2, 0], H[2, 1], H[2, 2]
    N = np.empty((4, 4))
    N[0, 0] = Sxx + Syy + Szz
    N[0, 1] = N[1, 0] = Syz - Szy
    N[0, 2] = N[2, 0] = Szx - Sxz
    N[0, 3] = N[3, 0] = Sxy - Syx
    N[1, 1] = Sxx - Syy - Szz
    N[1, 2] = N[2, 1] = Sxy + Syx
    N[1, 3] = N[3, 1] = Szx + Sxz
    N[2, 2] = -Sxx + Syy - Szz
    N[2, 3] = N[3, 2] = Syz + Szy
    N[3, 3] = -Sxx - Syy + Szz
    V = np.eye(4)
    scale = 0.0
    for a in range(4):
        for b in range(4):
            scale += N[a, b] * N[a, b]
    for _ in range(50):  # Jacobi sweeps; converges quadratically, in about five
        off = 0.0
        for a in range(3):
            for b in range(a + 1, 4):
                off += N[a, b] * N[a, b]
        if off <= 1e-30 * scale:
            break
        for a in range(3):
            for b in range(a + 1, 4):
                if N[a, b] == 0.0:
                    continue
                theta = (N[b, b] - N[a, a]) / (2.0 * N[a, b])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for r in range(4):  # columns a, b
                    x, y = N[r, a], N[r, b]
                    N[r, a], N[r, b] = c * x - s * y, s * x + c * y
                for r in range(4):  # rows a, b
                    x, y = N[a, r], N[b, r]
                    N[a, r], N[b, r] = c * x - s * y, s * x + c * y
                for r in range(4):
                    x, y = V[r, a], V[r, b]
                    V[r, a], V[r, b] = c * x - s * y, s * x + c * y
    best = 0
    for a in range(1, 4):
        if N[a, a] > N[best, best]:
            best = a
    w, x, y, z = V[0, best], V[1, best], V[2, best], V[3, best]
    R = np.empty((3, 3))
    R[0, 0] = w * w + x * x - y * y - z * z
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = w * w - x * x + y * y - z * z
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = w * w - x * x - y * y + z * z
    return R
