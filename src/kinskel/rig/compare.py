"""A recovered rig against a known one: the true bones matched to recovered segments, and the angle
between their motions."""

from __future__ import annotations

import numpy as np

from .core import Rig
from .motion import rotation_angles

__all__ = ["match_bones", "rotation_errors"]


def match_bones(rig: Rig, true_indices: np.ndarray, true_weights: np.ndarray, n_true: int) -> np.ndarray:
    """(J_true,) the recovered bone matched to every true bone: the one whose segment holds most of the
    vertices that the true bone dominates (-1 for a true bone that dominates no vertex)."""
    n = len(true_indices)
    dominant = true_indices[np.arange(n), np.argmax(true_weights, axis=1)]
    overlap = np.zeros((n_true, rig.n_joints))
    np.add.at(overlap, (dominant, rig.segments), 1.0)
    return np.where(overlap.max(axis=1) > 0, np.argmax(overlap, axis=1), -1)


def rotation_errors(rig: Rig, true_transforms: np.ndarray, true_parents: np.ndarray, true_indices: np.ndarray,
                    true_weights: np.ndarray) -> dict:
    """Angle errors (degrees) of the recovered motion against a known rig.

    The true transforms (T, J, 4, 4) are taken relative to frame 0 (the rig's rest). ``global``: per true
    bone and frame, the angle between its rotation and its matched recovered bone's; ``local``: the same
    for the rotation relative to the parent, over the true bones whose bone and parent bone are matched to
    two different recovered bones (the articulations the rig has).

    Returns
    -------
    dict with ``global_mean``, ``global_max``, ``local_mean``, ``local_max``, ``matched`` (J_true,)
    """
    true_R = true_transforms[..., :3, :3]
    true_R = true_R @ np.swapaxes(true_R[:1], -1, -2)              # from frame 0
    J = true_R.shape[1]
    matched = match_bones(rig, true_indices, true_weights, J)
    ok = matched >= 0
    rec_R = rig.transforms[..., :3, :3]
    err_global = rotation_angles(np.swapaxes(rec_R[:, matched[ok]], -1, -2) @ true_R[:, ok])
    parent = np.asarray(true_parents)
    has = ok & (parent >= 0)
    has[has] &= matched[parent[has]] >= 0
    has[has] &= matched[parent[has]] != matched[has]
    j, p = np.flatnonzero(has), parent[has]
    true_local = np.swapaxes(true_R[:, p], -1, -2) @ true_R[:, j]
    rec_local = np.swapaxes(rec_R[:, matched[p]], -1, -2) @ rec_R[:, matched[j]]
    err_local = rotation_angles(np.swapaxes(rec_local, -1, -2) @ true_local)
    return {"global_mean": float(err_global.mean()), "global_max": float(err_global.max()),
            "local_mean": float(err_local.mean()) if err_local.size else float("nan"),
            "local_max": float(err_local.max()) if err_local.size else float("nan"),
            "local_joints": int(len(j)), "matched": matched}
