"""Bone motion: the best rigid transform of every segment from frame 0 (weighted Procrustes), vectorised
over frames with a batched SVD."""

from __future__ import annotations

import numpy as np

__all__ = ["rigid_fit", "local_rotations", "rotation_angles", "refit_transforms", "skinning_moments",
           "segment_moments", "track_rows"]


def rigid_fit(rest: np.ndarray, frames: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Best rigid transforms (weighted Kabsch) taking ``rest`` to every frame.

    Parameters
    ----------
    rest : (m, 3) float, points at frame 0
    frames : (T, m, 3) float, the same points in every frame
    weights : (m,) float >= 0, optional

    Returns
    -------
    (T, 4, 4) float64 transforms M with M @ [rest, 1] ~ frames (least squares, rotation det +1)
    """
    frames = np.asarray(frames, dtype=np.float64)
    return _rigid_fit_rows(rest, frames.transpose(1, 0, 2), weights)


def _rigid_fit_rows(rest, tracks, weights=None) -> np.ndarray:
    """:func:`rigid_fit` of point tracks laid out (m, T, 3), one row per point (BLAS-friendly)."""
    rest = np.asarray(rest, dtype=np.float64)
    m, T = tracks.shape[:2]
    w = np.ones(m) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / max(w.sum(), 1e-300)
    flat = np.reshape(tracks, (m, T * 3))
    cx = w @ rest                                   # (3,)
    cy = (w @ flat).reshape(T, 3)                   # (T, 3)
    # sum_m w (x - cx)(y - cy)^T = sum_m w (x - cx) y^T, since sum_m w (x - cx) = 0: (T, 3, 3)
    H = (((rest - cx) * w[:, None]).T @ flat).reshape(3, T, 3).transpose(1, 0, 2)
    return _kabsch(H, cx, cy)


def _kabsch(H: np.ndarray, cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """(T, 4, 4) rigid transforms from cross-covariances ``H`` (T, 3, 3) = sum w (x - cx)(y - cy)^T and
    the centroids ``cx`` (3,) of the rest points and ``cy`` (T, 3) of their targets (rotation det +1)."""
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.matmul(U, Vt)))
    d = np.where(d == 0, 1.0, d)
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.matmul(np.swapaxes(Vt, 1, 2), np.matmul(D, np.swapaxes(U, 1, 2)))
    M = np.zeros((len(H), 4, 4))
    M[:, :3, :3] = R
    M[:, :3, 3] = cy - R @ cx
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
    the least-squares fits)."""
    frames = np.asarray(frames, dtype=np.float64)
    return np.ascontiguousarray(frames.transpose(1, 0, 2)).reshape(frames.shape[1], -1)


def skinning_moments(rest: np.ndarray, tracks: np.ndarray, indices: np.ndarray, weights: np.ndarray,
                     n_bones: int) -> tuple[np.ndarray, np.ndarray]:
    """The sums over vertices that the linear-blend-skinning objective needs, for fixed weights.

    With homogeneous rest points ``p_i`` and frames ``y_i(t)``,
    ``sum_i |sum_j w_ij M_j(t) p_i - y_i(t)|^2`` depends on the data only through
    ``Q_jk = sum_i w_ij w_ik p_i p_i^T`` and ``A_j(t) = sum_i w_ij y_i(t) p_i^T``.

    Parameters
    ----------
    rest : (n, 3), tracks : (n, T * 3) (see :func:`track_rows`), indices, weights : (n, k)
    n_bones : int

    Returns
    -------
    Q : (K, K, 4, 4), A : (K, T, 3, 4)
    """
    import scipy.sparse as sp

    n, k = indices.shape
    K, T = n_bones, tracks.shape[1] // 3
    rest_h = np.append(np.asarray(rest, dtype=np.float64), np.ones((n, 1)), axis=1)
    columns = (4 * indices[:, :, None] + np.arange(4)).reshape(n, 4 * k)
    values = (weights[:, :, None] * rest_h[:, None, :]).reshape(n, 4 * k)
    Z = sp.csr_matrix((values.ravel(), (np.repeat(np.arange(n), 4 * k), columns.ravel())), shape=(n, 4 * K))
    Zt = Z.T.tocsr()
    Q = (Zt @ Z).toarray().reshape(K, 4, K, 4).transpose(0, 2, 1, 3)
    A = np.asarray(Zt @ tracks).reshape(K, 4, T, 3).transpose(0, 2, 3, 1)
    return Q, A


def segment_moments(rest: np.ndarray, tracks: np.ndarray, segments: np.ndarray, weights: np.ndarray,
                    n_bones: int) -> tuple[np.ndarray, np.ndarray]:
    """Moments of every segment's own weighted rigid fit, ``sum_i c_i |M_j p_i - y_i|^2`` over the
    vertices i of segment j: ``Q_j = sum_i c_i p_i p_i^T`` (K, 4, 4), ``A_j(t) = sum_i c_i y_i(t) p_i^T``
    (K, T, 3, 4), for the ``anchor`` of :func:`refit_transforms`.

    Parameters
    ----------
    rest : (n, 3), tracks : (n, T * 3), segments : (n,) bone of every vertex, weights : (n,) c_i >= 0
    """
    import scipy.sparse as sp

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
                     tracks: np.ndarray | None = None, anchor: tuple | None = None) -> np.ndarray:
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

    Returns
    -------
    (T, K, 4, 4) the updated transforms (a new array)
    """
    transforms = np.array(transforms, dtype=np.float64)
    K = transforms.shape[1]
    if tracks is None:
        tracks = track_rows(frames)
    Q, A = skinning_moments(rest, tracks, indices, np.asarray(weights, dtype=np.float64), K)
    support = np.bincount(indices[weights > 1e-6], minlength=K)
    own_Q, own_A = np.zeros((K, 4, 4)), np.zeros_like(A)
    if anchor is not None:
        own_Q, own_A = anchor
        support = np.maximum(support, np.where(own_Q[:, 3, 3] > 0, min_vertices, 0))  # spread decides
    M = np.ascontiguousarray(transforms[:, :, :3, :])                      # (T, K, 3, 4)
    for _ in range(sweeps):
        for j in (range(K) if order is None else order):  # a loop over bones
            Qj = Q[j, j] + own_Q[j]
            S = Qj[3, 3]
            if support[j] < min_vertices or S <= 0:
                continue
            cx = Qj[:3, 3] / S
            spread = np.linalg.eigvalsh(Qj[:3, :3] / S - np.outer(cx, cx))
            if spread[1] <= 1e-12 * max(spread[2], 1e-300):
                continue
            near = np.flatnonzero(np.any(Q[:, j] != 0, axis=(1, 2)))
            near = near[near != j]
            N = A[j] + own_A[j] - np.einsum("tkab,kbc->tac", M[:, near], Q[near, j])  # (T, 3, 4)
            cy = N[..., 3] / S
            H = N[..., :3] - S * cy[:, :, None] * cx[None, None, :]           # sum w (q - cy)(p - cx)^T
            new = _kabsch(np.swapaxes(H, 1, 2), cx, cy)
            M[:, j] = new[:, :3, :]
    transforms[:, :, :3, :] = M
    return transforms
