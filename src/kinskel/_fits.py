"""Batched kernels of the rigid (Kabsch) fits: the best rotations of many 3 x 3 cross-covariances at once.

The joint fits and the articulation tests fit some hundred point sets over every frame, so several
thousand 3 x 3 Kabsch problems per extraction. LAPACK's SVD takes about 5 us per 3 x 3 matrix (numpy
loops over the stack one matrix at a time); the polar iteration below runs on all the matrices at once
in a few vectorised passes, about 1 us per matrix on stacks of a thousand (and a quarter faster than
the SVD on one fit's 49 frames), and gives the same rotation to ~1e-14.
"""

from __future__ import annotations

import numpy as np

__all__ = ["kabsch_rotations", "batches"]


def _cofactor_index():
    """(36,) index array: rows k, 9 + k, 18 + k, 27 + k of ``x[index]`` are the four entries whose
    products give entry k of the cofactor matrix of a row-major 3 x 3 ``x``:
    ``x[a] * x[b] - x[c] * x[d]``."""
    a, b, c, d = [], [], [], []
    for i in range(3):
        for j in range(3):
            r, s = ((i + 1) % 3, (i + 2) % 3), ((j + 1) % 3, (j + 2) % 3)
            a.append(3 * r[0] + s[0])
            b.append(3 * r[1] + s[1])
            c.append(3 * r[0] + s[1])
            d.append(3 * r[1] + s[0])
    return np.array(a + b + c + d)


_COFACTOR = _cofactor_index()
BATCH = 2048
"""Matrices per pass of the iteration (a few (9, BATCH) float64 temporaries, ~0.15 MB each): enough to
run the fits of a short animation's sides together, bounded on a long one."""
_TRANSPOSE = np.array([0, 3, 6, 1, 4, 7, 2, 5, 8])
_POLAR_STEPS = 16
_POLAR_TOLERANCE = 1e-9
"""Largest entry change of a Newton step (entries of order 1) after which one more step, the
iteration converging quadratically, leaves the polar factor to the last bits."""


def batches(sizes, limit: int = BATCH) -> list[list[int]]:
    """The items of ``sizes`` (their matrix counts, in order) grouped into consecutive batches of at most
    ``limit`` matrices (an item larger than that alone): lists of item indices. The polar iteration
    steps a whole batch until its slowest matrix converges, so a fit's rotations depend on its batch:
    every caller groups its point sets the same way."""
    groups, size = [], 0
    for k, count in enumerate(sizes):  # a loop over the point sets
        if not groups or size + count > limit:
            groups.append([])
            size = 0
        groups[-1].append(k)
        size += count
    return groups


def kabsch_rotations(H: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations R (det +1) maximising ``trace(R H)`` for the cross-covariances ``H`` (N, 3, 3)
    (``H[a, b] = sum_i P_ia Q_ib``, so that ``Q_i ~ R P_i``): Kabsch's ``V diag(1, 1, d) U^T`` of
    ``H = U S V^T``, d the sign of ``det(U) det(V)``.

    Where det H > 0 that is the polar factor of ``H^T``, found by Newton's iteration
    ``X <- (X / g + g X^-T) / 2`` (g = det(X)^(1/3), Higham's determinant scaling), vectorised over the
    matrices with X^-T from cofactors; the matrices with det H <= 0 (a reflection is then closer, and
    Kabsch's correction applies) or that do not converge go to the SVD.
    """
    H = np.asarray(H, dtype=np.float64)
    R = np.empty((len(H), 3, 3))
    for begin in range(0, len(H), BATCH):  # blocks of matrices: the iteration's temporaries stay small
        block = H[begin:begin + BATCH]
        X, ok = _polar(np.ascontiguousarray(block.reshape(len(block), 9).T)[_TRANSPOSE])
        R[begin:begin + len(block)] = X.T.reshape(len(block), 3, 3)
        if not ok.all():
            R[begin + np.flatnonzero(~ok)] = _svd_rotations(block[~ok])
    return R


def _polar(X: np.ndarray):
    """The polar factors of the 3 x 3 matrices whose row-major entries are the rows of ``X`` (9, N):
    ``(factors (9, N), ok (N,))``, ok False where det <= 0 or the iteration did not converge."""
    cof, det = _cofactors(X)
    ok = det > 0  # also False for NaN
    if not ok.all():
        X, cof, det = X.copy(), cof.copy(), det.copy()
        X[:, ~ok], cof[:, ~ok], det[~ok] = np.eye(3).reshape(9, 1), np.eye(3).reshape(9, 1), 1.0
    for step in range(_POLAR_STEPS):  # a loop over Newton steps, each on every matrix
        g = np.cbrt(det)
        new = X / g
        new += cof * (g / det)
        new *= 0.5
        # the test only from the 4th step (fewer do not converge from the H of a fit; a converged
        # matrix stays where it is)
        change = np.abs(new - X).max(axis=0) if step >= 3 else None
        X = new
        cof, det = _cofactors(X)
        if change is not None and change.max() < _POLAR_TOLERANCE:
            break
    ok &= change is not None and change < _POLAR_TOLERANCE
    # one unscaled step more: quadratic convergence from 1e-9 takes the factor to rounding
    X = 0.5 * (X + cof / det)
    return X, ok


def _cofactors(X: np.ndarray):
    """The cofactor matrices (9, N) and determinants (N,) of the matrices of ``X`` (9, N) (row-major
    entries in rows), from one gather of the entries they multiply."""
    a, b, c, d = X[_COFACTOR].reshape(4, 9, -1)
    cof = a * b
    cof -= c * d
    # the first row's three products summed in order ((x0 c0 + x1 c1) + x2 c2), by one reduction
    # over the rows: the iteration's calls are many and small, so their count is its cost
    det = (X[:3] * cof[:3]).sum(axis=0)
    return cof, det


def _svd_rotations(H: np.ndarray) -> np.ndarray:
    """(N, 3, 3) Kabsch rotations of ``H`` (N, 3, 3) by LAPACK's SVD, with the reflection correction."""
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(_det3(U) * _det3(Vt))
    V = np.swapaxes(Vt, 1, 2)
    V[:, :, 2] *= np.where(d == 0, 1.0, d)[:, None]
    return np.matmul(V, np.swapaxes(U, 1, 2))           # V diag(1,1,d) U^T


def _det3(M: np.ndarray) -> np.ndarray:
    """(T,) determinants of (T, 3, 3) matrices, by cofactors along the first row."""
    (a, b, c), (d, e, f), (g, h, i) = (M[:, k].T for k in range(3))
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
