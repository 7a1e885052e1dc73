"""The robust rigid fits of :class:`kinskel.joints.RigidFits`: fitted on all points, then again on the
fraction that fit best (:func:`trimmed_fits`), on an animation held point-major by the same arithmetic
as the general path of :func:`kinskel.joints._robust_motions_many` (the same matrix products, the same
batches of rotations, so the same rotations to the last bit) with the per-set bookkeeping cut.

The fits of one extraction are many small ones (on the Horse some 150 sets of a median 45 points, in
40-odd calls of one to forty sets), so their cost is the number of numpy calls per set more than the
arithmetic: one gather of every set's points, each set's cross-covariance by one matrix product, and
views instead of the general path's blocks of frames, splits and copies.
"""

from __future__ import annotations

import numpy as np

from ._fits import batches, kabsch_rotations

__all__ = ["robust_fits", "trimmed_fits"]


def trimmed_fits(sets: list, fit_many, residuals, keep: float = 0.7, with_noise: bool = False) -> list:
    """The robust fits of the point sets ``sets`` (each with ``rest`` (k, 3), ``weights`` (k,) or None and
    ``subset(mask)``): ``fit_many(sets)`` gives their ``(R, t)``; a set of 8 points or more is fitted
    again on the ``keep`` fraction of smallest ``residuals(set, R, t)`` (k,) (weighted, when at least 4),
    all the second fits in one call. With ``with_noise``, each fit also carries its rotation's standard
    error (:func:`kinskel.joints.rotation_noise`). ``sets`` is changed (the trimmed sets replace theirs)."""
    from .joints import rotation_noise, weighted_quantile

    fits = fit_many(sets)
    trimmed = []
    for k, (R, trans) in enumerate(fits):  # a loop over the point sets
        if len(sets[k].rest) >= 8 and keep < 1.0:
            residual = residuals(sets[k], R, trans)
            inliers = residual <= weighted_quantile(residual, keep, sets[k].weights)
            if inliers.sum() >= 4:
                sets[k] = sets[k].subset(inliers)
                trimmed.append(k)
    if trimmed:
        for k, fit in zip(trimmed, fit_many([sets[k] for k in trimmed])):
            fits[k] = fit
    if not with_noise:
        return fits
    return [(R, trans, rotation_noise(s.rest, residuals(s, R, trans), s.weights))
            for s, (R, trans) in zip(sets, fits)]


class _Set:
    """One point set in float64: ``rest`` (k, 3), its places ``Q`` (k, T, 3) in every frame, ``weights``
    (k,) or None."""

    __slots__ = ("rest", "Q", "weights")

    def __init__(self, rest, Q, weights):
        self.rest, self.Q, self.weights = rest, Q, weights

    def subset(self, keep: np.ndarray) -> "_Set":
        return _Set(self.rest[keep], self.Q[keep], None if self.weights is None else self.weights[keep])


def robust_fits(rest: np.ndarray, by_point: np.ndarray, indexes: list, keep: float = 0.7,
                with_noise: bool = False, weights: np.ndarray | None = None) -> list:
    """:func:`kinskel.joints._robust_motions_many` of the point sets ``indexes`` (a list of (k,) int),
    the frames given point-major: ``by_point`` (n, T, 3) (any float precision), ``rest`` (n, 3) float64
    frame 0, ``weights`` (n,) optional.

    Returns
    -------
    list of ``(R (T, 3, 3), t (T, 3))``, with ``with_noise`` also the rotation's standard error (radians)
    """
    if not indexes:
        return []
    everything = np.concatenate(indexes) if len(indexes) > 1 else np.asarray(indexes[0])
    # one gather of every set's points, cast once: each set is a contiguous run of it
    gathered = np.take(by_point, everything, axis=0).astype(np.float64)
    starts = np.concatenate([[0], np.cumsum([len(index) for index in indexes])])
    sets = [_Set(rest[index], gathered[a:b], None if weights is None else weights[index])
            for index, a, b in zip(indexes, starts[:-1], starts[1:])]
    return trimmed_fits(sets, _fit_sets, _residuals, keep, with_noise)


def _fit_sets(sets: list) -> list:
    """``[(R (T, 3, 3), t (T, 3)), ...]`` of the ``_Set`` s ``sets``, their rotations in the batches of
    :func:`kinskel._fits.batches`, as :func:`kinskel.joints._fit_many` forms them."""
    return [fit for group in batches([s.Q.shape[1] for s in sets])
            for fit in _fit_batch([sets[k] for k in group])]


def _fit_batch(sets: list) -> list:
    """:func:`_fit_sets` of one batch: every set's sums (:func:`kinskel.geometry.kabsch_sums`' products),
    then all the rotations in one call."""
    sums = [_sums(s.rest, s.Q, s.weights) for s in sets]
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


def _residuals(points: _Set, R: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(k,) mean squared distance over the frames of every point of ``points`` carried by the motions
    ``R`` (T, 3, 3), ``trans`` (T, 3) from its place: the arithmetic of
    :func:`kinskel.joints._point_residuals` on one block of every frame."""
    Q = points.Q
    error = (points.rest @ R.transpose(2, 0, 1).reshape(3, -1)).reshape(Q.shape)
    error += trans
    error -= Q
    error *= error
    return error.reshape(len(error), -1).sum(axis=1) / max(Q.shape[1], 1)
