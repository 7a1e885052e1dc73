"""The chain's rotations and pivots in one Gauss-Newton step: every frame's joint turns and root shift
(:mod:`kinskel.rig.newton`) together with the rest pivots that all frames share, the pivots' normal
equations reduced by a Schur complement of the frames' blocks.

Alternating the rotations (a Gauss-Newton step per frame, pivots fixed) with the pivots (one linear
solve, rotations fixed, :func:`kinskel.rig.chain.refit_pivots`) zigzags: a pivot that moves is answered
by turns that undo part of its move, and four such alternations per weight update still leave the
motion short of its optimum (one alternation: Cat 0.260 -> 0.282% RMS, CesiumMan 0.070 -> 0.075). Here
both move at once. With the world rotations fixed, moving the rest pivot ``p_a`` of joint a by ``dp``
shifts its whole subtree by ``D_a(t) dp``, ``D_a = G_parent(a) - G_a`` (exactly: the translations are
linear in the pivots), so a pivot is a subtree's shift in every frame, whose Gauss-Newton blocks are the
root shift's restricted to the subtree: the same subtree sums of the skinning moments that the rotation
step forms (:func:`kinskel.rig.newton._normal_equations`), ``H(v_a, v_b) = s_ab I`` and ``H(w_a, v_b) =
-[u_ab - s_ab c_a]x``. The system is an arrow: a (3K+3)-block per frame ``B_t`` and the (3J)-block of
the pivots coupled to every frame by ``C_t``. Eliminating the frames leaves ``(sum_t H_pp(t) - C_t^T
B_t^-1 C_t + ridge) dp = ...``, one (3J, 3J) solve, then every frame's turns by back-substitution; the
frames run in parallel and nothing costs per vertex. The step is applied exactly (pivots moved, the
chain rebuilt, then the turns as :func:`kinskel.rig.newton._apply_step`), and kept only when it lowers
the sum of the frames' objectives (else the damping grows).
"""

from __future__ import annotations

import numba
import numpy as np

from .chain import PIVOT_RIDGE, _cholesky_solve, chain_transforms
from .newton import (_apply_step, _block_factor, _envelope_solve, _normal_equations, _objectives, _pivot_positions,
                     _structure, anchored_moments)

__all__ = ["joint_chain"]

RIDGE_FLOOR = 8e-4
"""The least pull of the pivots toward where they are, in units of ``n`` (the ridge is ``n max(ridge T,
RIDGE_FLOOR)``): a few poses determine a pivot poorly, and a pivot free to move with them traded its
bones' turns for a lower residual (the generated quadruped of 8 frames at ``ridge`` 1e-5 alone: its
bones' local rotations 2.51 deg off the truth on average, 25 deg at worst, against 1.97 and 19 with the
alternating fits; with the floor 1.96 and 19.5). Animations of 80 frames or more do not reach it."""

STEP_SCALES = (1.0, 0.5, 0.25)
"""The fractions of a step tried, in turn, before the damping grows (a shorter step costs one objective,
a larger damping new factors of every frame)."""

JOINT_GROUPS = 16
"""Frame groups run in parallel, each with its own workspace and partial sums (summed in group order:
the result does not depend on the thread count)."""


