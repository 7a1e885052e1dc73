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
    rest = np.asarray(rest, dtype=np.float64)
    frames = np.asarray(frames, dtype=np.float64)
    w = np.ones(len(rest)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / max(w.sum(), 1e-300)
    cx = w @ rest                                   # (3,)
    cy = np.einsum("m,tma->ta", w, frames)          # (T, 3)
    H = np.einsum("m,ma,tmb->tab", w, rest - cx, frames - cy[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.matmul(U, Vt)))
    d = np.where(d == 0, 1.0, d)
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.matmul(np.swapaxes(Vt, 1, 2), np.matmul(D, np.swapaxes(U, 1, 2)))
    M = np.zeros((len(frames), 4, 4))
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
