"""Bone motion as a kinematic chain: the root moves rigidly, every other joint only rotates about its pivot,
which its parent bone carries (a constant offset in the parent's frame, as BVH files and animators' rigs
assume).

The fit is a hierarchical skinning decomposition in the manner of Le & Deng 2014 ("Robust and accurate
skeletal rigging from mesh sequences"): with the skin weights fixed, the bones are updated one at a time,
parents first, each by the exact minimiser of the skinning objective over its own rotation, the pivot held
where the parent puts it and the bones below it carried along (their rotations relative to it kept). For
bone j with world pivot ``c`` and subtree S(j), vertex i's skinned position splits into a part that the
update rotates about ``c``, ``u_i = sum_{k in S(j)} w_ik (M_k p_i - c)``, and a part it leaves, so the best
rotation ``dR`` minimises ``sum_i |dR u_i - (u_i + r_i)|^2`` (``r_i`` the residual): a Procrustes problem
without translation (Kabsch's SVD of ``sum_i u_i (u_i + r_i)^T``), solved for every frame. The root's update
is a rigid Procrustes of the whole skinned mesh onto the frame. Each update lowers the objective, so the
passes converge. The sums over vertices that ``H`` needs are sums of the skinning moments of the weights
(:func:`kinskel.rig.motion.skinning_moments`), so a pass costs O(T * K * tree depth * neighbouring bones),
nothing per vertex, and the frames (independent once the weights are fixed) run in parallel. Every bone is
also pulled toward its own segment's rigid fit (the ``anchor`` of
:func:`kinskel.rig.motion.refit_transforms`), so that a bone its weights barely use keeps the motion of
its segment.

The pivots are fitted with the rotations kept (:func:`refit_pivots`, one linear solve), after each pass;
the fit starts from the free bones' joint centres (:func:`joint_centres`).

:func:`kinskel.rig.build_rig` no longer alternates these two updates: its chain fit moves every frame's
rotations and the pivots in one Gauss-Newton step (:func:`kinskel.rig.joint.joint_chain`), then takes
rotation steps of all the joints of a frame at once (:func:`kinskel.rig.newton.newton_chain`), since the
bone-by-bone passes and the alternation with the pivots zigzag. :func:`refit_chain` and
:func:`refit_pivots` stay as the exact single-bone and pivot minimisers that the tests compare those
steps with; :func:`chain_transforms` and :func:`joint_centres` are what the fit is built from.
"""

from __future__ import annotations

import numba
import numpy as np

from .motion import _kabsch_rotation

__all__ = ["chain_transforms", "joint_centres", "refit_chain", "refit_pivots", "subtree_matrix"]


def subtree_matrix(parents: np.ndarray) -> np.ndarray:
    """(K, K) bool, ``S[j, k]``: bone k is j or below j in the tree of ``parents`` (K,) (-1 for the root)."""
    parents = np.asarray(parents, dtype=np.int64)
    K = len(parents)
    S = np.eye(K, dtype=bool)
    for k in range(K):  # a loop over bones and their ancestors (tree height)
        a = parents[k]
        while a >= 0:
            S[a, k] = True
            a = parents[a]
    return S


