"""Skin weights: the segmentation blended across motion boundaries, then fitted to the animation."""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from .motion import add_moments, dot, moments_layout, track_rows

__all__ = ["averaging_operator", "diffused_weights", "diffused_weights_at", "top_influences", "refine_weights",
           "fitted_influences", "chosen_influences", "rechosen_weights", "MAX_INFLUENCES"]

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
    return diffused_weights_at(segments, n_bones, edges, (steps,))[0]


def diffused_weights_at(segments: np.ndarray, n_bones: int, edges: np.ndarray, steps: tuple) -> list:
    """:func:`diffused_weights` for every count of ``steps`` (increasing), in one run of averaging steps
    (each blend continues from the last: the same arrays as separate calls)."""
    segments = np.asarray(segments, dtype=np.int64)
    n = len(segments)
    labelled = segments >= 0
    sizes = np.bincount(segments[labelled], minlength=n_bones).astype(np.float64)
    median = np.median(sizes[sizes > 0]) if np.any(sizes > 0) else 1.0
    rate = np.where(labelled, np.clip(np.sqrt(sizes[np.maximum(segments, 0)] / median), 0.2, 1.0), 1.0)
    P = averaging_operator(edges, n, rate)
    W, spare = np.zeros((n, n_bones)), np.empty((n, n_bones))
    W[np.flatnonzero(labelled), segments[labelled]] = 1.0
    out, done = [], 0
    for count in steps:  # a loop over the blends asked for
        for _ in range(count - done):
            _averaged(P.indptr, P.indices, P.data, W, spare)
            W, spare = spare, W
        done = count
        total = W.sum(axis=1, keepdims=True)
        out.append(np.where(total > 0, W / np.maximum(total, 1e-300), 1.0 / n_bones))
    return out


@numba.njit(cache=True, nogil=True, parallel=True)
def _averaged(indptr, indices, data, W, out):  # pragma: no cover - compiled
    """``out = P @ W`` of a CSR matrix ``P`` (its ``indptr``, ``indices``, ``data``) and a dense ``W`` (n,
    K), rows split among the threads; each row summed over its entries in order from zero, as scipy's
    product (one thread) does: the same bits."""
    K = W.shape[1]
    for i in numba.prange(len(indptr) - 1):
        row = out[i]
        row[:] = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            a, x = data[e], W[indices[e]]
            for k in range(K):
                row[k] += a * x[k]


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


def refine_weights(rest: np.ndarray, frames: np.ndarray, transforms: np.ndarray, indices: np.ndarray,
                   weights: np.ndarray, ridge: float = 1e-8, tracks: np.ndarray | None = None,
                   moments: bool = False):
    """Least-squares skin weights on the given influences, non-negative and summing to 1.

    For every vertex i, minimise ``sum_t |sum_c w_c M_{j_c}(t) p_i - y_i(t)|^2 + mu |w - w0|^2`` over
    ``w >= 0, sum w = 1``, where only the influences with a positive prior weight ``w0`` may be used.
    With at most 4 influences the active set is found exactly (see :func:`_simplex_least_squares`). The
    ridge ``mu = ridge * T * d^2`` (``d`` the bounding-box diagonal of the rest points) keeps vertices
    whose bones move alike near the prior; it does not depend on where the origin is.

    The normal equations are formed without the (n, k, T * 3) skinned positions: with ``S = Mᵀ M`` of
    all bones' (3 T, 4 K) stacked matrices, ``G_i[c, d] = p_iᵀ S[j_c, j_d] p_i``, and
    ``h_i[c] = sum_t y_i(t) . M_{j_c}(t) p_i``, in one compiled pass over the vertices (numba, in
    :data:`BLOCKS` vertex blocks run in parallel; the result does not depend on the thread count); a
    vertex with a single allowed influence costs nothing.

    Parameters
    ----------
    rest : (n, 3), frames : (T, n, 3), transforms : (T, K, 4, 4) bone transforms from frame 0
    indices, weights : (n, k) the influences and their prior weights
    tracks : (n, T * 3), optional, ``kinskel.rig.motion.track_rows(frames)`` when already computed
    moments : bool, also return the :func:`kinskel.rig.motion.skinning_moments` of the new weights
        (accumulated in the same pass, for :func:`kinskel.rig.motion.refit_transforms`)

    Returns
    -------
    (n, k) float64 weights; with ``moments``: weights, (Q, A)
    """
    rest = np.ascontiguousarray(rest, dtype=np.float64)
    n, k = indices.shape
    T, K = transforms.shape[:2]
    if tracks is None:
        tracks = track_rows(frames)
    bones = _bone_rows(transforms)
    mu = _ridge_scale(rest, T, ridge)
    out = np.zeros((n, k))
    Q, A = np.zeros((K, K, 4, 4) if moments else (0, 0, 4, 4)), np.zeros((K, 4, 3 * T) if moments else (0, 4, 3 * T))
    _refine_blocks(rest, np.ascontiguousarray(tracks, dtype=np.float64), bones,
                   _pair_coefficients(_bone_products(bones)),
                   np.ascontiguousarray(indices, dtype=np.int64), np.ascontiguousarray(weights, dtype=np.float64),
                   mu, out, Q, A, BLOCKS)
    return (out, (Q, moments_layout(A))) if moments else out


def _bone_rows(transforms: np.ndarray) -> np.ndarray:
    """(K, 4, T * 3) the bones' rows: column f of every bone's 3 x 4 matrices (T, K, 4, 4), over the frames."""
    T, K = transforms.shape[:2]
    return np.ascontiguousarray(transforms[:, :, :3, :].transpose(1, 3, 0, 2), dtype=np.float64).reshape(K, 4, 3 * T)


def _ridge_scale(rest: np.ndarray, T: int, ridge: float) -> float:
    """The weight fit's ``mu = ridge * T * d^2``, ``d`` the diagonal of the ``rest`` points (n, 3)."""
    diagonal = float(np.linalg.norm(_extent(np.ascontiguousarray(rest, dtype=np.float64)))) if len(rest) else 1.0
    return ridge * T * diagonal ** 2 + 1e-300


