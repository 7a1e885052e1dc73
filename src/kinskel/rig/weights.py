"""Skin weights: the segmentation blended across motion boundaries, then fitted to the animation."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["averaging_operator", "diffused_weights", "top_influences", "refine_weights", "MAX_INFLUENCES"]

MAX_INFLUENCES = 4


def averaging_operator(edges: np.ndarray, n: int, rate: np.ndarray | float = 1.0) -> sp.csr_matrix:
    """(n, n) sparse ``(1 - rate_i) I + rate_i * mean of the 1-ring of i`` (rows sum to 1).

    Parameters
    ----------
    edges : (E, 2) int, mesh edges
    n : int, number of vertices
    rate : float or (n,) float in [0, 1], how far each vertex moves toward its neighbours' mean per step
    """
    edges = np.asarray(edges, dtype=np.int64)
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    adjacency = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    rate = np.broadcast_to(np.asarray(rate, dtype=np.float64), (n,))
    rate = np.where(degree > 0, rate, 0.0)
    scale = sp.diags(rate / np.maximum(degree, 1))
    return (sp.diags(1.0 - rate) + scale @ adjacency).tocsr()


def diffused_weights(segments: np.ndarray, n_bones: int, edges: np.ndarray, steps: int = 8) -> np.ndarray:
    """Dense (n, K) weights: the one-hot segment indicators averaged ``steps`` times over the mesh graph.

    The rate of a vertex is scaled to the size of its segment (``sqrt(size / median size)``, within
    [0.2, 1]), so that the blend across a boundary is narrower on small segments (fingers, toes) than on
    large ones (torso, thighs). Vertices in no segment (-1) start at zero and take their neighbours'.
    """
    segments = np.asarray(segments, dtype=np.int64)
    n = len(segments)
    labelled = segments >= 0
    sizes = np.bincount(segments[labelled], minlength=n_bones).astype(np.float64)
    median = np.median(sizes[sizes > 0]) if np.any(sizes > 0) else 1.0
    rate = np.where(labelled, np.clip(np.sqrt(sizes[np.maximum(segments, 0)] / median), 0.2, 1.0), 1.0)
    P = averaging_operator(edges, n, rate)
    W = np.zeros((n, n_bones))
    W[np.flatnonzero(labelled), segments[labelled]] = 1.0
    for _ in range(steps):
        W = P @ W
    total = W.sum(axis=1, keepdims=True)
    return np.where(total > 0, W / np.maximum(total, 1e-300), 1.0 / n_bones)


def top_influences(dense: np.ndarray, k: int = MAX_INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest weights of every row of ``dense`` (n, K), normalised: indices, weights (n, k);
    unused slots have weight 0 and distinct bone indices."""
    n, K = dense.shape
    k_used = min(k, K)
    idx = np.argsort(-dense, axis=1, kind="stable")[:, :k_used]
    w = np.take_along_axis(dense, idx, axis=1)
    w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    if k_used < k:  # fewer bones than influences: pad with zero weights on bone 0.. (distinct not possible)
        idx = np.concatenate([idx, np.zeros((n, k - k_used), np.int64)], axis=1)
        w = np.concatenate([w, np.zeros((n, k - k_used))], axis=1)
    return idx.astype(np.int64), w


def _subset_masks(k: int) -> np.ndarray:
    """(2^k - 1, k) bool, every non-empty subset of k slots."""
    codes = np.arange(1, 2 ** k)
    return ((codes[:, None] >> np.arange(k)) & 1).astype(bool)


