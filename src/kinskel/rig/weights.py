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
                   weights: np.ndarray, ridge: float = 1e-3, chunk: int = 4096) -> np.ndarray:
    """Least-squares skin weights on the given influences, non-negative and summing to 1.

    For every vertex i, minimise ``sum_t |sum_c w_c M_{j_c}(t) v_i - v_i(t)|^2 + mu |w - w0|^2`` over
    ``w >= 0, sum w = 1``, where only the influences with a positive prior weight ``w0`` may be used.
    With at most 4 influences the active set is found exactly: every subset's equality-constrained
    optimum (a 5 x 5 KKT system, batched over vertices) is solved and the best feasible one kept. The
    ridge ``mu = ridge * trace(G_i) / k`` keeps vertices whose bones move alike near the prior.

    Parameters
    ----------
    rest : (n, 3), frames : (T, n, 3), transforms : (T, K, 4, 4) bone transforms from frame 0
    indices, weights : (n, k) the influences and their prior weights

    Returns
    -------
    (n, k) float64 weights
    """
    rest = np.asarray(rest, dtype=np.float64)
    n, k = indices.shape
    T = transforms.shape[0]
    masks = _subset_masks(k)
    out = np.empty((n, k))
    rest_h = np.concatenate([rest, np.ones((n, 1))], axis=1)
    for start in range(0, n, chunk):  # chunks of vertices, to bound memory
        sl = slice(start, min(start + chunk, n))
        idx, w0 = indices[sl], weights[sl]
        m = len(w0)
        # P[i, c] = M_{idx[i, c]}(t) p_i over all frames, as (m, k, T * 3), bone by bone with BLAS
        P = np.empty((m, k, T, 3))
        flat_idx = idx.ravel()
        for b in np.unique(flat_idx):  # a loop over bones
            rows, slots = np.divmod(np.flatnonzero(flat_idx == b), k)
            P[rows, slots] = np.matmul(transforms[:, b, :3, :], rest_h[sl][rows].T).transpose(2, 0, 1)
        P = P.reshape(m, k, T * 3)
        Y = np.asarray(frames[:, sl], dtype=np.float64).transpose(1, 0, 2).reshape(m, T * 3, 1)
        G = np.matmul(P, P.transpose(0, 2, 1))
        h = np.matmul(P, Y)[..., 0]
        mu = ridge * np.trace(G, axis1=1, axis2=2) / k + 1e-12
        G = G + mu[:, None, None] * np.eye(k)
        h = h + mu[:, None] * w0
        allowed = w0 > 0
        best_f = np.full(m, np.inf)
        best_w = np.zeros((m, k))
        best_w[np.arange(m), np.argmax(w0, axis=1)] = 1.0
        for mask in masks:  # 2^k - 1 subsets, each batched over the vertices that may use it
            rows = np.flatnonzero(np.all(allowed[:, mask], axis=1))
            if len(rows) == 0:
                continue
            Gr, hr = G[rows], h[rows]
            A = np.zeros((len(rows), k + 1, k + 1))
            A[:, :k, :k] = np.where(mask[:, None] & mask[None, :], Gr, 0.0)
            A[:, :k, :k] += np.diag(~mask).astype(float)
            A[:, :k, k] = A[:, k, :k] = mask
            rhs = np.concatenate([np.where(mask, hr, 0.0), np.ones((len(rows), 1))], axis=1)
            w = np.linalg.solve(A, rhs[..., None])[..., :k, 0]
            f = np.einsum("mc,mcd,md->m", w, Gr, w) - 2.0 * np.einsum("mc,mc->m", hr, w)
            better = np.all(w >= -1e-9, axis=1) & (f < best_f[rows])
            best_f[rows[better]] = f[better]
            best_w[rows[better]] = w[better]
        best_w = np.clip(best_w, 0.0, None)
        out[sl] = best_w / best_w.sum(axis=1, keepdims=True)
    return out
