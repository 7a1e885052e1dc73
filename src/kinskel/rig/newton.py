"""The chain's rotations fitted all at once, frame by frame: a damped Gauss-Newton (Levenberg-Marquardt)
step over every joint's rotation and the root's motion together, on the skinning moments.

:func:`kinskel.rig.chain.refit_chain` turns one subtree at a time. On a long chain that is a
Gauss-Seidel descent whose steps fight each other (a parent's turn moves the whole limb, the child turns
it back), so it needs many passes to settle and stops far from the optimum after a fixed few (on
CesiumMan 12 rounds of 4 x 4 passes leave the RMS 1.5 times the free bones'). Here every frame solves
for all its joint rotations at once. Bone k's skinning matrix moves to first order as
``dM_k = sum_{a in anc(k)} [w_a]x (M_k - c_a e4^T) + d e4^T`` (``w_a`` the turn of joint a about its
world pivot ``c_a``, ``anc(k)`` k and its ancestors, ``d`` the root's shift), and the skinning objective
``sum_kl tr(M_k Q_kl M_l^T) - 2 sum_k tr(M_k A_k^T) + const`` is quadratic in the ``M_k``, so its
gradient and Gauss-Newton matrix in the ``3 K + 3`` parameters come from the moments alone: for every
pair of bones (k, l) that share vertices and every pair of their ancestors (a, b), with
``X = (M_k - c_a e4^T) Q_kl (M_l - c_b e4^T)^T``, the block ``H_ab += tr(X) I - X^T``. A step costs
O(pairs * depth^2 + K^3) per frame, nothing per vertex. The step is applied exactly (each joint's
subtree turned about its pivot, leaves first, then the root), so the result is a chain again, and it
is kept only when it lowers the objective (else the damping grows), so the fit never gets worse.
"""

from __future__ import annotations

import numba
import numpy as np

from .chain import _objective, _turn, ragged_rows, subtree_matrix

__all__ = ["newton_chain"]