def refine_weights(rest: np.ndarray, frames: np.ndarray, transforms: np.ndarray, indices: np.ndarray,
                   weights: np.ndarray, ridge: float = 1e-8, chunk: int = 4096,
                   tracks: np.ndarray | None = None) -> np.ndarray:
    """Least-squares skin weights on the given influences, non-negative and summing to 1.

    For every vertex i, minimise ``sum_t |sum_c w_c M_{j_c}(t) p_i - y_i(t)|^2 + mu |w - w0|^2`` over
    ``w >= 0, sum w = 1``, where only the influences with a positive prior weight ``w0`` may be used.
    With at most 4 influences the active set is found exactly: every subset's equality-constrained
    optimum (a 5 x 5 KKT system, batched over vertices) is solved and the best feasible one kept. The
    ridge ``mu = ridge * T * d^2`` (``d`` the bounding-box diagonal of the rest points) keeps vertices
    whose bones move alike near the prior; it does not depend on where the origin is.

    The normal equations are formed without the (n, k, T * 3) skinned positions: with ``S = Mᵀ M`` of
    all bones' (3 T, 4 K) stacked matrices, ``G_i[c, d] = p_iᵀ S[j_c, j_d] p_i``, and ``h_i`` comes from
    one (n, 3 T) x (3 T, 4 K) product.

    Parameters
    ----------
    rest : (n, 3), frames : (T, n, 3), transforms : (T, K, 4, 4) bone transforms from frame 0
    indices, weights : (n, k) the influences and their prior weights
    tracks : (n, T * 3), optional, ``kinskel.rig.motion.track_rows(frames)`` when already computed

    Returns
    -------
    (n, k) float64 weights
    """
    from .motion import track_rows

    rest = np.asarray(rest, dtype=np.float64)
    n, k = indices.shape
    T, K = transforms.shape[:2]
    if tracks is None:
        tracks = track_rows(frames)
    stacked = np.ascontiguousarray(transforms[:, :, :3, :].transpose(0, 2, 1, 3)).reshape(3 * T, 4 * K)
    S = (stacked.T @ stacked).reshape(K, 4, K, 4).transpose(0, 2, 1, 3)   # (K, K, 4, 4)
    out = np.empty((n, k))
    rest_h = np.concatenate([rest, np.ones((n, 1))], axis=1)
    diagonal = float(np.linalg.norm(rest.max(0) - rest.min(0))) if n else 1.0
    mu = ridge * T * diagonal ** 2 + 1e-300
    for start in range(0, n, chunk):  # chunks of vertices, to bound memory
        sl = slice(start, min(start + chunk, n))
        idx, w0, p = indices[sl], weights[sl], rest_h[sl]
        m = len(w0)
        G = np.einsum("ma,mcdab,mb->mcd", p, S[idx[:, :, None], idx[:, None, :]], p)
        projected = (tracks[sl] @ stacked).reshape(m, K, 4)              # y_i . (M_j p) = (y_i M_j) . p
        h = np.einsum("mca,ma->mc", projected[np.arange(m)[:, None], idx], p)
        G = G + (mu + 1e-12 * np.trace(G, axis1=1, axis2=2) / k)[..., None, None] * np.eye(k)
        h = h + mu * w0
        out[sl] = _simplex_least_squares(G, h, w0 > 0)
    return out