@numba.njit(cache=True, nogil=True)
def _extent(points):  # pragma: no cover - compiled
    """(3,) ``points.max(0) - points.min(0)`` of ``points`` (n, 3), n >= 1, in one pass (numpy's two
    reductions along the short axis cost a weight fit of samba a millisecond each)."""
    low, high = points[0].copy(), points[0].copy()
    for i in range(1, len(points)):
        for e in range(3):
            v = points[i, e]
            if v < low[e]:
                low[e] = v
            if v > high[e]:
                high[e] = v
    return high - low


BLOCKS = 8
"""Vertex blocks of the weight solve, run in parallel threads; a fixed count (not the number of
threads), so that the moments are summed in the same order, and the result is the same, on any
machine."""


@numba.njit(cache=True, nogil=True, parallel=True)
def _refine_blocks(rest, tracks, bones, C, indices, prior, mu, out, Q, A, blocks):  # pragma: no cover
    """:func:`_refine_rows` on ``blocks`` contiguous blocks of vertices in parallel, each block's moments
    in its own buffer, then summed in block order; ``C``: :func:`_pair_coefficients`."""
    n = len(rest)
    Qb, Ab = np.empty((blocks,) + Q.shape), np.empty((blocks,) + A.shape)
    for b in numba.prange(blocks):
        Qb[b][...] = 0.0  # each block zeroes its own buffers, on its thread
        Ab[b][...] = 0.0
        lo, hi = b * n // blocks, (b + 1) * n // blocks
        _refine_rows(rest[lo:hi], tracks[lo:hi], bones, C, indices[lo:hi], prior[lo:hi], mu, out[lo:hi],
                     Qb[b], Ab[b])
    _add_blocks(Q, A, Qb, Ab)


ADD_CHUNKS = 16
"""Runs of entries of :func:`_add_blocks`, split among the threads."""


@numba.njit(cache=True, nogil=True)
def _add_blocks(Q, A, Qb, Ab):  # pragma: no cover - compiled
    """Add the blocks' moments ``Qb``, ``Ab`` to ``Q``, ``A`` (all contiguous), in block order: every entry
    takes its blocks' terms one after the other, as ``Q += Qb[b]`` for b in turn did (the same bits), runs
    of entries split among the threads (serially it was 2 ms of every weight fit of the Horse)."""
    _add_runs(Q.reshape(-1), Qb.reshape(len(Qb), -1))
    _add_runs(A.reshape(-1), Ab.reshape(len(Ab), -1))