def newton_chain(transforms: np.ndarray, moments: tuple, anchor: tuple, parents: np.ndarray, order: np.ndarray,
                 pivots: np.ndarray, frame_sums: tuple, steps: int = 10,
                 tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Chain bone motion refitted to the animation under fixed skin weights by damped Gauss-Newton steps
    (see the module docstring); the same contract as :func:`kinskel.rig.chain.refit_chain`.

    Parameters
    ----------
    transforms : (T, K, 4, 4) a chain motion
    moments : (Q, A) of shapes (K, K, 4, 4), (K, T, 3, 4), the skinning moments of the weights
    anchor : (Q, A) of shapes (K, 4, 4), (K, T, 3, 4), every bone's pull toward its own segment, or zeros
    parents, order : (K,) the hierarchy; pivots : (K, 3) rest pivots
    frame_sums : (n, ysum, yy) as for :func:`~kinskel.rig.chain.refit_chain`
    steps : most accepted steps per frame
    tolerance : a frame stops when a step gains less than this fraction of its objective

    Returns
    -------
    transforms : (T, K, 4, 4) the refitted chain motion (a new array)
    objective : (T,) every frame's ``sum_i |skinned - y|^2``
    """
    Q, A = moments
    own_Q, own_A = anchor
    _, _, yy = frame_sums
    K = len(parents)
    # the anchors are extra diagonal moments: one objective for the step, the plain one reported
    Qc = np.array(Q, dtype=np.float64)
    Qc[np.arange(K), np.arange(K)] += own_Q
    Ac = np.ascontiguousarray(np.asarray(A, dtype=np.float64) + own_A)
    below = subtree_matrix(parents)
    nptr, near = ragged_rows(np.any(Qc != 0, axis=(2, 3)) | np.eye(K, dtype=bool))
    aptr, ancestors = ragged_rows(below.T)
    mptr, members = ragged_rows(below)
    M = np.ascontiguousarray(transforms[:, :, :3, :], dtype=np.float64)
    objective = np.zeros(len(M))
    _newton_frames(M, Qc, Ac, np.ascontiguousarray(Q, dtype=np.float64), np.ascontiguousarray(A, dtype=np.float64),
                   np.ascontiguousarray(yy, dtype=np.float64), np.asarray(order, dtype=np.int64),
                   np.asarray(parents, dtype=np.int64), np.ascontiguousarray(pivots, dtype=np.float64),
                   nptr, near, aptr, ancestors, mptr, members, int(steps), float(tolerance), objective)
    out = np.array(transforms, dtype=np.float64)
    out[:, :, :3, :] = M
    return out, objective


@numba.njit(cache=True, nogil=True, parallel=True)
def _newton_frames(M, Qc, Ac, Q, A, yy, order, parents, pivots, nptr, near, aptr, anc, mptr, members, steps,
                   tolerance, objective):  # pragma: no cover - compiled
    """:func:`newton_chain` frame by frame in parallel (frame t reads and writes only ``M[t]``)."""
    K = M.shape[1]
    P = 3 * K + 3
    for t in numba.prange(M.shape[0]):
        Mt = M[t]
        f = _objective(Mt, Qc, Ac[:, t], 0.0, nptr, near)
        lam = 1e-6
        accepted = 0
        H = np.empty((P, P))
        g = np.empty(P)
        centres = np.empty((K, 3))
        for _ in range(4 * steps):  # tries, rejected ones included
            if accepted >= steps:
                break
            _pivot_positions(Mt, parents, pivots, centres)
            _normal_equations(Mt, Qc, Ac[:, t], centres, nptr, near, aptr, anc, H, g)
            scale = 0.0
            for p in range(P):
                scale = max(scale, H[p, p])
            trial = Mt.copy()
            theta = _damped_solve(H, g, lam, 1e-12 * scale)
            _apply_step(trial, theta, order, parents, centres, mptr, members)
            f_new = _objective(trial, Qc, Ac[:, t], 0.0, nptr, near)
            if f_new < f:
                gain = f - f_new
                Mt[:, :, :] = trial
                f = f_new
                accepted += 1
                lam = max(lam / 3.0, 1e-9)
                if gain <= tolerance * (abs(f) + yy[t]):
                    break
            else:
                lam *= 10.0
                if lam > 1e6:
                    break
        objective[t] = _objective(Mt, Q, A[:, t], yy[t], nptr, near)


@numba.njit(cache=True, nogil=True)
def _pivot_positions(M, parents, pivots, out):  # pragma: no cover - compiled
    """``out`` (K, 3): every joint's world pivot, carried by its parent (the root's by itself)."""
    for a in range(M.shape[0]):
        b = parents[a] if parents[a] >= 0 else a
        for e in range(3):
            out[a, e] = M[b, e, 0] * pivots[a, 0] + M[b, e, 1] * pivots[a, 1] + M[b, e, 2] * pivots[a, 2] + M[b, e, 3]


@numba.njit(cache=True, nogil=True)
def _normal_equations(M, Q, A, c, nptr, near, aptr, anc, H, g):  # pragma: no cover - compiled
    """The gradient ``g`` (3K+3,) and Gauss-Newton matrix ``H`` of the frame's objective in the turns of
    every joint about its pivot ``c`` (K, 3) and the root's shift (module docstring)."""
    K = M.shape[0]
    s0 = 3 * K
    H[:, :] = 0.0
    g[:] = 0.0
    G = np.empty((K, 3, 4))
    for k in range(K):  # G_k = 2 (sum_l M_l Q_lk - A_k), the objective's gradient in M_k
        for e in range(3):
            for h in range(4):
                v = -A[k, e, h]
                for m in range(nptr[k], nptr[k + 1]):
                    l = near[m]
                    for q in range(4):
                        v += M[l, e, q] * Q[l, k, q, h]
                G[k, e, h] = 2.0 * v
    X = np.empty((3, 3))
    for k in range(K):
        for m in range(aptr[k], aptr[k + 1]):  # g_a += axial((M_k - c_a e4^T) G_k^T)
            a = anc[m]
            for e in range(3):
                for f in range(3):
                    v = -c[a, e] * G[k, f, 3]
                    for q in range(4):
                        v += M[k, e, q] * G[k, f, q]
                    X[e, f] = v
            g[3 * a] += X[1, 2] - X[2, 1]
            g[3 * a + 1] += X[2, 0] - X[0, 2]
            g[3 * a + 2] += X[0, 1] - X[1, 0]
        for e in range(3):
            g[s0 + e] += G[k, e, 3]
    P0 = np.empty((3, 3))
    u, w = np.empty(3), np.empty(3)
    for k in range(K):
        for m in range(nptr[k], nptr[k + 1]):
            l = near[m]
            q = Q[k, l]
            s = q[3, 3]
            for e in range(3):
                u[e], w[e] = 0.0, 0.0
                for h in range(4):
                    u[e] += M[k, e, h] * q[h, 3]
                    w[e] += M[l, e, h] * q[3, h]
                for f in range(3):
                    v = 0.0
                    for h in range(4):
                        row = 0.0
                        for r in range(4):
                            row += q[h, r] * M[l, f, r]
                        v += M[k, e, h] * row
                    P0[e, f] = v
            for e in range(3):
                H[s0 + e, s0 + e] += s
            for ia in range(aptr[k], aptr[k + 1]):
                a = anc[ia]
                # the shift's cross block: (e_i x (u - s c_a))_j
                z0, z1, z2 = u[0] - s * c[a, 0], u[1] - s * c[a, 1], u[2] - s * c[a, 2]
                H[3 * a, s0 + 1] += -z2
                H[3 * a, s0 + 2] += z1
                H[3 * a + 1, s0] += z2
                H[3 * a + 1, s0 + 2] += -z0
                H[3 * a + 2, s0] += -z1
                H[3 * a + 2, s0 + 1] += z0
                for ib in range(aptr[l], aptr[l + 1]):
                    b = anc[ib]
                    for e in range(3):
                        for f in range(3):
                            X[e, f] = P0[e, f] - u[e] * c[b, f] - c[a, e] * w[f] + s * c[a, e] * c[b, f]
                    trace = X[0, 0] + X[1, 1] + X[2, 2]
                    for i in range(3):
                        for j in range(3):
                            H[3 * a + i, 3 * b + j] += (trace if i == j else 0.0) - X[j, i]
    for p in range(s0):  # the shift's blocks mirrored
        for e in range(3):
            H[s0 + e, p] = H[p, s0 + e]