def _cholesky_solve(G: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(r, s, q) solutions of ``G X = B`` for small symmetric positive definite ``G`` (r, s, s): a
    Cholesky factorisation written out over the s columns, vectorised over the r systems (far faster
    than one LAPACK call per system when s <= 4)."""
    r, s = G.shape[:2]
    L = np.zeros_like(G)
    for j in range(s):
        d = G[:, j, j] - np.einsum("rk,rk->r", L[:, j, :j], L[:, j, :j])
        L[:, j, j] = np.sqrt(np.maximum(d, 1e-300))
        for i in range(j + 1, s):
            L[:, i, j] = (G[:, i, j] - np.einsum("rk,rk->r", L[:, i, :j], L[:, j, :j])) / L[:, j, j]
    Y = np.empty(B.shape)
    for i in range(s):  # forward: L Y = B
        Y[:, i] = (B[:, i] - np.einsum("rk,rkq->rq", L[:, i, :i], Y[:, :i])) / L[:, i, i, None]
    X = np.empty(B.shape)
    for i in reversed(range(s)):  # back: L^T X = Y
        X[:, i] = (Y[:, i] - np.einsum("rk,rkq->rq", L[:, i + 1:, i], X[:, i + 1:])) / L[:, i, i, None]
    return X


def _on_plane(G: np.ndarray, h: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(r, k) minimisers of ``w^T G w - 2 h^T w`` subject to ``sum w = 1``, with ``w`` zero outside the
    slots of ``mask`` (k,) bool; ``G`` (r, k, k) positive definite, ``h`` (r, k)."""
    slots = np.flatnonzero(mask)
    w = np.zeros(h.shape)
    if len(slots) == 1:
        w[:, slots[0]] = 1.0
        return w
    Gs = G[:, slots[:, None], slots[None, :]]
    X = _cholesky_solve(Gs, np.stack([h[:, slots], np.ones((len(G), len(slots)))], axis=2))  # (r, s, 2)
    lam = (X[:, :, 0].sum(1) - 1.0) / X[:, :, 1].sum(1)          # the multiplier of sum w = 1
    w[:, slots] = X[:, :, 0] - lam[:, None] * X[:, :, 1]
    return w


def _simplex_least_squares(G: np.ndarray, h: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """(r, k) minimisers of ``w^T G w - 2 h^T w`` over ``w >= 0, sum w = 1`` with ``w`` zero outside
    ``allowed`` (r, k) bool (at least one per row).

    An active-set descent, batched over the rows that share a set: solve on the plane of the active
    slots; where a weight is negative, drop the most negative slot and solve again. The problem is
    convex, so a non-negative solution whose gradient ``G w - h`` is no lower on the dropped slots
    than on the kept ones (the KKT conditions) is the optimum; the few rows that fail the check get
    every subset of their allowed slots tried (the exact active set, 2^k - 1 subsets).
    """
    r, k = h.shape
    out = np.zeros((r, k))
    bits = 1 << np.arange(k)
    masks = _subset_masks(k)
    mask_codes = masks @ bits
    active = allowed @ bits
    pending = np.arange(r)
    while len(pending):  # at most k rounds: every round drops a slot of the still negative rows
        still = []
        for code in np.unique(active[pending]):  # a loop over active sets (at most 2^k - 1)
            rows = pending[active[pending] == code]
            w = _on_plane(G[rows], h[rows], masks[mask_codes == code][0])
            negative = w.min(axis=1) < -1e-9
            out[rows[~negative]] = w[~negative]
            rows, w = rows[negative], w[negative]
            active[rows] &= ~bits[np.argmin(w, axis=1)]
            still.append(rows)
        pending = np.concatenate(still)
    gradient = np.einsum("rcd,rd->rc", G, out) - h
    kept = out > 0
    level = np.where(kept, gradient, -np.inf).max(axis=1)
    scale = 1e-9 * np.trace(G, axis1=1, axis2=2) / k
    violated = np.any(allowed & ~kept & (gradient < level[:, None] - scale[:, None]), axis=1)
    rows = np.flatnonzero(violated)
    if len(rows):
        Gr, hr, allowed_r = G[rows], h[rows], allowed[rows]
        best_f = np.full(len(rows), np.inf)
        for mask in masks:  # every subset, for the rows that may use it
            usable = np.flatnonzero(np.all(allowed_r[:, mask], axis=1))
            w = _on_plane(Gr[usable], hr[usable], mask)
            f = np.einsum("mc,mcd,md->m", w, Gr[usable], w) - 2.0 * np.einsum("mc,mc->m", hr[usable], w)
            better = np.all(w >= -1e-9, axis=1) & (f < best_f[usable])
            best_f[usable[better]] = f[better]
            out[rows[usable[better]]] = w[better]
    out = np.clip(out, 0.0, None)
    return out / out.sum(axis=1, keepdims=True)
