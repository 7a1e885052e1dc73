"""Bone motion: the best rigid transform of every segment from frame 0 (weighted Procrustes), vectorised
over frames with a batched SVD."""

from __future__ import annotations

import numpy as np

__all__ = ["rigid_fit", "local_rotations", "rotation_angles"]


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
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.matmul(U, Vt)))
    d = np.where(d == 0, 1.0, d)
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.matmul(np.swapaxes(Vt, 1, 2), np.matmul(D, np.swapaxes(U, 1, 2)))
    M = np.zeros((T, 4, 4))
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


def refit_transforms(rest: np.ndarray, frames: np.ndarray, transforms: np.ndarray, indices: np.ndarray,
                     weights: np.ndarray, order=None, min_vertices: int = 4) -> np.ndarray:
    """Bone transforms refitted to the animation under fixed skin weights (one pass, bone by bone).

    With the other bones fixed, bone j's best rigid motion minimises
    ``sum_i |w_ij M_j p_i - q_i|^2`` with ``q_i = y_i - sum_{k != j} w_ik M_k p_i``: a weighted Procrustes
    of the rest points onto ``q_i / w_ij`` with weights ``w_ij^2`` (the transformation update of Le &
    Deng's SSDR, as Dem Bones does it), over the vertices that bone j influences.

    Parameters
    ----------
    rest : (n, 3), frames : (T, n, 3), transforms : (T, K, 4, 4)
    indices, weights : (n, k) influences
    order : bones in the order to update (default 0..K-1)

    Returns
    -------
    (T, K, 4, 4) the updated transforms (a new array)
    """
    from .core import skin

    rest = np.asarray(rest, dtype=np.float64)
    transforms = np.array(transforms, dtype=np.float64)
    n, K = len(rest), transforms.shape[1]
    dense = np.zeros((n, K))
    np.add.at(dense, (np.arange(n)[:, None], indices), weights)
    predicted = np.ascontiguousarray(skin(rest, indices, weights, transforms).transpose(1, 0, 2))  # (n, T, 3)
    tracks = np.ascontiguousarray(np.asarray(frames, dtype=np.float64).transpose(1, 0, 2))
    T = tracks.shape[1]
    rest_h = np.append(rest, np.ones((n, 1)), axis=1)
    for j in (range(K) if order is None else order):  # a loop over bones
        support = np.flatnonzero(dense[:, j] > 1e-6)
        if len(support) < min_vertices:
            continue
        spread = np.linalg.svd(rest[support] - rest[support].mean(0), compute_uv=False)
        if spread[1] <= 1e-6 * max(spread[0], 1e-300):
            continue
        w = dense[support, j]
        points = rest_h[support]                                       # (m, 4)
        old = (points @ transforms[:, j, :3, :].transpose(2, 0, 1).reshape(4, T * 3)).reshape(-1, T, 3)
        target = (tracks[support] - predicted[support]) / w[:, None, None] + old
        new_transform = _rigid_fit_rows(rest[support], target, w ** 2)
        new = (points @ new_transform[:, :3, :].transpose(2, 0, 1).reshape(4, T * 3)).reshape(-1, T, 3)
        predicted[support] += w[:, None, None] * (new - old)
        transforms[:, j] = new_transform
    return transforms