def joint_chain(transforms: np.ndarray, moments: tuple, anchor: tuple, parents: np.ndarray, order: np.ndarray,
                pivots: np.ndarray, frame_sums: tuple, ridge: float | None = None, tries: int = 6,
                schur: np.ndarray | None = None, anchored: bool = False, home: tuple | None = None) -> tuple:
    """One damped Gauss-Newton step of a chain motion on its rotations and rest pivots together (see the
    module docstring), under fixed skin weights.

    Parameters
    ----------
    transforms : (T, K, 4, 4) a chain motion (as :func:`kinskel.rig.chain.chain_transforms` makes)
    moments, anchor, parents, order, frame_sums : as for :func:`kinskel.rig.newton.newton_chain`
    pivots : (K, 3) rest pivots
    ridge : the pivots' pull toward where they are, as for :func:`kinskel.rig.chain.refit_pivots`
        (default :data:`~kinskel.rig.chain.PIVOT_RIDGE`), at least :data:`RIDGE_FLOOR`
    tries : most damping increases before the step is given up (the motion is then returned as it was)
    schur : (3J, 3J), optional, the pivots' reduced matrix of an earlier call (a previous weight update's,
        which changes little from one to the next) used instead of forming it (the step's dearest part,
        ``O(T K^3)``); formed anew when its step does not lower the objective
    home : (points (K, 3), strength), optional: a pull of every pivot toward its home point (the skeleton's
        joint), ``strength * n * T * |p - home|^2`` added to the objective the step descends (unlike
        ``ridge``, which only limits the step); None or strength 0: none
    anchored : also return every frame's objective with the anchors (what
        :func:`kinskel.rig.newton.newton_chain` descends): ``objective`` is then (residuals, anchored),
        (T,) each, for ``newton_chain``'s ``start``

    Returns
    -------
    transforms : (T, K, 4, 4) the moved chain motion (a new array); pivots : (K, 3);
    objective : (T,) every frame's ``sum_i |skinned - y|^2`` (see ``anchored``); schur : (3J, 3J) the
    reduced matrix used (None when no step was kept)
    """
    Qc, Ac, Q, A, yy = anchored_moments(moments, anchor, frame_sums)
    order = np.asarray(order, dtype=np.int64)
    parents = np.asarray(parents, dtype=np.int64)
    T, K = transforms.shape[:2]
    coupled = np.any(Qc != 0, axis=(2, 3)) | np.eye(K, dtype=bool)
    (nptr, near), (mptr, members), (rptr, reach), (perm, first) = _structure(parents.tobytes(), coupled.tobytes(), K)
    slot = np.cumsum(parents >= 0) - 1                                      # (K,) a joint's pivot block
    slot[parents < 0] = -1
    M = np.ascontiguousarray(transforms[:, :, :3, :], dtype=np.float64)
    P, J3 = 3 * K + 3, 3 * int(np.sum(parents >= 0))
    f0, r0 = _frame_objectives(M, Qc, Ac, Q, A, yy, nptr, near)
    H, g, C = np.zeros((T, P, P)), np.zeros((T, P)), np.zeros((T, P, J3))
    Hpp, gp = np.zeros((JOINT_GROUPS, J3, J3)), np.zeros((JOINT_GROUPS, J3))
    centres = np.zeros((T, K, 3))
    _joint_normal(M, Qc, Ac, order, parents, np.ascontiguousarray(pivots, dtype=np.float64), slot, nptr, near,
                  rptr, reach, H, g, C, Hpp, gp, centres)
    Hpp, gp = Hpp.sum(axis=0), gp.sum(axis=0)
    fresh = schur is None
    lam_p = float(frame_sums[0]) * max((PIVOT_RIDGE if ridge is None else ridge) * T, RIDGE_FLOOR)
    joints = parents >= 0
    lam_h, pull = _home_pull(home, pivots, joints, float(frame_sums[0]) * T)
    basis = home[2] if home is not None and len(home) > 2 else None
    lam = 1e-6
    L = np.empty((T, P, P))  # the factors write, and the solves read, their envelopes' lower parts only
    theta = np.empty((T, P))
    for _ in range(tries):
        S, r = np.zeros((JOINT_GROUPS, J3, J3)), np.zeros((JOINT_GROUPS, J3))
        _reduce_frames(H, g, C, lam, perm, first, L, S, r, fresh)
        if fresh:
            schur = Hpp + S.sum(axis=0)
        reduced = schur.copy()
        reduced[np.diag_indices(J3)] += lam * np.diag(Hpp) + lam_p + lam_h
        rhs = -0.5 * (gp + r.sum(axis=0)) + pull
        if basis is None:
            dp = _cholesky_solve(reduced, rhs)
        else:  # the pivots move only in the directions their motion determines (``home``'s basis)
            dp = basis @ _cholesky_solve(basis.T @ reduced @ basis, basis.T @ rhs)
        _frame_turns(L, g, C, dp, perm, first, theta)
        for alpha in STEP_SCALES:  # a short step first, before the dearer factors of a larger damping
            new_pivots = np.array(pivots, dtype=np.float64)
            new_pivots[joints] += alpha * dp.reshape(-1, 3)
            trial = chain_transforms(transforms, parents, order, new_pivots)
            Mt = np.ascontiguousarray(trial[:, :, :3, :])
            _turn_frames(Mt, alpha * theta, order, parents, new_pivots, mptr, members)
            f1, r1 = _frame_objectives(Mt, Qc, Ac, Q, A, yy, nptr, near)
            if f1.sum() + lam_p * alpha ** 2 * float(dp @ dp) + _home_cost(home, new_pivots, joints, lam_h) < \
                    f0.sum() + _home_cost(home, pivots, joints, lam_h):
                trial[:, :, :3, :] = Mt
                return trial, new_pivots, (r1, f1) if anchored else r1, schur
        if not fresh:  # the earlier reduced matrix misled: form it anew
            fresh = True
            continue
        lam *= 10.0
    return (np.array(transforms, dtype=np.float64), np.array(pivots, dtype=np.float64), (r0, f0) if anchored else r0,
            None)