@numba.njit(cache=True, nogil=True)
def _damped_solve(H, g, lam, floor):  # pragma: no cover - compiled
    """``theta = -(H + lam diag(H) + floor I)^-1 g / 2``, the minimiser of the damped model
    ``g . theta + theta^T H theta``."""
    P = len(g)
    Hd = H.copy()
    for p in range(P):
        Hd[p, p] += lam * H[p, p] + floor + 1e-300
    theta = np.linalg.solve(Hd, g)
    for p in range(P):
        theta[p] *= -0.5
    return theta


@numba.njit(cache=True, nogil=True)
def _rotation(x, y, z):  # pragma: no cover - compiled
    """The rotation of axis-angle vector (x, y, z) (Rodrigues)."""
    angle = np.sqrt(x * x + y * y + z * z)
    R = np.eye(3)
    if angle < 1e-300:
        return R
    kx, ky, kz = x / angle, y / angle, z / angle
    s, c = np.sin(angle), np.cos(angle)
    C = 1.0 - c
    R[0, 0], R[0, 1], R[0, 2] = c + kx * kx * C, kx * ky * C - kz * s, kx * kz * C + ky * s
    R[1, 0], R[1, 1], R[1, 2] = ky * kx * C + kz * s, c + ky * ky * C, ky * kz * C - kx * s
    R[2, 0], R[2, 1], R[2, 2] = kz * kx * C - ky * s, kz * ky * C + kx * s, c + kz * kz * C
    return R


@numba.njit(cache=True, nogil=True)
def _apply_step(M, theta, order, parents, c, mptr, members):  # pragma: no cover - compiled
    """Turn every joint's subtree about its pivot ``c`` (K, 3), leaves first (a joint's pivot stays put
    until its ancestors turn), then move the whole tree by the root's turn and shift."""
    K = M.shape[0]
    zero = np.zeros(3)
    for r in range(K - 1, -1, -1):
        a = order[r]
        if parents[a] < 0:
            continue
        R = _rotation(theta[3 * a], theta[3 * a + 1], theta[3 * a + 2])
        _turn(M, members[mptr[a]:mptr[a + 1]], R, c[a], zero)
    for a in range(K):
        if parents[a] < 0:
            R = _rotation(theta[3 * a], theta[3 * a + 1], theta[3 * a + 2])
            _turn(M, np.arange(K), R, c[a], theta[3 * K:3 * K + 3].copy())
