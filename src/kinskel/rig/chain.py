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
passes converge; each pass costs O(T * (vertex influences) * tree depth), and the frames (independent
once the weights are fixed) run in parallel. Every bone is also pulled toward its own segment's
rigid fit (the ``anchor`` of :func:`kinskel.rig.motion.refit_transforms`), so that a bone its weights
barely use keeps the motion of its segment.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from .motion import _kabsch_rotation

__all__ = ["chain_transforms", "refit_chain", "subtree_matrix"]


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
    for j in order:  # a loop over bones, parents first
        parent = parents[j]
        if parent < 0:
            continue
        carried = out[:, parent, :3, :3] @ pivots[j] + out[:, parent, :3, 3]         # (T, 3)
        out[:, j, :3, 3] = carried - out[:, j, :3, :3] @ pivots[j]
    return out


def _lists(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR layout (ptr (K + 1,), items) of the rows of ``mask`` (n, K) bool, column by column."""
    csc = sp.csc_matrix(mask)
    csc.sort_indices()
    return csc.indptr.astype(np.int64), csc.indices.astype(np.int64)


def refit_chain(rest: np.ndarray, tracks: np.ndarray, transforms: np.ndarray, indices: np.ndarray,
                weights: np.ndarray, parents: np.ndarray, order: np.ndarray, pivots: np.ndarray,
                segments: np.ndarray, anchor_weights: np.ndarray, sweeps: int = 1):
    """Chain bone motion refitted to the animation under fixed skin weights (see the module docstring).

    Parameters
    ----------
    rest : (n, 3); tracks : (n, T * 3), :func:`kinskel.rig.motion.track_rows` of the frames
    transforms : (T, K, 4, 4) a chain motion (as :func:`chain_transforms` makes)
    indices, weights : (n, k) influences
    parents, order : (K,) the hierarchy; pivots : (K, 3) rest pivots
    segments : (n,) bone that owns every vertex; anchor_weights : (n,) >= 0, the pull of every vertex
        toward its own bone's motion (0: none)
    sweeps : passes over the bones

    Returns
    -------
    transforms : (T, K, 4, 4) the refitted chain motion (a new array)
    objective : float, ``sum_t sum_i |skinned - y|^2`` after the passes
    """
    T, K = transforms.shape[:2]
    indices = np.ascontiguousarray(indices, dtype=np.int64)
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    below = subtree_matrix(parents)
    n = len(rest)
    influenced = np.zeros((n, K), bool)
    used = weights > 0
    influenced[np.repeat(np.arange(n), indices.shape[1])[used.ravel()], indices[used]] = True
    vptr, vlist = _lists((influenced.astype(np.int64) @ below.T.astype(np.int64)) > 0)
    anchored = anchor_weights > 0
    owner = np.zeros((n, K), bool)
    owner[np.flatnonzero(anchored), segments[anchored]] = True
    aptr, alist = _lists((owner.astype(np.int64) @ below.T.astype(np.int64)) > 0)
    M = np.ascontiguousarray(transforms[:, :, :3, :], dtype=np.float64)
    objective = np.zeros(T)
    _chain_frames(M, np.ascontiguousarray(rest, dtype=np.float64), np.ascontiguousarray(tracks, dtype=np.float64),
                  indices, weights, np.asarray(order, dtype=np.int64), np.asarray(parents, dtype=np.int64),
                  np.ascontiguousarray(pivots, dtype=np.float64), below, vptr, vlist, aptr, alist,
                  np.asarray(segments, dtype=np.int64), np.ascontiguousarray(anchor_weights, dtype=np.float64),
                  int(sweeps), objective)
    out = np.array(transforms, dtype=np.float64)
    out[:, :, :3, :] = M
    return out, float(objective.sum())


@numba.njit(cache=True, nogil=True, parallel=True)
def _chain_frames(M, rest, tracks, indices, weights, order, parents, pivots, below, vptr, vlist, aptr, alist,
                  segments, anchor, sweeps, objective):  # pragma: no cover - compiled
    """:func:`refit_chain`'s passes, frame by frame in parallel, updating ``M`` (T, K, 3, 4) in place;
    ``objective[t]`` gets frame t's squared skinning residual."""
    n, k = indices.shape
    for t in numba.prange(M.shape[0]):
        P = np.empty((n, k, 3))        # every influence's transform of its vertex
        v = np.zeros((n, 3))           # the skinned mesh
        y = np.empty((n, 3))
        for i in range(n):
            for e in range(3):
                y[i, e] = tracks[i, 3 * t + e]
            for c in range(k):
                b = indices[i, c]
                for e in range(3):
                    P[i, c, e] = (M[t, b, e, 0] * rest[i, 0] + M[t, b, e, 1] * rest[i, 1]
                                  + M[t, b, e, 2] * rest[i, 2] + M[t, b, e, 3])
                    v[i, e] += weights[i, c] * P[i, c, e]
        for _ in range(sweeps):
            for r in range(len(order)):  # a loop over bones, parents first
                j = order[r]
                if parents[j] < 0:
                    _root_update(M[t], P, v, y, rest, indices, weights, segments, anchor)
                else:
                    _joint_update(M[t], P, v, y, rest, indices, weights, j, parents[j], pivots[j], below[j],
                                  vlist[vptr[j]:vptr[j + 1]], alist[aptr[j]:aptr[j + 1]], segments, anchor)
        total = 0.0
        for i in range(n):
            for e in range(3):
                total += (y[i, e] - v[i, e]) ** 2
        objective[t] = total


@numba.njit(cache=True, nogil=True, inline="always")
def _apply(M, P, v, weights, indices, R, c, d, bones, vertices, every):  # pragma: no cover - compiled
    """Move the bones where ``bones[k]`` (or all, with ``every``) by ``x -> R (x - c) + c + d``, and with
    them their influences ``P`` and the skinned points ``v`` of ``vertices``."""
    K, k = M.shape[0], indices.shape[1]
    for b in range(K):
        if not (every or bones[b]):
            continue
        G = M[b, :, :3].copy()
        x = M[b, :, 3] - c
        for e in range(3):
            for f in range(3):
                M[b, e, f] = R[e, 0] * G[0, f] + R[e, 1] * G[1, f] + R[e, 2] * G[2, f]
            M[b, e, 3] = R[e, 0] * x[0] + R[e, 1] * x[1] + R[e, 2] * x[2] + c[e] + d[e]
    for m in range(len(vertices)):
        i = vertices[m]
        for e in range(3):
            v[i, e] = 0.0
        for s in range(k):
            if every or bones[indices[i, s]]:
                x0, x1, x2 = P[i, s, 0] - c[0], P[i, s, 1] - c[1], P[i, s, 2] - c[2]
                for e in range(3):
                    P[i, s, e] = R[e, 0] * x0 + R[e, 1] * x1 + R[e, 2] * x2 + c[e] + d[e]
            for e in range(3):
                v[i, e] += weights[i, s] * P[i, s, e]


@numba.njit(cache=True, nogil=True)
def _damped_rotation(H, scale):  # pragma: no cover - compiled
    """:func:`_kabsch_rotation` of ``H`` plus a pull toward no turn (``1e-9 scale I``): a turn the data
    leave undetermined (a subtree along a line) stays where it was instead of spinning."""
    for e in range(3):
        H[e, e] += 1e-9 * scale
    return _kabsch_rotation(H)


@numba.njit(cache=True, nogil=True)
def _joint_update(M, P, v, y, rest, indices, weights, j, parent, pivot, bones, vertices, anchored, segments,
                  anchor):  # pragma: no cover - compiled
    """Turn bone j and the bones below it (``bones`` (K,) bool) about j's pivot, carried by its parent,
    by the rotation that best fits the vertices they move (``vertices``) and their anchors (``anchored``)."""
    k = indices.shape[1]
    c = np.empty(3)
    for e in range(3):
        c[e] = M[parent, e, 0] * pivot[0] + M[parent, e, 1] * pivot[1] + M[parent, e, 2] * pivot[2] + M[parent, e, 3]
    H = np.zeros((3, 3))
    u = np.empty(3)
    scale = 0.0
    for m in range(len(vertices)):
        i = vertices[m]
        u[:] = 0.0
        for s in range(k):
            if weights[i, s] > 0 and bones[indices[i, s]]:
                for e in range(3):
                    u[e] += weights[i, s] * (P[i, s, e] - c[e])
        for e in range(3):
            scale += u[e] * u[e]
            for f in range(3):
                H[e, f] += u[e] * (y[i, f] - v[i, f] + u[f])
    for m in range(len(anchored)):
        i = anchored[m]
        a = anchor[i]
        b = segments[i]
        for e in range(3):
            u[e] = M[b, e, 0] * rest[i, 0] + M[b, e, 1] * rest[i, 1] + M[b, e, 2] * rest[i, 2] + M[b, e, 3] - c[e]
        for e in range(3):
            scale += a * u[e] * u[e]
            for f in range(3):
                H[e, f] += a * u[e] * (y[i, f] - c[f])
    if scale <= 0.0:
        return
    R = _damped_rotation(H, scale)
    _apply(M, P, v, weights, indices, R, c, np.zeros(3), bones, vertices, False)


@numba.njit(cache=True, nogil=True)
def _root_update(M, P, v, y, rest, indices, weights, segments, anchor):  # pragma: no cover - compiled
    """Move the whole tree by the rigid motion that best fits the skinned mesh and the anchors to the frame."""
    n = len(v)
    S = 0.0
    sx, sy = np.zeros(3), np.zeros(3)
    Sxy = np.zeros((3, 3))
    x = np.empty(3)
    for i in range(n):
        for pass_ in range(2):  # the skinned point (weight 1), then its anchor
            a = 1.0
            if pass_ == 0:
                for e in range(3):
                    x[e] = v[i, e]
            else:
                a = anchor[i]
                if a <= 0:
                    continue
                b = segments[i]
                for e in range(3):
                    x[e] = M[b, e, 0] * rest[i, 0] + M[b, e, 1] * rest[i, 1] + M[b, e, 2] * rest[i, 2] + M[b, e, 3]
            S += a
            for e in range(3):
                sx[e] += a * x[e]
                sy[e] += a * y[i, e]
                for f in range(3):
                    Sxy[e, f] += a * x[e] * y[i, f]
    cx, cy = sx / S, sy / S
    H = Sxy - S * np.outer(cx, cy)
    scale = 0.0
    for e in range(3):
        scale += H[e, e] if H[e, e] > 0 else -H[e, e]
    R = _damped_rotation(H, scale)
    d = cy - cx
    _apply(M, P, v, weights, indices, R, cx, d, np.zeros(M.shape[0], np.bool_), np.arange(n), True)


def _subtree_weights(indices: np.ndarray, weights: np.ndarray, below: np.ndarray) -> np.ndarray:
    """(n, K) ``m_ia = sum_c w_ic [bone b_c is a or below a]``: how much of every vertex bone a's turn moves."""
    n, k = indices.shape
    K = len(below)
    W = sp.csr_matrix((weights.ravel(), (np.repeat(np.arange(n), k), indices.ravel())), shape=(n, K))
    return np.asarray(W @ below.T.astype(np.float64))


def refit_pivots(rest: np.ndarray, frames: np.ndarray, transforms: np.ndarray, indices: np.ndarray,
                 weights: np.ndarray, parents: np.ndarray, order: np.ndarray, pivots: np.ndarray,
                 ridge: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """The rest pivots of a chain motion refitted to the animation, the bones' world rotations kept.

    With the rotations ``G_k(t)`` fixed, a chain bone's transform is ``M_k(p) = G_k p + tau_k`` with
    ``tau_k = tau_parent + (G_parent - G_k) p_k`` (``tau_root(t)`` free), so the skinned mesh is linear
    in the pivots and the root's translation: ``sum_c w_ic G_bc p_i + tau_root + sum_a m_ia D_a p_a``
    (``D_a = G_parent(a) - G_a``, ``m_ia`` the weight of vertex i below bone a). The root's translation
    is eliminated per frame (centring over the vertices), and the normal equations of the pivots separate
    into a vertex part and a frame part, ``A_ab = (sum_i m~_ia m~_ib) (sum_t D_a^T D_b)``: one (3K, 3K)
    solve. A ridge (``ridge`` times the mean diagonal) toward the given pivots keeps a pivot that no
    motion determines (a joint that does not bend) where it was.

    Parameters
    ----------
    rest : (n, 3); frames : (T, n, 3); transforms : (T, K, 4, 4) a chain motion
    indices, weights : (n, k); parents, order : (K,); pivots : (K, 3) rest pivots
    ridge : float

    Returns
    -------
    pivots : (K, 3) the refitted pivots (the root's unchanged); transforms : (T, K, 4, 4) the chain motion
    with the same rotations about them
    """
    from ..geometry import linear_blend_skinning

    T, K = transforms.shape[:2]
    below = subtree_matrix(parents)
    moved = _subtree_weights(indices, weights, below)                         # (n, K)
    share = moved.mean(axis=0)                                                 # (K,)
    moved = moved - share
    G = transforms[..., :3, :3]
    turned = np.zeros_like(transforms)
    turned[..., :3, :3] = G
    turned[..., 3, 3] = 1.0
    z = np.asarray(frames, dtype=np.float64) - linear_blend_skinning(rest, indices, weights, turned)
    mean = z.mean(axis=1)                                                       # (T, 3)
    z -= mean[:, None]                                                          # (T, n, 3)
    D = G[:, np.maximum(parents, 0)] - G                                        # (T, K, 3, 3)
    joints = np.flatnonzero(parents >= 0)
    D = D[:, joints]
    m = moved[:, joints]
    J = len(joints)
    n = len(m)
    Z = (m.T @ z.transpose(1, 0, 2).reshape(n, 3 * T)).reshape(J, T, 3).transpose(1, 0, 2)  # (T, J, 3)
    rows = D.transpose(0, 2, 1, 3).reshape(3 * T, 3 * J)                       # [(t, i), (a, j)]
    A = (rows.T @ rows).reshape(J, 3, J, 3) * (m.T @ m)[:, None, :, None]
    A = A.reshape(3 * J, 3 * J)
    b = np.einsum("taij,tai->aj", D, Z).ravel()
    lam = ridge * max(float(np.mean(np.diag(A))), 1e-300)
    p0 = np.asarray(pivots, dtype=np.float64)
    solved = np.linalg.solve(A + lam * np.eye(len(A)), b + lam * p0[joints].ravel())
    new_pivots = p0.copy()
    new_pivots[joints] = solved.reshape(-1, 3)
    # the root's translation that the centring eliminated, then every bone hung from its parent
    out = np.array(transforms, dtype=np.float64)
    root = int(np.flatnonzero(parents < 0)[0])
    out[:, root, :3, 3] = mean - np.einsum("a,taij,aj->ti", share[joints], D, new_pivots[joints])
    return new_pivots, chain_transforms(out, parents, order, new_pivots)

