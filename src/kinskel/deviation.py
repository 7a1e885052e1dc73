"""Edge-length deviation L_d, the measure of non-rigid motion per vertex: how much the lengths of its edges
change over the animation, as their variance over the frames (the default) or as the paper's squared
frame-to-frame changes (Tierny et al. 2008, Eq. 1)."""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

__all__ = ["edge_lengths", "edge_length_deviation", "frame_changes", "ring_pairs", "MEASURES"]

MEASURES = ("variance", "paper")


def edge_lengths(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Length of every edge in every frame.

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int

    Returns
    -------
    (T, E) float64
    """
    vertices = np.asarray(vertices)
    if vertices.ndim == 2:
        vertices = vertices[None]
    d = vertices[:, edges[:, 0]] - vertices[:, edges[:, 1]]
    return np.sqrt(np.einsum("tek,tek->te", d, d, dtype=np.float64))


@numba.njit(cache=True, nogil=True, inline="always")
def _edge_length(frame, a, b):  # pragma: no cover - compiled
    """Length of the edge (a, b) in one frame, in float64 whatever the frames' precision."""
    dx = np.float64(frame[a, 0]) - frame[b, 0]
    dy = np.float64(frame[a, 1]) - frame[b, 1]
    dz = np.float64(frame[a, 2]) - frame[b, 2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True, nogil=True)
def _edge_deviation(vertices, edges):  # pragma: no cover - compiled
    """Sum over frames of squared frame-to-frame length changes, one pass, no temporaries."""
    n_frames = vertices.shape[0]
    n_edges = edges.shape[0]
    out = np.zeros(n_edges)
    previous = np.zeros(n_edges)
    for t in range(n_frames):  # frame-major: one frame's vertices stay in cache
        frame = vertices[t]
        for e in range(n_edges):
            length = _edge_length(frame, edges[e, 0], edges[e, 1])
            if t > 0:
                out[e] += (length - previous[e]) ** 2
            previous[e] = length
    return out


@numba.njit(cache=True, nogil=True)
def _edge_variance(vertices, edges):  # pragma: no cover - compiled
    """Sum over frames of squared departures of each length from its mean over the frames, in one
    pass (Welford's running mean and sum of squares, stable for long sequences)."""
    n_frames = vertices.shape[0]
    n_edges = edges.shape[0]
    mean = np.zeros(n_edges)
    out = np.zeros(n_edges)
    for t in range(n_frames):  # frame-major: one frame's vertices stay in cache
        frame = vertices[t]
        for e in range(n_edges):
            length = _edge_length(frame, edges[e, 0], edges[e, 1])
            delta = length - mean[e]
            mean[e] += delta / (t + 1)
            out[e] += delta * (length - mean[e])
    return out


def edge_length_deviation(vertices: np.ndarray, edges: np.ndarray,
                          n_vertices: int | None = None, measure: str = "variance"
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Quadratic edge-length deviation L_d of every vertex: the mean over its edges of each edge's measure.

    With the paper's measure (Eq. 1), L_d(v) = sum over frames t and neighbours u of v of
    (|p_t(v) p_t(u)| - |p_{t+1}(v) p_{t+1}(u)|)^2 / |N(v)|, the sum of frame-to-frame squared changes of
    the lengths of v's edges, averaged over them. Either measure is zero for any rigid motion and largest
    where the surface stretches: at the articulations.
    Cost O(n T) in one compiled pass over the edges (numba), with no (T, E, 3) temporary.

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int, unique undirected edges
    n_vertices : int, optional (default ``vertices.shape[1]``)
    measure : {"variance", "paper"}
        ``"paper"``: Eq. 1, squared changes between consecutive frames. ``"variance"`` (default, as
        :class:`kinskel.ExtractParams`): squared
        departures of each edge's length from its mean over the sequence, sum_t (l_t - mean l)^2, also
        zero for rigid motion and largest at the articulations. Per-vertex noise of deviation s adds
        about 4 s^2 per frame to Eq. 1 and 2 s^2 to the variance, but Eq. 1 sees a smooth motion only through its small
        frame-to-frame steps (a signal of order A^2 / T for a length that swings by A over T frames)
        where the variance sees its whole swing (order A^2 T): on noisy captures it keeps the
        articulations far above the noise (``bench/accuracy.py``).

    Returns
    -------
    vertex_deviation : (n,) float64, L_d per vertex (units: length squared); 0 for a single frame
    edge_deviation : (E,) float64, the inner sum of the measure for each edge

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [2, 0, 0]]], float)
    >>> edge_length_deviation(V, np.array([[0, 1]]), measure="paper")[0]
    array([1., 1.])
    >>> edge_length_deviation(V, np.array([[0, 1]]))[0]
    array([0.5, 0.5])
    """
    vertices = np.asarray(vertices)
    n = vertices.shape[-2] if n_vertices is None else n_vertices
    if vertices.ndim == 2:
        vertices = vertices[None]
    if measure not in MEASURES:
        raise ValueError(f"measure must be one of {MEASURES}, not {measure!r}")
    kernel = _edge_deviation if measure == "paper" else _edge_variance
    edge_dev = kernel(np.ascontiguousarray(vertices), np.ascontiguousarray(edges, dtype=np.int64))
    ends = edges.ravel()
    total = np.bincount(ends, weights=np.repeat(edge_dev, 2), minlength=n)
    degree = np.bincount(ends, minlength=n)
    vertex_dev = np.divide(total, degree, out=np.zeros(n), where=degree > 0)
    return vertex_dev, edge_dev


@numba.njit(cache=True, nogil=True)
def _frame_changes(vertices, edges):  # pragma: no cover - compiled
    n_frames = vertices.shape[0]
    n_edges = edges.shape[0]
    out = np.zeros(max(n_frames - 1, 0))
    previous = np.zeros(n_edges)
    for t in range(n_frames):
        frame = vertices[t]
        for e in range(n_edges):
            length = _edge_length(frame, edges[e, 0], edges[e, 1])
            if t > 0:
                out[t - 1] += (length - previous[e]) ** 2
            previous[e] = length
    return np.sqrt(out / max(n_edges, 1))


def frame_changes(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(T - 1,) RMS change of the edge lengths from each frame to the next: zero for a step that moves
    the mesh rigidly (or not at all). One compiled pass, no (T, E) array."""
    vertices = np.asarray(vertices)
    if vertices.ndim == 2 or len(edges) == 0:
        return np.zeros(max(vertices.shape[0] - 1, 0) if vertices.ndim == 3 else 0)
    return _frame_changes(np.ascontiguousarray(vertices), np.ascontiguousarray(edges, dtype=np.int64))


