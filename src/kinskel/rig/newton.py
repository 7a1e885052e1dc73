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
``X = (M_k - c_a e4^T) Q_kl (M_l - c_b e4^T)^T``, the block ``H_ab += tr(X) I - X^T``. ``X`` is affine
in the pivots, so the sums over the subtrees of a and b are taken once for all joints, leaves first, and
the damped system is factored in the order that keeps every subtree together (its Cholesky factor stays
in the envelope of a tree's coupling). A step costs O(pairs + K^2 + envelope) per frame, nothing per
vertex. The step is applied exactly (each joint's
subtree turned about its pivot, leaves first, then the root), so the result is a chain again, and it
is kept only when it lowers the objective (else the damping grows), so the fit never gets worse.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from .chain import _objectives, _turn, ragged_rows, subtree_matrix

__all__ = ["newton_chain"]

STEP_TOLERANCE = 1e-3
"""A frame's steps stop when one gains less than this fraction of the frame's skinning residual: most
frames of a warm start are there after one or two steps (the weights change after every round, so
settling further gains nothing); a frame far from its optimum takes all its steps. Chosen on the Horse,
the Cat, samba, crane and CesiumMan: their chain RMS within 0.5% of the fixed three steps' with a third
fewer steps."""


def newton_chain(transforms: np.ndarray, moments: tuple, anchor: tuple, parents: np.ndarray, order: np.ndarray,
                 pivots: np.ndarray, frame_sums: tuple, steps: int = 10,
                 tolerance: float = STEP_TOLERANCE, start: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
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
    tolerance : a frame stops when a step gains less than this fraction of its skinning residual
    start : (residuals, anchored), (T,) each, optional: every frame's skinning residual and objective with
        the anchors at ``transforms`` when known (:func:`kinskel.rig.joint.joint_chain` has them, from the
        same sums in the same order: the same bits), not computed again (a third of the objectives)

    Returns
    -------
    transforms : (T, K, 4, 4) the refitted chain motion (a new array)
    objective : (T,) every frame's ``sum_i |skinned - y|^2``
    """
    Qc, Ac, Q, A, yy = anchored_moments(moments, anchor, frame_sums)
    K = len(parents)
    order = np.asarray(order, dtype=np.int64)
    parents = np.asarray(parents, dtype=np.int64)
    coupled = np.any(Qc != 0, axis=(2, 3)) | np.eye(K, dtype=bool)
    (nptr, near), (mptr, members), (rptr, reach), (perm, first) = _structure(parents.tobytes(), coupled.tobytes(), K)
    M = np.ascontiguousarray(transforms[:, :, :3, :], dtype=np.float64)
    objective = np.zeros(len(M))
    known = np.zeros((0, 2)) if start is None else np.ascontiguousarray(np.stack(start[::-1], axis=1), dtype=np.float64)
    _newton_frames(M, Qc, Ac, Q, A, yy, order, parents,
                   np.ascontiguousarray(pivots, dtype=np.float64), nptr, near, rptr, reach, mptr, members, perm, first,
                   int(steps), float(tolerance), objective, known)
    out = np.array(transforms, dtype=np.float64)
    out[:, :, :3, :] = M
    return out, objective


def anchored_moments(moments: tuple, anchor: tuple, frame_sums: tuple) -> tuple:
    """The moments of the skinning objective with every bone's anchor added (the anchors are extra
    diagonal moments: one objective for the steps, the plain one reported): ``Qc`` (K, K, 4, 4), ``Ac``
    (K, T, 3, 4), and the plain ``Q``, ``A`` and ``yy`` (T,) of ``frame_sums``, contiguous float64."""
    Q, A = moments
    own_Q, own_A = anchor
    K = len(Q)
    Qc = np.array(Q, dtype=np.float64)
    Qc[np.arange(K), np.arange(K)] += own_Q
    Ac = np.ascontiguousarray(np.asarray(A, dtype=np.float64) + own_A)
    return (Qc, Ac, np.ascontiguousarray(Q, dtype=np.float64), np.ascontiguousarray(A, dtype=np.float64),
            np.ascontiguousarray(frame_sums[2], dtype=np.float64))


@functools.lru_cache(maxsize=4)
def _structure(parents: bytes, coupled: bytes, K: int) -> tuple:
    """The ragged rows of the bones that share vertices, of every bone's subtree and of the joints that
    couple (:func:`reach_matrix`), and :func:`solve_order`, of a tree and coupling given as the bytes of
    ``parents`` (K,) int64 and ``coupled`` (K, K) bool. Kept for the next calls: the chain fit's rotations
    and pivots alternate on the same moments (the same coupling) four times per round, and this costs a
    tenth of a Gauss-Newton pass on the Horse. The arrays are shared: read them only."""
    parents_ = np.frombuffer(parents, dtype=np.int64)
    coupled_ = np.frombuffer(coupled, dtype=bool).reshape(K, K)
    members, visit = _tree(parents)
    reach = _reached(parents_, coupled_, visit)
    return (ragged_rows(coupled_), members, ragged_rows(reach), solve_order(parents_, coupled_, reach, visit))


@functools.lru_cache(maxsize=4)
def _tree(parents: bytes) -> tuple:
    """What :func:`_structure` needs of the tree alone (``parents`` (K,) int64 as bytes), kept while the
    coupling changes from round to round (a miss of :func:`_structure` is a new coupling, the tree the
    same): the ragged rows of every bone's subtree, and :func:`postorder`. Shared arrays: read only."""
    parents_ = np.frombuffer(parents, dtype=np.int64)
    return ragged_rows(subtree_matrix(parents_)), postorder(parents_)


def _reached(parents: np.ndarray, near: np.ndarray, visit: np.ndarray) -> np.ndarray:
    """:func:`reach_matrix` of ``parents`` (K,), ``near`` (K, K) bool, by or-ing every bone's row into its
    parent's, then every column into its parent's, in the :func:`postorder` ``visit`` (a bone after the
    bones below it): the same pattern as the products, without their K^3 integer work (1.3 ms of every
    new coupling on the Horse)."""
    reach = np.array(near, dtype=bool)
    for k in visit:  # a loop over bones, every one after the bones below it
        if parents[k] >= 0:
            reach[parents[k]] |= reach[k]
    for k in visit:
        if parents[k] >= 0:
            reach[:, parents[k]] |= reach[:, k]
    return reach


FRAME_GROUPS = 16
"""The frames are fitted in this many groups in parallel, each group with one workspace (allocating and
zeroing the (3K+3)^2 matrices for every frame cost a tenth of a pass on the Horse); the frames are
independent, so the result does not depend on it."""


@numba.njit(cache=True, nogil=True, parallel=True)
def _newton_frames(M, Qc, Ac, Q, A, yy, order, parents, pivots, nptr, near, rptr, reach, mptr, members, perm, first,
                   steps, tolerance, objective, known):  # pragma: no cover - compiled
    """:func:`newton_chain` frame by frame (:func:`_newton_frame`), groups of frames in parallel (frame t
    reads and writes only ``M[t]``); ``objective[t]`` gets frame t's skinning residual; ``known`` (T, 2):
    every frame's objective and residual at the start, or (0, 2) to compute them."""
    T, K = M.shape[:2]
    P = 3 * K + 3
    groups = min(T, FRAME_GROUPS)
    for b in numba.prange(groups):
        # H's blocks of uncoupled joints are never written: they stay 0 from frame to frame
        work = (np.zeros((P, P)), np.empty(P), np.zeros((P, P)), np.empty((K, K, 16)), np.empty((K, 12)),
                np.empty((K, 3)))
        for t in range(b * T // groups, (b + 1) * T // groups):
            objective[t] = _newton_frame(M[t], Qc, Ac[:, t], Q, A[:, t], yy[t], order, parents, pivots, nptr, near,
                                         rptr, reach, mptr, members, perm, first, steps, tolerance, work,
                                         known[t] if len(known) else known[:0, 0])


@numba.njit(cache=True, nogil=True)
def _newton_frame(Mt, Qc, Ac, Q, A, yy, order, parents, pivots, nptr, near, rptr, reach, mptr, members, perm, first,
                  steps, tolerance, work, known):  # pragma: no cover - compiled
    """One frame's damped Gauss-Newton steps on its rows ``Mt`` (K, 3, 4), in place; returns its skinning
    residual. ``work``: H, g, L, Z, Y, centres (see :func:`_newton_frames`); ``known``: the frame's
    (objective, residual) at the start, or empty to compute them."""
    H, g, L, Z, Y, centres = work
    P = len(g)
    if len(known):
        f, residual = known[0], known[1]
    else:
        f, residual = _objectives(Mt, Qc, Ac, Q, A, yy, nptr, near)
    lam = 1e-6
    accepted = 0
    moved = True
    scale = 0.0
    for _ in range(4 * steps):  # tries, rejected ones included
        if accepted >= steps:
            break
        if moved:  # a rejected step leaves the frame, and its normal equations, as they were
            _pivot_positions(Mt, parents, pivots, centres)
            _normal_equations(Mt, Qc, Ac, centres, nptr, near, rptr, reach, parents, order, H, g, Z, Y)
            scale = 0.0
            for p in range(P):
                scale = max(scale, H[p, p])
        moved = False
        trial = Mt.copy()
        theta = _damped_solve(H, g, lam, 1e-12 * scale, perm, first, L)
        _apply_step(trial, theta, order, parents, centres, mptr, members)
        f_new, residual_new = _objectives(trial, Qc, Ac, Q, A, yy, nptr, near)
        if f_new < f:
            gain = f - f_new
            Mt[:, :, :] = trial
            f = f_new
            accepted += 1
            moved = True
            lam = max(lam / 3.0, 1e-9)
            # converged when a step gains little of what is left to explain, the frame's residual
            residual = residual_new
            if gain <= tolerance * residual:
                break
        else:
            # a frame at its optimum (up to round-off) rejects every step, damped ever more, until lam
            # passes 1e6: a dozen factors for nothing (two of CesiumMan's 49 frames took a third of its
            # factors); a damped step would gain less than the model promised this one, so where that is
            # already below the tolerance the frame stops as an accepted step that gained it would
            if _model_gain(H, g, theta) <= tolerance * residual:
                break
            lam *= 10.0
            if lam > 1e6:
                break
    return residual  # the frame's as it is (a rejected step leaves the one of the last accepted step)


@numba.njit(cache=True, nogil=True)
def _model_gain(H, g, theta):  # pragma: no cover - compiled
    """``-(g . theta + theta^T H theta)``: what the Gauss-Newton model promises the step ``theta`` gains."""
    gain = 0.0
    for p in range(len(g)):
        row = 0.0
        for q in range(len(g)):
            row += H[p, q] * theta[q]
        gain -= theta[p] * (g[p] + row)
    return gain


@numba.njit(cache=True, nogil=True)
def _pivot_positions(M, parents, pivots, out):  # pragma: no cover - compiled
    """``out`` (K, 3): every joint's world pivot, carried by its parent (the root's by itself)."""
    for a in range(M.shape[0]):
        b = parents[a] if parents[a] >= 0 else a
        for e in range(3):
            out[a, e] = M[b, e, 0] * pivots[a, 0] + M[b, e, 1] * pivots[a, 1] + M[b, e, 2] * pivots[a, 2] + M[b, e, 3]


@numba.njit(cache=True, nogil=True)
def _bone_gradients(M, Q, A, nptr, near, Y):  # pragma: no cover - compiled
    """``Y`` (K, 12): every bone's ``[M_k G_k^T (row-major 9), G_k e4 (3)]``, ``G_k = 2 (sum_l M_l Q_lk - A_k)``
    the objective's gradient in ``M_k``."""
    G = np.empty((3, 4))
    for k in range(M.shape[0]):
        # the twelve sums run side by side in registers (each still over the bones, then q, in order): one
        # alone waits on its own additions
        g00, g01, g02, g03 = -A[k, 0, 0], -A[k, 0, 1], -A[k, 0, 2], -A[k, 0, 3]
        g10, g11, g12, g13 = -A[k, 1, 0], -A[k, 1, 1], -A[k, 1, 2], -A[k, 1, 3]
        g20, g21, g22, g23 = -A[k, 2, 0], -A[k, 2, 1], -A[k, 2, 2], -A[k, 2, 3]
        for m in range(nptr[k], nptr[k + 1]):
            l = near[m]
            for q in range(4):
                x0, x1, x2 = M[l, 0, q], M[l, 1, q], M[l, 2, q]
                q0, q1, q2, q3 = Q[l, k, q, 0], Q[l, k, q, 1], Q[l, k, q, 2], Q[l, k, q, 3]
                g00, g01, g02, g03 = g00 + x0 * q0, g01 + x0 * q1, g02 + x0 * q2, g03 + x0 * q3
                g10, g11, g12, g13 = g10 + x1 * q0, g11 + x1 * q1, g12 + x1 * q2, g13 + x1 * q3
                g20, g21, g22, g23 = g20 + x2 * q0, g21 + x2 * q1, g22 + x2 * q2, g23 + x2 * q3
        G[0, 0], G[0, 1], G[0, 2], G[0, 3] = 2.0 * g00, 2.0 * g01, 2.0 * g02, 2.0 * g03
        G[1, 0], G[1, 1], G[1, 2], G[1, 3] = 2.0 * g10, 2.0 * g11, 2.0 * g12, 2.0 * g13
        G[2, 0], G[2, 1], G[2, 2], G[2, 3] = 2.0 * g20, 2.0 * g21, 2.0 * g22, 2.0 * g23
        for e in range(3):
            for f in range(3):
                Y[k, 3 * e + f] = M[k, e, 0] * G[f, 0] + M[k, e, 1] * G[f, 1] + M[k, e, 2] * G[f, 2] + M[k, e, 3] * G[f, 3]
            Y[k, 9 + e] = G[e, 3]


@numba.njit(cache=True, nogil=True)
def _pair_moments(M, Q, nptr, near, Z):  # pragma: no cover - compiled
    """``Z`` (K, K, 16): for every pair of bones sharing vertices, ``[M_k q M_l^T (row-major 9), M_k q e4,
    M_l q^T e4, q_33]`` with ``q = Q_kl`` (the other entries are left as they are). Computed for ``k <= l``
    and mirrored (``Q_lk = Q_kl^T``)."""
    qM = np.empty((4, 3))
    for k in range(M.shape[0]):
        for m in range(nptr[k], nptr[k + 1]):
            l = near[m]
            if l < k:
                continue
            q = Q[k, l]
            for h in range(4):
                for f in range(3):
                    qM[h, f] = q[h, 0] * M[l, f, 0] + q[h, 1] * M[l, f, 1] + q[h, 2] * M[l, f, 2] + q[h, 3] * M[l, f, 3]
            z, y = Z[k, l], Z[l, k]
            for e in range(3):
                u, w = 0.0, 0.0
                for h in range(4):
                    u += M[k, e, h] * q[h, 3]
                    w += M[l, e, h] * q[3, h]
                z[9 + e], z[12 + e] = u, w
                y[9 + e], y[12 + e] = w, u
                for f in range(3):
                    v = M[k, e, 0] * qM[0, f] + M[k, e, 1] * qM[1, f] + M[k, e, 2] * qM[2, f] + M[k, e, 3] * qM[3, f]
                    z[3 * e + f] = v
                    y[3 * f + e] = v
            z[15] = y[15] = q[3, 3]


@numba.njit(cache=True, nogil=True)
def _subtree_sums(Z, Y, parents, order, rptr, reach):  # pragma: no cover - compiled
    """Sum ``Z`` (K, K, 16) over the subtrees of both bones and ``Y`` (K, 12) over the subtree, in place,
    leaves first: afterwards ``Z[a, b] = sum_{k in S(a), l in S(b)} Z_kl``. Only the pairs of
    :func:`reach_matrix` (rows ``reach[rptr[a]:rptr[a + 1]]``) can be non-zero, in the partial sums too
    (a bone reaches what the bones below it reach), so only they are summed."""
    for r in range(len(order) - 1, -1, -1):
        k = order[r]
        p = parents[k]
        if p < 0:
            continue
        for e in range(Y.shape[1]):
            Y[p, e] += Y[k, e]
        for m in range(rptr[k], rptr[k + 1]):
            l = reach[m]
            for e in range(16):
                Z[p, l, e] += Z[k, l, e]
    for r in range(len(order) - 1, -1, -1):
        l = order[r]
        p = parents[l]
        if p < 0:
            continue
        for m in range(rptr[l], rptr[l + 1]):  # the pattern is symmetric: row l's columns are column l's rows
            k = reach[m]
            for e in range(16):
                Z[k, p, e] += Z[k, l, e]


@numba.njit(cache=True, nogil=True)
def _normal_equations(M, Q, A, c, nptr, near, rptr, reach, parents, order, H, g, Z, Y):  # pragma: no cover
    """The gradient ``g`` (3K+3,) and Gauss-Newton matrix ``H`` of the frame's objective in the turns of
    every joint about its pivot ``c`` (K, 3) and the root's shift (module docstring). The sums over the
    bones below each joint are taken once over the tree (:func:`_subtree_sums`), so the block of joints
    (a, b) is ``tr(X) I - X^T`` with ``X = P - u c_b^T - c_a w^T + s c_a c_b^T`` of the subtree sums
    ``[P, u, w, s]`` of :func:`_pair_moments`. Only the blocks of the joints that :func:`reach_matrix`
    couples (``rptr``, ``reach``) are written: ``H`` must be zero elsewhere. ``Z`` (K, K, 16) and ``Y``
    (K, 12) are workspace."""
    K = M.shape[0]
    s0 = 3 * K
    for a in range(K):
        for m in range(rptr[a], rptr[a + 1]):
            Z[a, reach[m], :] = 0.0
    _bone_gradients(M, Q, A, nptr, near, Y)
    _pair_moments(M, Q, nptr, near, Z)
    _subtree_sums(Z, Y, parents, order, rptr, reach)
    root = order[0]
    X = np.empty((3, 3))
    for a in range(K):
        for e in range(3):
            for f in range(3):
                X[e, f] = Y[a, 3 * e + f] - c[a, e] * Y[a, 9 + f]
        g[3 * a], g[3 * a + 1], g[3 * a + 2] = X[1, 2] - X[2, 1], X[2, 0] - X[0, 2], X[0, 1] - X[1, 0]
        z = Z[a, root]  # the shift's cross block: (e_i x (u - s c_a))_j summed over the whole mesh
        z0, z1, z2 = z[9] - z[15] * c[a, 0], z[10] - z[15] * c[a, 1], z[11] - z[15] * c[a, 2]
        H[3 * a, s0], H[3 * a, s0 + 1], H[3 * a, s0 + 2] = 0.0, -z2, z1
        H[3 * a + 1, s0], H[3 * a + 1, s0 + 1], H[3 * a + 1, s0 + 2] = z2, 0.0, -z0
        H[3 * a + 2, s0], H[3 * a + 2, s0 + 1], H[3 * a + 2, s0 + 2] = -z1, z0, 0.0
        for m in range(rptr[a], rptr[a + 1]):  # the upper blocks, mirrored
            b = reach[m]
            if b < a:
                continue
            z = Z[a, b]
            for e in range(3):
                for f in range(3):
                    X[e, f] = z[3 * e + f] - z[9 + e] * c[b, f] - c[a, e] * z[12 + f] + z[15] * c[a, e] * c[b, f]
            trace = X[0, 0] + X[1, 1] + X[2, 2]
            for i in range(3):
                for j in range(3):
                    v = (trace if i == j else 0.0) - X[j, i]
                    H[3 * a + i, 3 * b + j] = v
                    H[3 * b + j, 3 * a + i] = v
    for e in range(3):
        g[s0 + e] = Y[root, 9 + e]
        for f in range(3):
            H[s0 + e, s0 + f] = Z[root, root, 15] if e == f else 0.0
    for p in range(s0):  # the shift's blocks mirrored
        for e in range(3):
            H[s0 + e, p] = H[p, s0 + e]


def reach_matrix(parents: np.ndarray, near: np.ndarray) -> np.ndarray:
    """(K, K) bool: joints a and b couple in the Gauss-Newton matrix, some bone below a sharing vertices
    with some bone below b (``near`` (K, K) bool, with the diagonal); symmetric, and a joint reaches
    what the joints below it reach."""
    below = subtree_matrix(parents).astype(np.int64)  # integer products: no BLAS threads for a pattern
    return (below @ np.asarray(near, dtype=np.int64) @ below.T) > 0


def postorder(parents: np.ndarray) -> np.ndarray:
    """(K,) the bones of the tree ``parents`` (K,) depth first, every bone after the bones below it (so
    every subtree is a run of consecutive bones)."""
    K = len(parents)
    children = [[] for _ in range(K)]
    for j in range(K):  # a loop over bones
        if parents[j] >= 0:
            children[parents[j]].append(j)
    stack, visit = [j for j in range(K) if parents[j] < 0], []
    while stack:  # preorder with the children reversed, read backwards: a postorder
        j = stack.pop()
        visit.append(j)
        stack.extend(children[j])
    return np.asarray(visit[::-1], dtype=np.int64)


def solve_order(parents: np.ndarray, near: np.ndarray, reach: np.ndarray | None = None,
                visit: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The order in which :func:`_damped_solve` factors :func:`_normal_equations`' matrix, and its envelope.

    Joints a and b couple only when some bone below a shares vertices with some bone below b. With every
    subtree a run of consecutive parameters (depth first, the root's shift last), a joint's row reaches
    back only to the first bone of its subtree, or to the bones beside it, and the Cholesky factor stays
    in that envelope (on the Horse its work is a fifth of a dense factor's).

    Parameters
    ----------
    parents : (K,) the hierarchy; near : (K, K) bool, the bones that share vertices (and the diagonal)
    reach : (K, K) bool, optional, :func:`reach_matrix` of them when already computed
    visit : (K,) int64, optional, :func:`postorder` of ``parents`` when already computed

    Returns
    -------
    perm : (3K+3,) int64, the parameters in that order (3 per joint, the root's shift last)
    first : (K+1,) int64, the first block column (of 3) of every block row of the permuted matrix that
        may be non-zero
    """
    K = len(parents)
    coupled = np.ones((K + 1, K + 1), dtype=bool)
    coupled[:K, :K] = reach_matrix(parents, near) if reach is None else reach
    blocks = np.append(postorder(parents) if visit is None else visit, K)
    first = np.argmax(coupled[np.ix_(blocks, blocks)], axis=1)
    perm = (3 * blocks[:, None] + np.arange(3)).ravel()
    return perm.astype(np.int64), first.astype(np.int64)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _damped_solve(H, g, lam, floor, perm, first, L):  # pragma: no cover - compiled
    """``theta = -(H + lam diag(H) + floor I)^-1 g / 2``, the minimiser of the damped model
    ``g . theta + theta^T H theta``, by the Cholesky factor of :func:`_block_factor` (``L`` (P, P)
    workspace) and two substitutions in its envelope."""
    P = len(g)
    _block_factor(H, lam, floor, perm, first, L)
    theta = np.empty(P)
    _envelope_solve(L, g, perm, first, np.empty(P), theta)
    for i in range(P):
        theta[i] *= -0.5
    return theta


@numba.njit(cache=True, nogil=True, fastmath=True)
def _envelope_solve(L, rhs, perm, first, work, out):  # pragma: no cover - compiled
    """``out = (L L^T)^-1 rhs`` (P,) in the original order, ``L`` (P, P) the envelope factor of
    :func:`_block_factor` in the order ``perm``: two substitutions in its envelope; ``work`` (P,) scratch."""
    P = len(rhs)
    for i in range(P):
        Li, v = L[i], rhs[perm[i]]
        for q in range(3 * first[i // 3], i):
            v -= Li[q] * work[q]
        work[i] = v / Li[i]
    for i in range(P - 1, -1, -1):
        Li = L[i]
        work[i] /= Li[i]
        for q in range(3 * first[i // 3], i):
            work[q] -= Li[q] * work[i]
    for i in range(P):
        out[perm[i]] = work[i]


@numba.njit(cache=True, nogil=True, fastmath=True)
def _block_factor(H, lam, floor, perm, first, L):  # pragma: no cover - compiled
    """The lower Cholesky factor ``L`` (P, P) of ``H + lam diag(H) + floor I`` in the order ``perm``, by
    3 x 3 blocks (a joint's turn): block row I from block column ``first[I]`` on (:func:`solve_order`; a
    factor keeps the envelope of its matrix). Every block is ``S = H_IJ - sum_Q L_IQ L_JQ^T`` (nine
    running sums over the shared columns), then ``L_IJ = S L_JJ^-T``, or ``S``'s own factor on the
    diagonal; entries above the diagonal are not written."""
    S = np.empty((3, 3))
    for I in range(len(perm) // 3):
        r0, r1, r2 = L[3 * I], L[3 * I + 1], L[3 * I + 2]
        for J in range(first[I], I + 1):
            c0, c1, c2 = L[3 * J], L[3 * J + 1], L[3 * J + 2]
            for a in range(3):
                for b in range(3):
                    S[a, b] = H[perm[3 * I + a], perm[3 * J + b]]
                if J == I:
                    S[a, a] += lam * S[a, a] + floor
            s00 = s01 = s02 = s10 = s11 = s12 = s20 = s21 = s22 = 0.0
            for q in range(3 * max(first[I], first[J]), 3 * J):
                x0, x1, x2, y0, y1, y2 = r0[q], r1[q], r2[q], c0[q], c1[q], c2[q]
                s00 += x0 * y0
                s01 += x0 * y1
                s02 += x0 * y2
                s10 += x1 * y0
                s11 += x1 * y1
                s12 += x1 * y2
                s20 += x2 * y0
                s21 += x2 * y1
                s22 += x2 * y2
            S[0, 0], S[0, 1], S[0, 2] = S[0, 0] - s00, S[0, 1] - s01, S[0, 2] - s02
            S[1, 0], S[1, 1], S[1, 2] = S[1, 0] - s10, S[1, 1] - s11, S[1, 2] - s12
            S[2, 0], S[2, 1], S[2, 2] = S[2, 0] - s20, S[2, 1] - s21, S[2, 2] - s22
            if J < I:
                for a in range(3):
                    row = L[3 * I + a]
                    x0 = S[a, 0] / c0[3 * J]
                    x1 = (S[a, 1] - x0 * c1[3 * J]) / c1[3 * J + 1]
                    row[3 * J], row[3 * J + 1] = x0, x1
                    row[3 * J + 2] = (S[a, 2] - x0 * c2[3 * J] - x1 * c2[3 * J + 1]) / c2[3 * J + 2]
                continue
            l00 = np.sqrt(max(S[0, 0], 1e-300))
            l10, l20 = S[1, 0] / l00, S[2, 0] / l00
            l11 = np.sqrt(max(S[1, 1] - l10 * l10, 1e-300))
            l21 = (S[2, 1] - l20 * l10) / l11
            r0[3 * I], r1[3 * I], r1[3 * I + 1] = l00, l10, l11
            r2[3 * I], r2[3 * I + 1], r2[3 * I + 2] = l20, l21, np.sqrt(max(S[2, 2] - l20 * l20 - l21 * l21, 1e-300))


@numba.njit(cache=True, nogil=True)
def _rotation(x, y, z, R):  # pragma: no cover - compiled
    """``R`` (3, 3): the rotation of axis-angle vector (x, y, z) (Rodrigues), in place."""
    angle = np.sqrt(x * x + y * y + z * z)
    if angle < 1e-300:
        R[:, :] = 0.0
        R[0, 0] = R[1, 1] = R[2, 2] = 1.0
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
    zero, R = np.zeros(3), np.empty((3, 3))
    for r in range(K - 1, -1, -1):
        a = order[r]
        if parents[a] < 0:
            continue
        _turn(M, members[mptr[a]:mptr[a + 1]], _rotation(theta[3 * a], theta[3 * a + 1], theta[3 * a + 2], R),
              c[a], zero)
    for a in range(K):
        if parents[a] < 0:
            _rotation(theta[3 * a], theta[3 * a + 1], theta[3 * a + 2], R)
            _turn(M, np.arange(K), R, c[a], theta[3 * K:3 * K + 3].copy())