@numba.njit(cache=True, nogil=True, parallel=True)
def _add_runs(x, parts):  # pragma: no cover - compiled
    """``x[e] += parts[0, e]``, then ``parts[1, e]``, ..., runs of entries in parallel."""
    size = len(x)
    for c in numba.prange(ADD_CHUNKS):
        for e in range(c * size // ADD_CHUNKS, (c + 1) * size // ADD_CHUNKS):
            v = x[e]
            for b in range(parts.shape[0]):
                v += parts[b, e]
            x[e] = v


@numba.njit(cache=True, nogil=True)
def _bone_products(bones):  # pragma: no cover - compiled
    """(K, K, 4, 4) ``S[j, l] = sum_t M_j(t)^T M_l(t)`` of the bones' rows ``bones`` (K, 4, T * 3)."""
    K = bones.shape[0]
    S = np.empty((K, K, 4, 4))
    for j in range(K):
        for l in range(j, K):
            for a in range(4):
                for b in range(4):
                    S[j, l, a, b] = S[l, j, b, a] = dot(bones[j, a], bones[l, b])
    return S


@numba.njit(cache=True, nogil=True)
def _pair_coefficients(S):  # pragma: no cover - compiled
    """(K, K, 10) the quadratic forms ``p^T S[j, l] p`` of the bone products ``S`` (K, K, 4, 4) as
    coefficients of the monomials of a homogeneous point (:func:`_monomials`): ten terms a form, not
    sixteen, and the same for ``(j, l)`` as for ``(l, j)`` (``S[l, j] = S[j, l]^T``), so that every entry
    of a vertex's normal equations costs half the products."""
    K = S.shape[0]
    C = np.empty((K, K, 10))
    for j in range(K):
        for l in range(K):
            M, c = S[j, l], C[j, l]
            c[0], c[1], c[2] = M[0, 0], M[1, 1], M[2, 2]
            c[3], c[4], c[5] = M[0, 1] + M[1, 0], M[0, 2] + M[2, 0], M[1, 2] + M[2, 1]
            c[6], c[7], c[8] = M[0, 3] + M[3, 0], M[1, 3] + M[3, 1], M[2, 3] + M[3, 2]
            c[9] = M[3, 3]
    return C


@numba.njit(cache=True, nogil=True, inline="always")
def _monomials(p, mono):  # pragma: no cover - compiled
    """``mono`` (10,): the monomials of the homogeneous point ``p`` (4,) that :func:`_pair_coefficients`
    weigh (x^2, y^2, z^2, xy, xz, yz, x, y, z, 1)."""
    x, y, z = p[0], p[1], p[2]
    mono[0], mono[1], mono[2], mono[3], mono[4] = x * x, y * y, z * z, x * y, x * z
    mono[5], mono[6], mono[7], mono[8], mono[9] = y * z, x, y, z, 1.0


@numba.njit(cache=True, nogil=True, inline="always")
def _form(c, mono):  # pragma: no cover - compiled
    """``p^T S p`` from its coefficients ``c`` (10,) (:func:`_pair_coefficients`) and ``p``'s ``mono``."""
    return (c[0] * mono[0] + c[1] * mono[1] + c[2] * mono[2] + c[3] * mono[3] + c[4] * mono[4] +
            c[5] * mono[5] + c[6] * mono[6] + c[7] * mono[7] + c[8] * mono[8] + c[9])


@numba.njit(cache=True, nogil=True)
def _refine_rows(rest, tracks, bones, C, indices, prior, mu, out, Q, A):  # pragma: no cover - compiled
    """:func:`refine_weights` of every vertex (:func:`_fit_row`, its ``sum_t y . M_j p`` by a pass over
    the frames); with non-empty ``Q``, ``A`` (K, 4, T * 3), the moments of the new weights are added."""
    n, k = indices.shape
    work = _row_work(k)
    fit = np.empty(k)
    u = np.empty(bones.shape[2])
    p, mono = np.ones(4), np.empty(10)
    for i in range(n):
        p[0], p[1], p[2] = rest[i, 0], rest[i, 1], rest[i, 2]
        _monomials(p, mono)
        track = tracks[i]
        allowed = 0
        for c in range(k):
            allowed += prior[i, c] > 0
        for c in range(k):
            if allowed > 1 and prior[i, c] > 0:  # one influence (or none) has nothing to fit
                M = bones[indices[i, c]]
                for q in range(len(u)):  # M_j(t) p_i over the frames
                    u[q] = M[0, q] * p[0] + M[1, q] * p[1] + M[2, q] * p[2] + M[3, q]
                fit[c] = dot(u, track)
        _fit_row(mono, C, indices[i], prior[i], fit, mu, out[i], work)
        if len(Q):
            add_moments(Q, A, p, track, indices[i], out[i])


@numba.njit(cache=True, nogil=True)
def _row_work(k):  # pragma: no cover - compiled
    """Scratch arrays of :func:`_fit_row` for up to ``k`` slots."""
    return np.empty((k, k)), np.empty(k), np.empty(k), np.empty(k, np.int64), _qp_work(k)


@numba.njit(cache=True, nogil=True)
def _fit_row(mono, C, indices, prior, fit, mu, out, work, start=-1):  # pragma: no cover - compiled
    """``out`` (k,): one vertex's weights (homogeneous rest point ``p``, its monomials ``mono``) on the
    slots of positive ``prior`` (k,): its normal equations ``G[c, d] = p^T S[j_c, j_d] p`` (from ``C``,
    :func:`_pair_coefficients`), ``h = fit + mu w0`` (``fit[c] = sum_t
    y(t) . M_{j_c}(t) p``, read on those slots only), regularised as ``G + (mu + 1e-12 tr G / k) I``,
    and their simplex least squares; ``work``: :func:`_row_work`; ``start``: as for :func:`_simplex_row`,
    in the slots' order among those of positive ``prior``."""
    G, h, w, slots, qp = work
    k = len(indices)
    a = 0
    for c in range(k):
        out[c] = 0.0
        if prior[c] > 0:
            slots[a] = c
            a += 1
    if a <= 1:
        if a == 1:
            out[slots[0]] = 1.0
        return
    trace = 0.0
    for c in range(k):  # the trace over all k slots, as the regularisation's scale
        trace += _form(C[indices[c], indices[c]], mono)
    for c in range(a):
        jc = indices[slots[c]]
        for d in range(c, a):
            G[c, d] = G[d, c] = _form(C[jc, indices[slots[d]]], mono)
        h[c] = fit[slots[c]] + mu * prior[slots[c]]
    reg = mu + 1e-12 * trace / k
    for c in range(a):
        G[c, c] += reg
    _simplex_row(G, h, a, 1e-9 * (trace + k * reg) / k, w, qp, start)
    for c in range(a):
        out[slots[c]] = w[c]


@numba.njit(cache=True, nogil=True, inline="always")
def _quadratic(S, p):  # pragma: no cover - compiled
    """``p^T S p`` of a 4 x 4 ``S``."""
    g = 0.0
    for e in range(4):
        g += p[e] * (S[e, 0] * p[0] + S[e, 1] * p[1] + S[e, 2] * p[2] + S[e, 3] * p[3])
    return g


def _simplex_least_squares(G: np.ndarray, h: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """(r, k) minimisers of ``w^T G w - 2 h^T w`` over ``w >= 0, sum w = 1`` with ``w`` zero outside
    ``allowed`` (r, k) bool (at least one per row); ``G`` (r, k, k) positive definite, ``h`` (r, k).

    Per row (compiled): a feasible start (solve on the plane ``sum w = 1`` of the active slots; where a
    weight is negative, drop the most negative slot and solve again), then a primal active-set descent
    (:func:`_simplex_row`). The problem is convex, so a non-negative solution whose gradient ``G w - h``
    is no lower on the dropped slots than on the kept ones (the KKT conditions) is the optimum. (The
    search over every subset that used to follow a failed check cost 2^k - 1 solves: on the Horse's
    8-influence fits it took three fifths of the weight solve.)
    """
    G = np.ascontiguousarray(G, dtype=np.float64)
    h = np.ascontiguousarray(h, dtype=np.float64)
    out = np.zeros(h.shape)
    _simplex_rows(G, h, np.ascontiguousarray(allowed, dtype=np.bool_), out)
    return out


@numba.njit(cache=True, nogil=True)
def _simplex_rows(G, h, allowed, out):  # pragma: no cover - compiled
    r, k = h.shape
    Gs, hs, w = np.empty((k, k)), np.empty(k), np.empty(k)
    slots = np.empty(k, np.int64)
    work = _qp_work(k)
    for i in range(r):
        a = 0
        for c in range(k):
            if allowed[i, c]:
                slots[a] = c
                a += 1
        trace = 0.0
        for c in range(k):
            trace += G[i, c, c]
        for c in range(a):
            hs[c] = h[i, slots[c]]
            for d in range(a):
                Gs[c, d] = G[i, slots[c], slots[d]]
        _simplex_row(Gs, hs, a, 1e-9 * trace / k, w, work)
        for c in range(a):
            out[i, slots[c]] = w[c]


@numba.njit(cache=True, nogil=True)
def _qp_work(k):  # pragma: no cover - compiled
    """Scratch arrays of :func:`_simplex_row`: L (k, k), and five (k,) vectors."""
    return np.empty((k, k)), np.empty((5, k)), np.empty(k, np.int64)


@numba.njit(cache=True, nogil=True)
def _simplex_row(G, h, a, tolerance, w, work, start=-1):  # pragma: no cover - compiled
    """``w[:a]``, the minimiser of ``w^T G w - 2 h^T w`` over ``w >= 0, sum w = 1`` on the first ``a``
    slots of ``G`` (k, k) positive definite and ``h`` (k,); ``tolerance``: how much lower the gradient on
    a slot at zero may be than on the used ones (the KKT conditions) for the point to count as optimal.

    A feasible start (the plane's optimum, dropping the most negative slot until none is), then a primal
    active-set descent (Nocedal & Wright, Algorithm 16.3): free the slot at zero whose gradient is lowest,
    move toward the optimum on the plane of the free slots and stop where a weight reaches zero. Each
    step lowers the objective, so it ends at the optimum in a few steps; the search over every subset
    (``2^a - 1`` solves, exact too) is kept for a descent that does not end (round-off on a degenerate
    problem). ``start``: a bit mask of the slots the feasible start is sought on (a guess at the
    optimum's support, such as a vertex's last influences; -1, or none of the ``a`` slots: all of them):
    the optimum is the same, in fewer steps when the guess is close."""
    L, vectors, sel = work
    trial, g = vectors[3], vectors[4]
    active = start & ((1 << a) - 1)
    if active == 0:
        active = (1 << a) - 1
    while True:  # at most a rounds: every round drops the most negative slot
        _on_plane(G, h, a, active, w, L, vectors, sel)
        worst = -1
        for c in range(a):
            if (active >> c) & 1 and w[c] < -1e-9 and (worst < 0 or w[c] < w[worst]):
                worst = c
        if worst < 0:
            break
        active &= ~(1 << worst)
    for c in range(a):
        w[c] = max(w[c], 0.0)
    optimal = False
    for _ in range(4 * a):  # descents: each frees one slot, then drops those that reach zero
        entering = _entering_slot(G, h, a, w, tolerance, g)
        if entering < 0:
            optimal = True
            break
        active |= 1 << entering
        active = _descend(G, h, a, active, w, trial, L, vectors, sel)
    if not optimal:
        _best_subset(G, h, a, w, trial, L, vectors, sel)
    total = 0.0
    for c in range(a):
        w[c] = max(w[c], 0.0)
        total += w[c]
    for c in range(a):
        w[c] /= total


@numba.njit(cache=True, nogil=True)
def _entering_slot(G, h, a, w, tolerance, g):  # pragma: no cover - compiled
    """The slot at zero of ``w`` whose gradient ``g = G w - h`` (written to ``g``) is lowest, if it is more
    than ``tolerance`` below the highest on the used slots (a KKT condition fails); else -1."""
    level = -np.inf
    for c in range(a):
        g[c] = -h[c]
    for d in range(a):  # the used slots' columns only: a zero weight adds exactly nothing
        if w[d] != 0.0:
            for c in range(a):
                g[c] += G[c, d] * w[d]
    for c in range(a):
        if w[c] > 0 and g[c] > level:
            level = g[c]
    entering = -1
    for c in range(a):
        if not w[c] > 0 and g[c] < level - tolerance and (entering < 0 or g[c] < g[entering]):
            entering = c
    return entering


@numba.njit(cache=True, nogil=True)
def _descend(G, h, a, active, w, trial, L, vectors, sel):  # pragma: no cover - compiled
    """Move the feasible ``w`` toward the optimum on the plane of the ``active`` slots, stopping where a
    weight reaches zero (that slot leaves the set) and going on from there; returns the final set."""
    for _ in range(a):
        _on_plane(G, h, a, active, trial, L, vectors, sel)
        step, blocking = 1.0, -1
        for c in range(a):
            if (active >> c) & 1 and trial[c] < 0.0 and w[c] - trial[c] > 0.0:
                ratio = w[c] / (w[c] - trial[c])
                if ratio < step:
                    step, blocking = ratio, c
        for c in range(a):
            w[c] += step * (trial[c] - w[c])
        if blocking < 0:
            break
        w[blocking] = 0.0
        active &= ~(1 << blocking)
    return active


@numba.njit(cache=True, nogil=True)
def _best_subset(G, h, a, w, trial, L, vectors, sel):  # pragma: no cover - compiled
    """``w[:a]``: the best non-negative optimum on the plane over every subset of the slots."""
    best = np.inf
    for code in range(1, 1 << a):
        _on_plane(G, h, a, code, trial, L, vectors, sel)
        feasible = True
        f = 0.0
        for c in range(a):
            feasible &= trial[c] >= -1e-9
            q = -2.0 * h[c]
            for d in range(a):
                q += G[c, d] * trial[d]
            f += q * trial[c]
        if feasible and f < best:
            best = f
            w[:a] = trial[:a]


@numba.njit(cache=True, nogil=True)
def _on_plane(G, h, a, code, w, L, vectors, sel):  # pragma: no cover - compiled
    """``w[:a]``: the minimiser of ``w^T G w - 2 h^T w`` subject to ``sum w = 1`` with ``w`` zero outside
    the slots of the bit mask ``code``: ``G^-1 (h - lam 1)`` on those slots (a Cholesky factorisation)."""
    x0, x1 = vectors[0], vectors[1]
    s = 0
    for c in range(a):
        w[c] = 0.0
        if (code >> c) & 1:
            sel[s] = c
            s += 1
    if s == 1:
        w[sel[0]] = 1.0
        return
    for j in range(s):
        d = G[sel[j], sel[j]]
        for q in range(j):
            d -= L[j, q] * L[j, q]
        L[j, j] = np.sqrt(max(d, 1e-300))
        for i in range(j + 1, s):
            v = G[sel[i], sel[j]]
            for q in range(j):
                v -= L[i, q] * L[j, q]
            L[i, j] = v / L[j, j]
    for i in range(s):  # forward: L x = [h, 1]
        v0, v1 = h[sel[i]], 1.0
        for q in range(i):
            v0 -= L[i, q] * x0[q]
            v1 -= L[i, q] * x1[q]
        x0[i], x1[i] = v0 / L[i, i], v1 / L[i, i]
    for i in range(s - 1, -1, -1):  # back: L^T x = y
        v0, v1 = x0[i], x1[i]
        for q in range(i + 1, s):
            v0 -= L[q, i] * x0[q]
            v1 -= L[q, i] * x1[q]
        x0[i], x1[i] = v0 / L[i, i], v1 / L[i, i]
    sum0, sum1 = 0.0, 0.0
    for i in range(s):
        sum0 += x0[i]
        sum1 += x1[i]
    lam = (sum0 - 1.0) / sum1                                    # the multiplier of sum w = 1
    for i in range(s):
        w[sel[i]] = x0[i] - lam * x1[i]


def fitted_influences(rest: np.ndarray, tracks: np.ndarray, transforms: np.ndarray, candidates: np.ndarray,
                      kept: tuple, k: int = MAX_INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """Every vertex's ``k`` influences: those of ``kept``, and in the slots they leave empty, the bones
    of least ``sum_t |M_j(t) p_i - y_i(t)|^2`` (the bone's motion alone carrying the
    vertex) among the ``candidates`` (a wide blend of the segments, so that the choice stays local).

    The blended segmentation's top weights are where a vertex sits, not which bones move it: skin that
    slides, or cloth that follows the other thigh, is carried best by a bone further off, which the
    narrow blend never offers to the weight fit.

    Parameters
    ----------
    rest : (n, 3), tracks : (n, T * 3) (:func:`kinskel.rig.motion.track_rows`), transforms : (T, K, 4, 4)
    candidates : (n, K) float >= 0, the bones a vertex may use (> 0) and their prior weights
    kept : (indices, prior), (n, c) each (any c; a bone may repeat): influences that stay on offer where
        their prior is > 0 (the chain fit passes the ones its weights use, so that a re-choice cannot
        undo the last weight fit, and the blend's, so that a bone keeps its own segment's vertices)

    Returns
    -------
    indices, prior : (n, k) int64, float64: the influences (distinct) and their prior weights (> 0 on
    every allowed slot, summing to 1; 0 on unused slots)
    """
    return _rechosen(rest, tracks, transforms, candidates, kept, k, 0, 0.0)[:2]


OFFERED = 4
"""How many times the ``k`` influences a vertex keeps :func:`chosen_influences` offers to the weight fit:
its kept bones (up to 8 in the chain fit: its weights' and its blend's) fill the first slots, so with 8
offered a vertex whose slots were full was offered no new bone, and its influences settled over many
rounds. Chosen on samba and the Horse (chain RMS after 30 rounds, with the re-choice that never fits a
vertex worse): 8 offered 0.523 and 0.108%, 12 0.511 and 0.103, 16 0.511 and 0.099, at 0.19, 0.27 and
0.35 s per re-choice of samba."""

GROUP = 64
"""Vertices per product of their tracks with all bones' rows in :func:`rechosen_weights` (a (GROUP, 4 K)
block, in cache while its vertices are fitted)."""


def chosen_influences(rest: np.ndarray, tracks: np.ndarray, transforms: np.ndarray, candidates: np.ndarray,
                      kept: tuple, k: int = MAX_INFLUENCES, ridge: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """Every vertex's ``k`` influences chosen by the weight fit itself: offered ``OFFERED * k`` bones
    (:func:`fitted_influences`: the ``kept`` ones, then those that carry the vertex best alone), the
    least-squares weights on all of them (:func:`refine_weights`), and the ``k`` of largest weight kept.

    A bone that carries a vertex well alone is not always one the best blend uses (two bones on either
    side of a sliding fold blend better than the one between them), and one the blend needs may carry
    nothing alone; the fit on the wider set sees both, as Dem Bones' weight update (which solves over
    more bones than it keeps) does.

    Parameters
    ----------
    rest : (n, 3), tracks : (n, T * 3), transforms : (T, K, 4, 4), candidates : (n, K), kept : (indices,
        prior) (n, c) each, as for :func:`fitted_influences`
    ridge : the weight fit's pull toward the prior (see :func:`refine_weights`)

    Returns
    -------
    indices, prior : (n, k) int64, float64: the influences (distinct) and their prior weights, the wide
    fit's weights (> 0 on every allowed slot, summing to 1; 0 on unused slots)
    """
    return _rechosen(rest, tracks, transforms, candidates, kept, k, 1, ridge)[:2]


def rechosen_weights(rest: np.ndarray, tracks: np.ndarray, transforms: np.ndarray, candidates: np.ndarray,
                     kept: tuple, k: int = MAX_INFLUENCES, ridge: float = 1e-8, previous: tuple | None = None,
                     over: float = 0.0, support: np.ndarray | None = None):
    """:func:`chosen_influences`, then :func:`refine_weights` on them with their moments, in one pass over
    the vertices: the products of every vertex's track with every bone's rows (compiled, :data:`GROUP`
    vertices at a time) give the costs of the choice and the right-hand sides of both weight fits, so
    the fits cost no further pass over the frames, and the moments are added as the vertex is done. (A
    BLAS product would be as fast alone, but its threads spin after it and slow the compiled passes
    that follow on a loaded machine.)

    With ``previous`` (the last fit's influences and weights), a vertex keeps those influences, refitted,
    where they fit it better than the chosen ones: keeping the ``k`` largest weights of the wide fit is a
    good guess, not always the best ``k``, and a re-choice that never makes a vertex worse keeps the
    alternation with the bone motion a descent (samba 0.530 -> 0.523% RMS, Horse 0.109 -> 0.108 with 8
    bones offered; and the convergence test no longer stops the Horse at a round the re-choice made
    worse, which had ruled out offering more bones).

    Parameters
    ----------
    as for :func:`chosen_influences`
    previous : (indices, weights), (n, k) each, optional
    over : with ``previous``, over-relax the weights of every vertex that uses the same bones as before
        (:func:`_over_relax`); 0: the fitted weights
    support : (n, OFFERED * k) int64, optional, read and overwritten: the bones of positive weight in the
        last re-choice's wide fit (-1 in the other slots), where this one's wide fit seeks its feasible
        start (:func:`_start_mask`), then this one's. From one round to the next two thirds to three
        quarters of the vertices keep their wide support (Horse, samba), and the search from the kept
        bones took about eight solves on the plane per vertex (three quarters of the re-choice on the
        Horse); from the last support the wide fit costs 2.5 times less (Horse 0.042 -> 0.016 s, samba
        0.037 -> 0.017 s per re-choice), to the same optimum up to the active-set test's tolerance.

    Returns
    -------
    indices, prior, weights : (n, k) the influences, their prior (the wide fit's weights, or the previous
    weights where those are kept) and the fitted weights; (Q, A) their
    :func:`kinskel.rig.motion.skinning_moments`
    """
    return _rechosen(rest, tracks, transforms, candidates, kept, k, 2, ridge, previous, over, support)


def _rechosen(rest, tracks, transforms, candidates, kept, k: int, stage: int, ridge: float, previous=None,
              over: float = 0.0, support=None):
    """The influences offered (``stage`` 0, ``k`` of them), chosen by the wide fit (1), or chosen and
    fitted with their moments (2): (indices, prior) and for stage 2 also (weights, (Q, A)); ``support``:
    as for :func:`rechosen_weights`."""
    rest = np.ascontiguousarray(rest, dtype=np.float64)
    tracks = np.ascontiguousarray(tracks, dtype=np.float64)
    n, K = candidates.shape
    T = transforms.shape[0]
    bones = _bone_rows(transforms)
    S = _bone_products(bones)
    C = _pair_coefficients(S)
    rows = bones.reshape(4 * K, 3 * T).T.copy()
    kept_indices = np.ascontiguousarray(kept[0], dtype=np.int64)
    kept_prior = np.ascontiguousarray(kept[1], dtype=np.float64)
    candidates = np.ascontiguousarray(candidates, dtype=np.float64)
    indices, prior, weights = np.zeros((n, k), np.int64), np.zeros((n, k)), np.zeros((n, k))
    Q, A = np.zeros((K, K, 4, 4) if stage == 2 else (0, 0, 4, 4)), np.zeros((K, 4, 3 * T) if stage == 2 else (0, 4, 3 * T))
    mu = _ridge_scale(rest, T, ridge)
    if previous is None:
        previous = (np.zeros((0, k), np.int64), np.zeros((0, k)))
    old = (np.ascontiguousarray(previous[0], dtype=np.int64), np.ascontiguousarray(previous[1], dtype=np.float64))
    m = OFFERED * k if stage else k
    if support is None:
        support = np.zeros((0, m), np.int64)
    elif support.shape != (n, m) or support.dtype != np.int64 or not support.flags.c_contiguous:
        raise ValueError(f"support must be a contiguous ({n}, {m}) int64 array, got {support.shape} {support.dtype}")
    _rechosen_blocks(rest, tracks, rows, S, C, candidates, kept_indices, kept_prior, mu, stage, m, indices, prior,
                     weights, Q, A, BLOCKS, old, float(over), support)
    if stage < 2:
        return indices, prior
    return indices, prior, weights, (Q, moments_layout(A))


@numba.njit(cache=True, nogil=True, parallel=True)
def _rechosen_blocks(rest, tracks, rows, S, C, candidates, kept_indices, kept_prior, mu, stage, m, indices, prior,
                     weights, Q, A, blocks, old, over, support):  # pragma: no cover - compiled
    """:func:`_rechosen_rows` on ``blocks`` contiguous blocks of vertices in parallel, each block's moments
    in its own buffer, then summed in block order; ``old``: the previous (indices, weights), (n, k) or
    (0, k) for none; ``over``, ``support`` (or (0, m) for none): as for :func:`rechosen_weights`."""
    n = len(rest)
    Qb, Ab = np.empty((blocks,) + Q.shape), np.empty((blocks,) + A.shape)
    for b in numba.prange(blocks):
        Qb[b][...] = 0.0  # each block zeroes its own buffers, on its thread
        Ab[b][...] = 0.0
        lo, hi = b * n // blocks, (b + 1) * n // blocks
        _rechosen_rows(rest[lo:hi], tracks[lo:hi], rows, S, C, candidates[lo:hi], kept_indices[lo:hi],
                       kept_prior[lo:hi], mu, stage, m, indices[lo:hi], prior[lo:hi], weights[lo:hi], Qb[b], Ab[b],
                       old[0][lo:hi], old[1][lo:hi], over, support[lo:hi])
    _add_blocks(Q, A, Qb, Ab)


@numba.njit(cache=True, nogil=True)
def _rechosen_rows(rest, tracks, rows, S, C, candidates, kept_indices, kept_prior, mu, stage, m, indices, prior,
                   weights, Q, A, old_indices, old_weights, over, support):  # pragma: no cover - compiled
    """:func:`_rechosen` of every vertex: ``m`` bones offered (:func:`_offer_row`, from the products of the
    tracks with the bones' rows ``rows`` (T * 3, 4 K), :data:`GROUP` vertices at a time; ``S``, ``C``: the
    bone products and their :func:`_pair_coefficients`); for ``stage``
    >= 1 their wide fit and its ``k`` largest kept (prior: its weights); for ``stage`` 2 the fit on
    those and their moments (and the previous influences ``old_indices``, ``old_weights`` kept where they fit
    better, :func:`_no_worse`, unless those are empty); the wide fit starts from ``support`` and writes its
    own there, unless that is empty (:func:`rechosen_weights`)."""
    n, k = indices.shape
    K = S.shape[0]
    block = np.empty((GROUP, K, 4))
    offered, offered_prior = np.empty(m, np.int64), np.empty(m)
    wide, fit, fit_kept = np.empty(m), np.empty(m), np.empty(k)
    cost, picked = np.empty(K), np.empty(m, np.bool_)
    work = _row_work(m)
    old_w = np.empty(k)
    p, mono = np.ones(4), np.empty(10)
    for i in range(n):
        if i % GROUP == 0:
            _track_products(tracks[i:i + GROUP], rows, block.reshape(GROUP, 4 * K))
        carried = block[i % GROUP]
        p[0], p[1], p[2] = rest[i, 0], rest[i, 1], rest[i, 2]
        _offer_row(p, carried, S, candidates[i], kept_indices[i], kept_prior[i], cost, offered, offered_prior)
        if stage == 0:
            indices[i, :] = offered
            prior[i, :] = offered_prior
            continue
        for c in range(m):
            j = offered[c]
            fit[c] = carried[j, 0] * p[0] + carried[j, 1] * p[1] + carried[j, 2] * p[2] + carried[j, 3]
        _monomials(p, mono)
        start = (1 << _kept_count(kept_prior[i])) - 1
        if len(support):
            start = _start_mask(offered, offered_prior, support[i], start)
        _fit_row(mono, C, offered, offered_prior, fit, mu, wide, work, start)
        if len(support):
            for c in range(m):
                support[i, c] = offered[c] if wide[c] > 0 else -1
        _keep_largest(wide, offered, offered_prior, fit, picked, indices[i], prior[i], fit_kept)
        if stage == 2:
            _fit_row(mono, C, indices[i], prior[i], fit_kept, mu, weights[i], work)
            if len(old_indices):
                _no_worse(p, mono, C, carried, old_indices[i], old_weights[i], indices[i], prior[i], weights[i], mu,
                          fit_kept, old_w, work)
                if over > 0:
                    _over_relax(indices[i], weights[i], old_indices[i], old_weights[i], over)
            add_moments(Q, A, p, tracks[i], indices[i], weights[i])


@numba.njit(cache=True, nogil=True, parallel=True)
def over_relaxed_rows(indices, weights, old_weights, over):  # pragma: no cover - compiled
    """:func:`_over_relax` of every row of ``weights`` (n, k), in place, against ``old_weights`` on the same
    ``indices`` (rows in parallel: each its own)."""
    for i in numba.prange(len(indices)):
        _over_relax(indices[i], weights[i], indices[i], old_weights[i], over)


@numba.njit(cache=True, nogil=True)
def _over_relax(indices, weights, old_indices, old_weights, over):  # pragma: no cover - compiled
    """One vertex's ``weights`` (k,) on ``indices`` over-relaxed in place, ``w + over (w - w_old)``
    normalised, where it uses (weight > 0) the bones it used before (``old_indices`` (k,) of weight
    ``old_weights`` > 0, in any order) and the step keeps every weight positive; elsewhere left as they
    are.

    The alternation of weights and bone motion is a block descent that creeps along a valley: every
    weight fit moves the same way as the last one, and the motion follows a little. Stepping the
    weights past their fit (a successive over-relaxation of the weight block; the motion fit that
    follows sees the extrapolated weights) lets the pair move further per round."""
    k = len(indices)
    for c in range(k):
        if (weights[c] > 0) != (_weight_of(indices[c], old_indices, old_weights) > 0):
            return
        if old_weights[c] > 0 and _weight_of(old_indices[c], indices, weights) == 0:
            return
    for c in range(k):  # a step that would take a weight to 0 would change the bones: none
        if weights[c] > 0 and weights[c] + over * (weights[c] - _weight_of(indices[c], old_indices, old_weights)) <= 0:
            return
    total = 0.0
    for c in range(k):
        if weights[c] > 0:
            weights[c] += over * (weights[c] - _weight_of(indices[c], old_indices, old_weights))
        total += weights[c]
    for c in range(k):
        weights[c] /= total


@numba.njit(cache=True, nogil=True, inline="always")
def _weight_of(j, indices, weights):  # pragma: no cover - compiled
    """The weight of bone ``j`` among ``indices``, ``weights`` (k,), 0 where it has none."""
    for c in range(len(indices)):
        if indices[c] == j and weights[c] > 0:
            return weights[c]
    return 0.0


@numba.njit(cache=True, nogil=True)
def _start_mask(offered, offered_prior, support, kept):  # pragma: no cover - compiled
    """The bit mask, over the slots of positive ``offered_prior`` (m,) in order, of the ``offered`` bones
    (m,) among ``support`` (m,) (-1: none), where the wide fit seeks its feasible start; ``kept`` (a mask
    of the kept bones' slots) where none is."""
    mask, a = 0, 0
    for c in range(len(offered)):
        if offered_prior[c] > 0:
            for s in range(len(support)):
                if support[s] == offered[c]:
                    mask |= 1 << a
                    break
            a += 1
    return mask if mask else kept


@numba.njit(cache=True, nogil=True)
def _kept_count(kept_prior):  # pragma: no cover - compiled
    """How many bones of positive ``kept_prior`` (c,) a vertex keeps on offer: they come first, the wide
    fit's feasible start is sought on them."""
    count = 0
    for c in range(len(kept_prior)):
        count += kept_prior[c] > 0
    return count


@numba.njit(cache=True, nogil=True)
def _no_worse(p, mono, C, carried, old, old_prior, indices, prior, weights, mu, fit, old_w, work):  # pragma: no cover
    """One vertex's re-chosen ``indices``, ``prior``, ``weights`` (k,) replaced, in place, by its previous
    influences ``old`` (k,) (those of positive ``old_prior``) refitted, when these fit it better: keeping
    the ``k`` largest weights of the wide fit is a good guess, not always the best ``k``, and a re-choice
    that never makes a vertex worse keeps the alternation a descent. ``fit``, ``old_w`` (k,) scratch."""
    for c in range(len(old)):
        fit[c] = _carried_dot(carried[old[c]], p)
    _fit_row(mono, C, old, old_prior, fit, mu, old_w, work)
    if _row_cost(p, mono, C, carried, old, old_w) < _row_cost(p, mono, C, carried, indices, weights):
        indices[:], prior[:], weights[:] = old, old_prior, old_w


@numba.njit(cache=True, nogil=True, inline="always")
def _carried_dot(carried, p):  # pragma: no cover - compiled
    """``sum_t y(t) . M_j(t) p`` from the vertex's products with bone j's rows ``carried`` (4,)."""
    return carried[0] * p[0] + carried[1] * p[1] + carried[2] * p[2] + carried[3]


@numba.njit(cache=True, nogil=True)
def _row_cost(p, mono, C, carried, indices, weights):  # pragma: no cover - compiled
    """A vertex's skinning residual less ``sum_t |y(t)|^2``, ``w^T G w - 2 w . fit``, under ``weights`` on
    ``indices`` (k,) (``p``, its ``mono``, ``C``: as for :func:`_fit_row`)."""
    cost = 0.0
    for c in range(len(indices)):
        if weights[c] == 0.0:
            continue
        cost -= 2.0 * weights[c] * _carried_dot(carried[indices[c]], p)
        for d in range(len(indices)):
            if weights[d] != 0.0:
                cost += weights[c] * weights[d] * _form(C[indices[c], indices[d]], mono)
    return cost


@numba.njit(cache=True, nogil=True, fastmath={"contract"})
def _track_products(tracks, rows, out):  # pragma: no cover - compiled
    """``out[:len(tracks)] = tracks @ rows`` ((g, L) by (L, R)), four vertices by four rows of ``rows`` at a
    time: each entry of ``out`` is loaded and stored once per four of its terms, which it takes in the
    order of one at a time (the same fused multiply-adds: the same bits), the inner loop over its R
    entries in SIMD lanes (about twice as fast as one row per pass, which waited on ``out``'s loads and
    stores)."""
    g, L = tracks.shape
    R = rows.shape[1]
    out[:g] = 0.0
    L4 = L - L % 4
    for i in range(0, g - g % 4, 4):
        o0, o1, o2, o3 = out[i], out[i + 1], out[i + 2], out[i + 3]
        x0, x1, x2, x3 = tracks[i], tracks[i + 1], tracks[i + 2], tracks[i + 3]
        for q in range(0, L4, 4):
            a0, a1, a2, a3 = x0[q], x0[q + 1], x0[q + 2], x0[q + 3]
            b0, b1, b2, b3 = x1[q], x1[q + 1], x1[q + 2], x1[q + 3]
            c0, c1, c2, c3 = x2[q], x2[q + 1], x2[q + 2], x2[q + 3]
            d0, d1, d2, d3 = x3[q], x3[q + 1], x3[q + 2], x3[q + 3]
            w0, w1, w2, w3 = rows[q], rows[q + 1], rows[q + 2], rows[q + 3]
            for r in range(R):
                y0, y1, y2, y3 = w0[r], w1[r], w2[r], w3[r]
                o0[r] = o0[r] + a0 * y0 + a1 * y1 + a2 * y2 + a3 * y3
                o1[r] = o1[r] + b0 * y0 + b1 * y1 + b2 * y2 + b3 * y3
                o2[r] = o2[r] + c0 * y0 + c1 * y1 + c2 * y2 + c3 * y3
                o3[r] = o3[r] + d0 * y0 + d1 * y1 + d2 * y2 + d3 * y3
        for q in range(L4, L):
            t0, t1, t2, t3 = x0[q], x1[q], x2[q], x3[q]
            row = rows[q]
            for r in range(R):
                b = row[r]
                o0[r] += t0 * b
                o1[r] += t1 * b
                o2[r] += t2 * b
                o3[r] += t3 * b
    for i in range(g - g % 4, g):
        for q in range(L):
            t, row, o = tracks[i, q], rows[q], out[i]
            for r in range(R):
                o[r] += t * row[r]


@numba.njit(cache=True, nogil=True)
def _offer_row(p, carried, S, candidates, kept_indices, kept_prior, cost, indices, prior):  # pragma: no cover
    """One vertex's :func:`fitted_influences` (``len(indices)`` of them): the kept bones first, then the
    candidates of least ``p^T S_jj p - 2 carried_j . p``, each in bone order among equals (a stable sort);
    ``cost`` (K,) scratch. The bones go into the sorted slots by insertion, in bone order, each
    after its equals (one pass over the bones, not one per slot: a third of the offer on the Horse's 51)."""
    K = len(candidates)
    m = len(indices)
    for j in range(K):
        cost[j] = np.inf
        if candidates[j] > 0:
            cost[j] = _quadratic(S[j, j], p) - 2.0 * (carried[j, 0] * p[0] + carried[j, 1] * p[1] +
                                                     carried[j, 2] * p[2] + carried[j, 3])
    for c in range(len(kept_indices)):
        if kept_prior[c] > 0:
            cost[kept_indices[c]] = -np.inf
    count = 0
    for j in range(K):
        if count == m and not cost[j] < cost[indices[m - 1]]:
            continue
        s = min(count, m - 1)
        while s > 0 and cost[j] < cost[indices[s - 1]]:
            indices[s] = indices[s - 1]
            s -= 1
        indices[s] = j
        count = min(count + 1, m)
    total = 0.0
    for s in range(m):
        prior[s] = 0.0
        if s >= count:  # fewer bones than slots: zero weights on bone 0
            indices[s] = 0
        elif cost[indices[s]] < np.inf:
            prior[s] = max(candidates[indices[s]], 1e-6)
            total += prior[s]
    for s in range(m):
        prior[s] /= max(total, 1e-300)


@numba.njit(cache=True, nogil=True)
def _keep_largest(wide, offered, offered_prior, fit, taken, indices, prior, fit_kept):  # pragma: no cover
    """The ``len(indices)`` offered slots of largest ``wide`` weight (slot order among equals, a stable
    sort): their bones, their prior (the weight, at least 1e-6 on an allowed slot, normalised) and ``fit``;
    ``taken`` (m,) scratch."""
    m = len(wide)
    for c in range(m):
        taken[c] = False
    total = 0.0
    for s in range(len(indices)):
        best = -1
        for c in range(m):
            if not taken[c] and (best < 0 or wide[c] > wide[best]):
                best = c
        taken[best] = True
        indices[s], fit_kept[s] = offered[best], fit[best]
        prior[s] = max(wide[best], 1e-6) if offered_prior[best] > 0 else 0.0
        total += prior[s]
    for s in range(len(indices)):
        prior[s] /= total