def ring_pairs(edges: np.ndarray, n_vertices: int, rings: int = 2) -> np.ndarray:
    """Every pair of vertices at most ``rings`` edges apart, once each: (P, 2) int64, sorted.

    Their distances are as rigid-invariant as the edges' lengths, but span ``rings`` edges: a joint's
    strain changes them ``rings`` times as much, and its square ``rings**2`` times, while per-vertex noise
    changes any distance by the same amount. ``rings=1`` gives the edges themselves.
    """
    edges = np.asarray(edges, dtype=np.int64)
    if rings <= 1 or len(edges) == 0:
        pairs = np.sort(edges, axis=1)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    adjacency = sp.coo_matrix((np.ones(2 * len(edges), dtype=np.float32),
                               (edges.ravel(), edges[:, ::-1].ravel())), shape=(n_vertices, n_vertices)).tocsr()
    reach = adjacency.copy()
    frontier = adjacency
    for _ in range(rings - 1):  # a loop over the (few) rings
        frontier = frontier @ adjacency
        frontier.data[:] = 1.0
        reach = reach + frontier
    pairs = sp.triu(reach, k=1).tocoo()
    order = np.lexsort((pairs.col, pairs.row))
    return np.stack([pairs.row[order], pairs.col[order]], axis=1).astype(np.int64)
