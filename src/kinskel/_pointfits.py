"""The robust rigid fits of :class:`kinskel.joints.RigidFits` on an animation held point-major: the same
arithmetic as :func:`kinskel.joints._robust_motions_many` (the same matrix products, the same batches of
rotations, so the same rotations to the last bit), with the per-set bookkeeping cut to a few calls.

The fits of one extraction are many small ones (on the Horse some 150 sets of a median 45 points, in
40-odd calls of one to forty sets), so their cost is the number of numpy calls per set, not the
arithmetic: one gather of every set's points, each set's cross-covariance by one matrix product, and
views instead of the generic path's blocks of frames, splits and copies.
"""

from __future__ import annotations

import numpy as np

from ._fits import BATCH, kabsch_rotations

__all__ = ["robust_fits"]


def robust_fits(rest: np.ndarray, by_point: np.ndarray, indexes: list, keep: float = 0.7,
                with_noise: bool = False, weights: np.ndarray | None = None) -> list:
    """:func:`kinskel.joints._robust_motions_many` of the point sets ``indexes`` (a list of (k,) int),
    the frames given point-major: ``by_point`` (n, T, 3) (any float precision), ``rest`` (n, 3) float64
    frame 0, ``weights`` (n,) optional.

    Returns
    -------
    list of ``(R (T, 3, 3), t (T, 3))``, with ``with_noise`` also the rotation's standard error (radians)
    """
    from .joints import rotation_noise, weighted_quantile

    if not indexes:
        return []
    sizes = np.array([len(index) for index in indexes])
    everything = np.concatenate(indexes) if len(indexes) > 1 else np.asarray(indexes[0])
    # one gather of every set's points, cast once: each set is a contiguous run of it
    gathered = np.take(by_point, everything, axis=0).astype(np.float64)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    sets = [(rest[index], gathered[a:b], None if weights is None else weights[index])
            for index, a, b in zip(indexes, starts[:-1], starts[1:])]
    fits = _fit_sets(sets)
    trimmed = []
    for k, ((P, Q, w), (R, trans)) in enumerate(zip(sets, fits)):  # a loop over the point sets
        if len(P) >= 8 and keep < 1.0:
            residual = _residuals(P, Q, R, trans)
            inliers = residual <= weighted_quantile(residual, keep, w)
            if inliers.sum() >= 4:
                sets[k] = (P[inliers], Q[inliers], None if w is None else w[inliers])
                trimmed.append(k)
    if trimmed:
        for k, fit in zip(trimmed, _fit_sets([sets[k] for k in trimmed])):
            fits[k] = fit
    if not with_noise:
        return fits
    return [(R, trans, rotation_noise(P, _residuals(P, Q, R, trans), w))
            for (P, Q, w), (R, trans) in zip(sets, fits)]


def _fit_sets(sets: list) -> list:
    """``[(R (T, 3, 3), t (T, 3)), ...]`` of the point sets ``sets`` (``(P (k, 3), Q (k, T, 3), w)``), their
    rotations in batches of up to :data:`kinskel._fits.BATCH` matrices, set by set as
    :func:`kinskel.joints._fit_many` forms them (the polar iteration's steps depend on its batch)."""
    fits, batch, size = [], [], 0
    for points in sets:  # a loop over the point sets
        frames = points[1].shape[1]
        if batch and size + frames > BATCH:
            fits.extend(_fit_batch(batch))
            batch, size = [], 0
        batch.append(points)
        size += frames
    return fits + (_fit_batch(batch) if batch else [])


def _fit_batch(sets: list) -> list:
    """:func:`_fit_sets` of one batch: every set's sums (:func:`kinskel.geometry.kabsch_sums`' products),
    then all the rotations in one call."""
    sums = [_sums(P, Q, w) for P, Q, w in sets]
    R = kabsch_rotations(np.concatenate([H for H, _, _ in sums]) if len(sums) > 1 else sums[0][0])
    fits, begin = [], 0
    for H, q0, p0 in sums:  # a loop over the point sets
        rotations = R[begin:begin + len(H)]
        fits.append((rotations, q0 - np.matmul(rotations, p0)))
        begin += len(H)
    return fits


def _sums(P: np.ndarray, Q: np.ndarray, weights: np.ndarray | None):
    """``(H (T, 3, 3), q0 (T, 3), p0 (3,))`` of :func:`kinskel.geometry.kabsch_sums` for ``P`` (k, 3)
    and the point-major ``Q`` (k, T, 3) float64, by the same matrix product (``tensordot`` forms it so)."""
    k, T = Q.shape[:2]
    w = np.full(k, 1.0 / max(k, 1)) if weights is None else np.asarray(weights, dtype=np.float64)
    if weights is not None:
        w = w / max(w.sum(), 1e-300)
    p0 = w @ P
    weighted = np.concatenate([w[:, None] * (P - p0), w[:, None]], axis=1)     # (k, 4)
    sums = np.dot(weighted.T, Q.reshape(k, -1)).reshape(4, T, 3).transpose(1, 0, 2)
    return sums[:, :3], sums[:, 3], p0


def _residuals(P: np.ndarray, Q: np.ndarray, R: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(k,) mean squared distance over the frames of every point ``P`` (k, 3) carried by the motions
    ``R`` (T, 3, 3), ``trans`` (T, 3) from its place ``Q`` (k, T, 3): the arithmetic of
    :func:`kinskel.joints._point_residuals`."""
    error = (P @ R.transpose(2, 0, 1).reshape(3, -1)).reshape(Q.shape)
    error += trans
    error -= Q
    error *= error
    return error.reshape(len(error), -1).sum(axis=1) / max(Q.shape[1], 1)