def _home_pull(home, pivots: np.ndarray, joints: np.ndarray, scale: float) -> tuple[float, np.ndarray | float]:
    """The home pull's (:func:`joint_chain`) diagonal ``lam_h = strength * scale`` and its part of the
    step's right-hand side, ``-lam_h (p - home)`` over the joints' pivots (3J,); 0 and 0 without one."""
    if home is None or home[1] <= 0:
        return 0.0, 0.0
    lam_h = float(home[1]) * scale
    return lam_h, -lam_h * (np.asarray(pivots, dtype=np.float64)[joints] - home[0][joints]).ravel()


def _home_cost(home, pivots: np.ndarray, joints: np.ndarray, lam_h: float) -> float:
    """The home pull's term of the objective, ``lam_h sum_joints |p - home|^2`` (0 without one)."""
    if lam_h <= 0:
        return 0.0
    return lam_h * float(np.sum((np.asarray(pivots)[joints] - home[0][joints]) ** 2))


@numba.njit(cache=True, nogil=True, parallel=True)
def _frame_objectives(M, Qc, Ac, Q, A, yy, nptr, near):  # pragma: no cover - compiled
    """(T,) each, every frame's anchored objective (from 0) and skinning residual, of ``M`` (T, K, 3, 4)."""
    T = M.shape[0]
    f, r = np.zeros(T), np.zeros(T)
    for t in numba.prange(T):
        f[t], r[t] = _objectives(M[t], Qc, Ac[:, t], Q, A[:, t], yy[t], nptr, near)
    return f, r


@numba.njit(cache=True, nogil=True, parallel=True)
def _turn_frames(M, theta, order, parents, pivots, mptr, members):  # pragma: no cover - compiled
    """Every frame's turns ``theta`` (T, 3K+3) applied to ``M`` (T, K, 3, 4) in place, about the pivots
    ``pivots`` (K, 3) as the frame carries them."""
    T, K = M.shape[:2]
    for t in numba.prange(T):
        centres = np.empty((K, 3))
        _pivot_positions(M[t], parents, pivots, centres)
        _apply_step(M[t], theta[t], order, parents, centres, mptr, members)