def ragged_rows(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The true columns of every row of ``mask`` (K, K) bool as a ragged array for compiled loops:
    ``ptr`` (K + 1,) int64 and ``flat`` int64, row j's columns being ``flat[ptr[j]:ptr[j + 1]]``."""
    mask = np.asarray(mask, dtype=bool)
    ptr = np.concatenate([[0], np.cumsum(mask.sum(axis=1))]).astype(np.int64)
    return ptr, np.nonzero(mask)[1].astype(np.int64)  # row-major: every row's columns, ascending


def chain_transforms(transforms: np.ndarray, parents: np.ndarray, order: np.ndarray,
                     pivots: np.ndarray) -> np.ndarray:
    """The nearest chain motion of free bone motions: every bone keeps its world rotation, and every
    non-root bone is moved so that its pivot sits where its parent carries it.

    Parameters
    ----------
    transforms : (T, K, 4, 4) bone transforms from the rest pose
    parents : (K,) int, -1 for the root; order : (K,) bones with every parent first
    pivots : (K, 3) rest pivot (head) of every bone

    Returns
    -------
    (T, K, 4, 4) transforms with ``M_j(t) p_j = M_parent(t) p_j`` for every non-root bone j (a new array)
    """
    out = np.array(transforms, dtype=np.float64)
    _carry_pivots(out, np.asarray(parents, dtype=np.int64), np.asarray(order, dtype=np.int64),
                  np.ascontiguousarray(pivots, dtype=np.float64))
    return out


@numba.njit(cache=True, nogil=True)
def _carry_pivots(out, parents, order, pivots):  # pragma: no cover - compiled
    """:func:`chain_transforms` in place on ``out`` (T, K, 4, 4): ``tau_j = tau_parent + (G_parent - G_j) p_j``."""
    for t in range(out.shape[0]):
        for r in range(len(order)):  # parents first
            j, parent = order[r], parents[order[r]]
            if parent < 0:
                continue
            for e in range(3):
                v = out[t, parent, e, 3]
                for f in range(3):
                    v += (out[t, parent, e, f] - out[t, j, e, f]) * pivots[j, f]
                out[t, j, e, 3] = v


def joint_centres(transforms: np.ndarray, parents: np.ndarray, pivots: np.ndarray,
                  ridge: float = 1e-3) -> np.ndarray:
    """(K, 3) every joint's centre from free bone motions: the point that the bone and its parent move
    alike, ``argmin_p sum_t |M_j(t) p - M_parent(t) p|^2 + ridge T |p - p0|^2`` (a 3 x 3 solve per
    joint; the ridge keeps a joint that hardly bends, or a hinge's centre along its axis, near the
    skeleton's ``pivots`` (K, 3)); the root keeps its pivot."""
    joints = np.flatnonzero(parents >= 0)
    T = len(transforms)
    bone, parent = transforms[:, joints], transforms[:, parents[joints]]                # (T, J, 4, 4)
    turn = bone[..., :3, :3] - parent[..., :3, :3]
    gap = parent[..., :3, 3] - bone[..., :3, 3]
    lam = ridge * T
    normal = np.einsum("tjab,tjac->jbc", turn, turn) + lam * np.eye(3)
    rhs = np.einsum("tjab,tja->jb", turn, gap) + lam * pivots[joints]
    out = np.array(pivots, dtype=np.float64)
    out[joints] = np.linalg.solve(normal, rhs[..., None])[..., 0]
    return out


def refit_chain(transforms: np.ndarray, moments: tuple, anchor: tuple, parents: np.ndarray, order: np.ndarray,
                pivots: np.ndarray, frame_sums: tuple, sweeps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Chain bone motion refitted to the animation under fixed skin weights (see the module docstring).

    Every update needs only the skinning moments of the weights (:func:`kinskel.rig.motion.skinning_moments`),
    so a pass costs O(T * K * tree depth * neighbours), whatever the number of vertices.

    Parameters
    ----------
    transforms : (T, K, 4, 4) a chain motion (as :func:`chain_transforms` makes)
    moments : (Q, A) of shapes (K, K, 4, 4), (K, T, 3, 4), the skinning moments of the weights
    anchor : (Q, A) of shapes (K, 4, 4), (K, T, 3, 4), the moments of every bone's pull toward its own
        segment (:func:`kinskel.rig.motion.segment_moments`, scaled), or zeros
    parents, order : (K,) the hierarchy; pivots : (K, 3) rest pivots
    frame_sums : (n, ysum, yy): the number of vertices, ``sum_i y_i(t)`` (T, 3) and ``sum_i |y_i(t)|^2`` (T,)
    sweeps : passes over the bones

    Returns
    -------
    transforms : (T, K, 4, 4) the refitted chain motion (a new array)
    objective : (T,) every frame's ``sum_i |skinned - y|^2`` after the passes
    """
    Q, A = moments
    own_Q, own_A = anchor
    n, ysum, yy = frame_sums
    T, K = transforms.shape[:2]
    below = subtree_matrix(parents)
    mptr, members = ragged_rows(below)
    nptr, near = ragged_rows(np.any(Q != 0, axis=(2, 3)) | np.eye(K, dtype=bool))
    M = np.ascontiguousarray(transforms[:, :, :3, :], dtype=np.float64)
    objective = np.zeros(T)
    _chain_frames(M, np.ascontiguousarray(Q), np.ascontiguousarray(A), np.ascontiguousarray(own_Q, dtype=np.float64),
                  np.ascontiguousarray(own_A, dtype=np.float64), float(n), np.ascontiguousarray(ysum, dtype=np.float64),
                  np.ascontiguousarray(yy, dtype=np.float64), np.asarray(order, dtype=np.int64),
                  np.asarray(parents, dtype=np.int64), np.ascontiguousarray(pivots, dtype=np.float64), below,
                  mptr, members, nptr, near, int(sweeps), objective)
    out = np.array(transforms, dtype=np.float64)
    out[:, :, :3, :] = M
    return out, objective


@numba.njit(cache=True, nogil=True, parallel=True)
def _chain_frames(M, Q, A, own_Q, own_A, n, ysum, yy, order, parents, pivots, below, mptr, members, nptr, near,
                  sweeps, objective):  # pragma: no cover - compiled
    """:func:`refit_chain`'s passes, frame by frame in parallel (a frame's updates read only its own rows
    of ``M`` (T, K, 3, 4), updated in place); ``objective[t]`` gets frame t's squared skinning residual."""
    for t in numba.prange(M.shape[0]):
        for _ in range(sweeps):
            for r in range(len(order)):  # a loop over bones, parents first
                j = order[r]
                if parents[j] < 0:
                    _root_step(M[t], Q, A[:, t], own_Q, own_A[:, t], n, ysum[t], nptr, near)
                else:
                    _joint_step(M[t], Q, A[:, t], own_Q, own_A[:, t], parents[j], pivots[j], below[j],
                                members[mptr[j]:mptr[j + 1]], nptr, near)
        objective[t] = _objectives(M[t], Q, A[:, t], Q, A[:, t], yy[t], nptr, near)[1]


@numba.njit(cache=True, nogil=True)
def _objectives(M, Qc, Ac, Q, A, yy, nptr, near):  # pragma: no cover - compiled
    """The skinning objective ``sum_i |sum_k w_ik M_k p_i - y_i|^2`` of ``M`` (K, 3, 4) from the moments,
    ``sum_kl tr(M_k Q_kl M_l^T) - 2 sum_k tr(M_k A_k^T) + sum_i |y_i|^2``: on the anchored moments ``Qc``,
    ``Ac`` (from 0) and on the plain ones ``Q``, ``A`` (from ``yy``), in one pass, returned in that order.
    The two sums, each in the same order as alone (the same bits), run side by side instead of one
    waiting on its own additions. ``Qc`` is ``Q`` with the anchors added to its diagonal blocks
    (:func:`kinskel.rig.newton.newton_chain`; the other blocks' terms are the same in both), or ``Q``
    itself where only the plain objective is wanted."""
    f, r = 0.0, yy
    for k in range(M.shape[0]):
        for e in range(3):
            for g in range(4):
                f -= 2.0 * M[k, e, g] * Ac[k, e, g]
                r -= 2.0 * M[k, e, g] * A[k, e, g]
        for m in range(nptr[k], nptr[k + 1]):
            l = near[m]
            for e in range(3):
                for g in range(4):
                    row = 0.0
                    for h in range(4):
                        row += Qc[k, l, g, h] * M[l, e, h]
                    plain = row
                    if l == k:
                        plain = 0.0
                        for h in range(4):
                            plain += Q[k, l, g, h] * M[l, e, h]
                    f += M[k, e, g] * row
                    r += M[k, e, g] * plain
    return f, r


@numba.njit(cache=True, nogil=True)
def _damped_rotation(H, scale):  # pragma: no cover - compiled
    """:func:`_kabsch_rotation` of ``H`` plus a pull toward no turn (``1e-9 scale I``): a turn the data
    leave undetermined (a subtree along a line) stays where it was instead of spinning."""
    for e in range(3):
        H[e, e] += 1e-9 * scale
    return _kabsch_rotation(H)


@numba.njit(cache=True, nogil=True)
def _turn(M, bones, R, c, d):  # pragma: no cover - compiled
    """Move the bones ``bones`` of ``M`` (K, 3, 4) by ``x -> R (x - c) + c + d``."""
    for m in range(len(bones)):  # column by column, in place (no copy of the bone: this runs per step)
        b = bones[m]
        for f in range(4):
            g0, g1, g2 = M[b, 0, f], M[b, 1, f], M[b, 2, f]
            if f == 3:
                g0, g1, g2 = g0 - c[0], g1 - c[1], g2 - c[2]
            for e in range(3):
                M[b, e, f] = R[e, 0] * g0 + R[e, 1] * g1 + R[e, 2] * g2
        for e in range(3):
            M[b, e, 3] += c[e] + d[e]


@numba.njit(cache=True, nogil=True)
def _joint_step(M, Q, A, own_Q, own_A, parent, pivot, inside, bones, nptr, near):  # pragma: no cover - compiled
    """Turn the subtree ``bones`` (``inside`` (K,) bool) about its pivot, carried by ``parent``, by the rotation
    that best fits what it moves: Kabsch on ``H = sum_i u_i t_i^T`` (module docstring), expanded over
    the moments, with ``U_i = sum_{k in S} w_ik M_k p_i``, ``m_i = sum_{k in S} w_ik``, ``o_i`` the part
    of vertex i outside the subtree: ``H = sum U y^T - sum U o^T - (sum m U) c^T - c (sum m y)^T
    + c (sum m o)^T + (sum m^2) c c^T``, the anchors adding their own terms (no ``o``)."""
    c = np.empty(3)
    for e in range(3):
        c[e] = M[parent, e, 0] * pivot[0] + M[parent, e, 1] * pivot[1] + M[parent, e, 2] * pivot[2] + M[parent, e, 3]
    Uy, Uo = np.zeros((3, 3)), np.zeros((3, 3))
    Um, my, mo = np.zeros(3), np.zeros(3), np.zeros(3)
    mm = 0.0
    for a in range(len(bones)):
        k = bones[a]
        mm += own_Q[k, 3, 3]
        for e in range(3):
            my[e] += A[k, e, 3] + own_A[k, e, 3]
            for g in range(4):
                Um[e] += M[k, e, g] * own_Q[k, g, 3]
                for f in range(3):
                    Uy[e, f] += M[k, e, g] * (A[k, f, g] + own_A[k, f, g])
        for b in range(nptr[k], nptr[k + 1]):
            l = near[b]
            q = Q[k, l]
            if inside[l]:
                mm += q[3, 3]
                for e in range(3):
                    for g in range(4):
                        Um[e] += M[k, e, g] * q[g, 3]
            else:
                for e in range(3):
                    for g in range(4):
                        mo[e] += M[l, e, g] * q[g, 3]
                    for f in range(3):
                        total = 0.0
                        for g in range(4):
                            row = 0.0
                            for h in range(4):
                                row += q[g, h] * M[l, f, h]
                            total += M[k, e, g] * row
                        Uo[e, f] += total
    H = np.empty((3, 3))
    scale = 0.0
    for e in range(3):
        for f in range(3):
            H[e, f] = Uy[e, f] - Uo[e, f] - Um[e] * c[f] - c[e] * my[f] + c[e] * mo[f] + mm * c[e] * c[f]
            scale += H[e, f] * H[e, f]
    if scale <= 0.0:
        return
    R = _damped_rotation(H, np.sqrt(scale))
    _turn(M, bones, R, c, np.zeros(3))


@numba.njit(cache=True, nogil=True)
def _root_step(M, Q, A, own_Q, own_A, n, ysum, nptr, near):  # pragma: no cover - compiled
    """Move the whole tree by the rigid motion that best fits the skinned mesh (every vertex weight 1,
    ``sum_i v_i = sum_k M_k sum_l Q_kl e_4`` as the weights sum to 1) and the anchors to the frame."""
    K = M.shape[0]
    S = n
    sx, sy = np.zeros(3), ysum.copy()
    Sxy = np.zeros((3, 3))
    for k in range(K):
        S += own_Q[k, 3, 3]
        for e in range(3):
            sy[e] += own_A[k, e, 3]
            for g in range(4):
                mass = own_Q[k, g, 3]
                for b in range(nptr[k], nptr[k + 1]):
                    mass += Q[k, near[b], g, 3]
                sx[e] += M[k, e, g] * mass
                for f in range(3):
                    Sxy[e, f] += M[k, e, g] * (A[k, f, g] + own_A[k, f, g])
    cx, cy = sx / S, sy / S
    H = np.empty((3, 3))
    scale = 0.0
    for e in range(3):
        for f in range(3):
            H[e, f] = Sxy[e, f] - S * cx[e] * cy[f]
            scale += H[e, f] * H[e, f]
    R = _damped_rotation(H, np.sqrt(scale))
    _turn(M, np.arange(K), R, cx, cy - cx)


PIVOT_RIDGE = 1e-3
"""The pull of every pivot toward the skeleton's joint: moving a pivot by d costs as much as every vertex
off by ``sqrt(PIVOT_RIDGE) d`` in every frame (see :func:`refit_pivots`)."""


def refit_pivots(transforms: np.ndarray, moments: tuple, parents: np.ndarray, order: np.ndarray,
                 pivots: np.ndarray, n_vertices: int, ridge: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The rest pivots of a chain motion refitted to the animation, the bones' world rotations kept.

    With the rotations ``G_k(t)`` fixed, a chain bone's transform is ``M_k = [G_k | tau_k]`` with
    ``tau_k = tau_parent + D_k p_k``, ``D_k = G_parent(k) - G_k`` (``tau_root(t)`` free): the skinning
    objective is quadratic in the pivots and the root's translation. In the moments of the weights
    (:func:`kinskel.rig.motion.skinning_moments`) it reads ``tau^T (Q33 x I) tau + 2 tau^T g`` with
    ``g_k = sum_l G_l Q_lk[:3, 3] - A_k e_4``; the root's translation is eliminated per frame, and the
    normal equations of the pivots separate into a bone part and a frame part,
    ``A_ab = (below C below^T)_ab sum_t D_a^T D_b`` with ``C = Q33 - m m^T / n`` (``m`` the bones'
    weight sums): one (3K, 3K) solve, at a cost independent of the number of vertices. A ridge
    ``ridge * n * T`` toward the given pivots keeps a pivot that the motion hardly determines (a joint
    that does not bend, or a hinge's pivot along its axis) near the skeleton's joint, instead of far
    away where its turn would fake a translation.

    Parameters
    ----------
    transforms : (T, K, 4, 4) a chain motion
    moments : (Q, A) of shapes (K, K, 4, 4), (K, T, 3, 4), the skinning moments of the weights
    parents, order : (K,); pivots : (K, 3) rest pivots; n_vertices : int
    ridge : float, default :data:`PIVOT_RIDGE`

    Returns
    -------
    pivots : (K, 3) the refitted pivots (the root's unchanged); transforms : (T, K, 4, 4) the chain motion
    with the same rotations about them, and the root's best translation
    """
    Q, A = moments
    T, K = transforms.shape[:2]
    n = float(n_vertices)
    below = subtree_matrix(parents).astype(np.float64)
    G = transforms[..., :3, :3]
    Q33 = Q[:, :, 3, 3]
    mass = Q33.sum(axis=1)                                                       # (K,) sum_i w_ik
    g = _carried(np.ascontiguousarray(G), np.ascontiguousarray(Q[:, :, :3, 3])) - A[..., 3].transpose(1, 0, 2)
    g_bar = g - mass[None, :, None] * g.sum(axis=1, keepdims=True) / n
    joints = np.flatnonzero(parents >= 0)
    J = len(joints)
    D = (G[:, np.maximum(parents, 0)] - G)[:, joints]                            # (T, J, 3, 3)
    # (K, K) products by einsum, not BLAS, whose threads cost more than these on a loaded machine
    C = np.einsum("ak,kl->al", np.einsum("ak,kl->al", below, Q33 - np.outer(mass, mass) / n), below.T)
    rows = np.ascontiguousarray(D.transpose(0, 2, 1, 3).reshape(3 * T, 3 * J))  # [(t, i), (a, j)]
    normal = (_gram(rows).reshape(J, 3, J, 3) * C[np.ix_(joints, joints)][:, None, :, None]).reshape(3 * J, 3 * J)
    below_g = below[joints] @ g_bar                                              # (T, J, 3)
    rhs = -np.einsum("taij,tai->aj", D, below_g).ravel()
    lam = (PIVOT_RIDGE if ridge is None else ridge) * n * T
    p0 = np.asarray(pivots, dtype=np.float64)
    solved = _cholesky_solve(normal + lam * np.eye(3 * J), rhs + lam * p0[joints].ravel())
    new_pivots = p0.copy()
    new_pivots[joints] = solved.reshape(-1, 3)
    # the root's translation that the elimination left: tau_r = -(m . (L p) + sum_k g_k) / n
    hung = below[joints].T @ (D @ new_pivots[joints][..., None])[..., 0]         # (T, K, 3)
    out = np.array(transforms, dtype=np.float64)
    root = int(np.flatnonzero(parents < 0)[0])
    out[:, root, :3, 3] = -(mass @ hung + g.sum(axis=1)) / n
    return new_pivots, chain_transforms(out, parents, order, new_pivots)


# The pivot solve's products and its (3K, 3K) solve are small: compiled loops, not BLAS, whose threads
# cost far more than these products on a loaded machine (tens of ms against a fraction of one).
@numba.njit(cache=True, nogil=True)
def _carried(G, q):  # pragma: no cover - compiled
    """(T, K, 3) ``sum_l G_l(t) q[l, k]`` of rotations ``G`` (T, K, 3, 3) and vectors ``q`` (K, K, 3)."""
    T, K = G.shape[:2]
    out = np.zeros((T, K, 3))
    for t in range(T):
        for l in range(K):
            for k in range(K):
                for i in range(3):
                    out[t, k, i] += G[t, l, i, 0] * q[l, k, 0] + G[t, l, i, 1] * q[l, k, 1] + G[t, l, i, 2] * q[l, k, 2]
    return out


@numba.njit(cache=True, nogil=True)
def _gram(X):  # pragma: no cover - compiled
    """``X^T X`` of a (m, p) matrix."""
    m, p = X.shape
    out = np.zeros((p, p))
    for r in range(m):
        for a in range(p):
            x = X[r, a]
            if x != 0.0:
                for b in range(p):
                    out[a, b] += x * X[r, b]
    return out


@numba.njit(cache=True, nogil=True)
def _cholesky_solve(A, b):  # pragma: no cover - compiled
    """``A^-1 b`` of a symmetric positive definite ``A`` (p, p) by its Cholesky factor."""
    p = len(b)
    L = np.zeros((p, p))
    for j in range(p):
        d = A[j, j]
        for q in range(j):
            d -= L[j, q] * L[j, q]
        L[j, j] = np.sqrt(max(d, 1e-300))
        for i in range(j + 1, p):
            v = A[i, j]
            for q in range(j):
                v -= L[i, q] * L[j, q]
            L[i, j] = v / L[j, j]
    x = b.copy()
    for i in range(p):
        for q in range(i):
            x[i] -= L[i, q] * x[q]
        x[i] /= L[i, i]
    for i in range(p - 1, -1, -1):
        for q in range(i + 1, p):
            x[i] -= L[q, i] * x[q]
        x[i] /= L[i, i]
    return x
