"""Free functions on arrays, each written once: areas, normals, the rigid (Kabsch) fit, skinning.

Every stage, the rig, the file writers and the test animations call these instead of their own copies.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["face_areas", "vertex_normals", "rigid_motions", "linear_blend_skinning"]


def _face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) float64 ``(v1 - v0) x (v2 - v0)`` of every face: twice its area along its normal."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) float64 area of every triangle ``faces`` (m, 3) of ``vertices`` (n, 3).

    Examples
    --------
    >>> face_areas([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    array([0.5])
    """
    return 0.5 * np.linalg.norm(_face_cross(vertices, faces), axis=1)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) float64 unit area-weighted normals of ``vertices`` (n, 3) on ``faces`` (m, 3); a unit +Z
    where a vertex has no area around it.

    Examples
    --------
    >>> vertex_normals([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], [[0, 1, 2]])[[0, 3]]
    array([[0., 0., 1.],
           [0., 0., 1.]])
    """
    face_n = _face_cross(vertices, faces)
    faces = np.asarray(faces, dtype=np.int64)
    normals = np.zeros((len(vertices), 3))
    for corner in range(3):  # three scatters, not a loop over faces
        np.add.at(normals, faces[:, corner], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 1e-30, normals / np.maximum(length, 1e-300), [0.0, 0.0, 1.0])


def rigid_motions(rest: np.ndarray, moving: np.ndarray, weights: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transforms from ``rest`` (n, 3) to every frame of ``moving`` (T, n, 3).

    Kabsch's method batched over frames: ``moving[t] ~ rest @ R[t].T + trans[t]``, with optional
    ``weights`` (n,) >= 0 on the points.

    Returns
    -------
    R : (T, 3, 3) rotations (det +1)
    trans : (T, 3)

    Examples
    --------
    >>> rest = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> R, trans = rigid_motions(rest, rest[None] + [1.0, 2.0, 3.0])
    >>> np.allclose(R, np.eye(3)), np.allclose(trans, [[1, 2, 3]])
    (True, True)
    """
    rest = np.asarray(rest, dtype=np.float64)
    moving = np.asarray(moving)  # float32 or float64: einsum accumulates in float64, without a copy
    w = np.ones(len(rest)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / max(w.sum(), 1e-300)
    p0 = w @ rest                                     # (3,)
    q0 = np.einsum("n,tnk->tk", w, moving)            # (T, 3)
    P = rest - p0
    # cross-covariance sum_n w_n P_n (Q_tn - q0_t)^T; the q0 term vanishes since sum_n w_n P_n = 0, so no
    # centred (T, n, 3) copy of the frames is needed
    H = np.einsum("n,ni,tnj->tij", w, P, moving)      # (T, 3, 3)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("tij,tjk->tik", U, Vt)))
    d = np.where(d == 0, 1.0, d)
    D = np.ones((len(H), 3))
    D[:, 2] = d
    R = np.einsum("tji,tj,tkj->tik", Vt, D, U)        # V diag(1,1,d) U^T
    trans = q0 - np.einsum("tij,j->ti", R, p0)
    return R, trans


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