@numba.njit(cache=True, nogil=True, parallel=True)
def _joint_normal(M, Qc, Ac, order, parents, pivots, slot, nptr, near, rptr, reach, H, g, C, Hpp, gp,
                  centres):  # pragma: no cover - compiled
    """Every frame's rotation blocks ``H[t]``, ``g[t]`` (:func:`kinskel.rig.newton._normal_equations`), its
    coupling to the pivots ``C[t]`` (3K+3, 3J), and the pivots' own blocks summed per frame group into
    ``Hpp`` (groups, 3J, 3J), ``gp`` (groups, 3J) (:func:`_pivot_blocks`); ``H``, ``C``, ``Hpp``, ``gp``
    zero on entry."""
    T, K = M.shape[:2]
    groups = Hpp.shape[0]
    for b in numba.prange(groups):
        Z, Y, D = np.empty((K, K, 16)), np.empty((K, 12)), np.empty((K, 3, 3))
        for t in range(b * T // groups, (b + 1) * T // groups):
            _pivot_positions(M[t], parents, pivots, centres[t])
            _normal_equations(M[t], Qc, Ac[:, t], centres[t], nptr, near, rptr, reach, parents, order, H[t], g[t],
                              Z, Y)
            for k in range(K):
                p = parents[k] if parents[k] >= 0 else k
                for e in range(3):
                    for f in range(3):
                        D[k, e, f] = M[t, p, e, f] - M[t, k, e, f]
            _pivot_blocks(Z, Y, D, centres[t], slot, order[0], rptr, reach, C[t], Hpp[b], gp[b])


@numba.njit(cache=True, nogil=True)
def _pivot_blocks(Z, Y, D, c, slot, root, rptr, reach, C, Hpp, gp):  # pragma: no cover - compiled
    """One frame's pivot terms from the subtree sums ``Z`` (K, K, 16), ``Y`` (K, 12) of
    :func:`kinskel.rig.newton._normal_equations` and ``D`` (K, 3, 3): the coupling ``C`` (3K+3, 3J) of
    every turn and the root shift to every pivot, and the pivots' ``Hpp`` and ``gp``, added to."""
    K = Z.shape[0]
    s0 = 3 * K
    W = np.empty((3, 3))
    for a in range(K):
        for m in range(rptr[a], rptr[a + 1]):
            b = reach[m]
            if slot[b] < 0:
                continue
            z = Z[a, b]
            x0, x1, x2 = z[9] - z[15] * c[a, 0], z[10] - z[15] * c[a, 1], z[11] - z[15] * c[a, 2]
            W[0, 0], W[0, 1], W[0, 2] = 0.0, -x2, x1  # (x cross e_j)_i, as the root shift's cross block
            W[1, 0], W[1, 1], W[1, 2] = x2, 0.0, -x0
            W[2, 0], W[2, 1], W[2, 2] = -x1, x0, 0.0
            jb = 3 * slot[b]
            for i in range(3):
                for j in range(3):
                    C[3 * a + i, jb + j] = W[i, 0] * D[b, 0, j] + W[i, 1] * D[b, 1, j] + W[i, 2] * D[b, 2, j]
            if a == root:  # the root shift against the subtree's shift: the subtree's weight
                for i in range(3):
                    for j in range(3):
                        C[s0 + i, jb + j] = z[15] * D[b, i, j]
            if slot[a] < 0:
                continue
            ja = 3 * slot[a]
            for i in range(3):
                for j in range(3):
                    v = 0.0
                    for e in range(3):
                        v += D[a, e, i] * D[b, e, j]
                    Hpp[ja + i, jb + j] += z[15] * v
        if slot[a] >= 0:
            ja = 3 * slot[a]
            for i in range(3):
                gp[ja + i] += D[a, 0, i] * Y[a, 9] + D[a, 1, i] * Y[a, 10] + D[a, 2, i] * Y[a, 11]


@numba.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def _reduce_frames(H, g, C, lam, perm, first, L, S, r, full):  # pragma: no cover - compiled
    """Every frame's envelope factor ``L[t]`` of ``B_t = H[t] + lam diag + floor``
    (:func:`kinskel.rig.newton._block_factor`) and the Schur terms ``S -= (L^-1 C)^T (L^-1 C)``, ``r -=
    (L^-1 C)^T L^-1 g`` summed per frame group (``S`` (groups, 3J, 3J), ``r`` (groups, 3J), zero on
    entry): ``C^T B^-1 C`` by one forward substitution of all 3J columns at once, row by row; without
    ``full``, only the factors and ``r``."""
    T, P = g.shape
    J3 = C.shape[2]
    groups = S.shape[0]
    for b in numba.prange(groups):
        Y, y, w1, w2, Yt = np.empty((P, J3)), np.empty(P), np.empty(P), np.empty(P), np.empty((J3, P))
        for t in range(b * T // groups, (b + 1) * T // groups):
            scale = 0.0
            for p in range(P):
                scale = max(scale, H[t, p, p])
            Lt = L[t]
            _block_factor(H[t], lam, 1e-12 * scale, perm, first, Lt)
            Sb, rb = S[b], r[b]
            if not full:  # r = -C^T B^-1 g alone
                _envelope_solve(Lt, g[t], perm, first, w1, w2)
                for i in range(J3):
                    v = 0.0
                    for p in range(P):
                        v += C[t, p, i] * w2[p]
                    rb[i] -= v
                continue
            for i in range(P):  # Y = L^-1 C[perm], y = L^-1 g[perm]
                Yi, Li = Y[i], Lt[i]
                v = g[t, perm[i]]
                for q in range(3 * first[i // 3], i):
                    v -= Li[q] * y[q]
                y[i] = v / Li[i]
                Yi[:] = C[t, perm[i]]
                for q in range(3 * first[i // 3], i):
                    w = Li[q]
                    if w != 0.0:
                        Yq = Y[q]
                        for j in range(J3):
                            Yi[j] -= w * Yq[j]
                inv = 1.0 / Li[i]
                for j in range(J3):
                    Yi[j] *= inv
            for i in range(J3):  # Y^T Y by rows of Y^T: dot products in SIMD lanes
                for p in range(P):
                    Yt[i, p] = Y[p, i]
            for i in range(J3):
                Yi = Yt[i]
                v = 0.0
                for p in range(P):
                    v += Yi[p] * y[p]
                rb[i] -= v
                for j in range(i, J3):
                    Yj = Yt[j]
                    v = 0.0
                    for p in range(P):
                        v += Yi[p] * Yj[p]
                    Sb[i, j] -= v
    for b in range(groups):  # the lower half mirrored
        for i in range(J3):
            for j in range(i):
                S[b, i, j] = S[b, j, i]


@numba.njit(cache=True, nogil=True, parallel=True)
def _frame_turns(L, g, C, dp, perm, first, theta):  # pragma: no cover - compiled
    """Every frame's turns ``theta[t] = B_t^-1 (-g[t] / 2 - C[t] dp)`` from the factors ``L`` of
    :func:`_reduce_frames`."""
    T, P = g.shape
    for t in numba.prange(T):
        rhs, work = np.empty(P), np.empty(P)
        for p in range(P):
            v = -0.5 * g[t, p]
            for j in range(len(dp)):
                v -= C[t, p, j] * dp[j]
            rhs[p] = v
        _envelope_solve(L[t], rhs, perm, first, work, theta[t])

