"""Edge-length deviation, the paper's measure of non-rigid motion (Tierny et al. 2008, Eq. 1)."""

from __future__ import annotations

import numpy as np

__all__ = ["edge_lengths", "edge_length_deviation"]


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


def edge_length_deviation(vertices: np.ndarray, edges: np.ndarray,
                          n_vertices: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Quadratic edge-length deviation L_d of every vertex (paper Eq. 1).

    L_d(v) = sum over frames t and neighbours u of v of (|p_t(v) p_t(u)| - |p_{t+1}(v) p_{t+1}(u)|)^2
    / |N(v)|, the sum of frame-to-frame squared changes of the lengths of v's edges, averaged over them.
    It is zero for any rigid motion and largest where the surface stretches: at the articulations.
    Cost O(n T), with no loop in Python.

    Parameters
    ----------
    vertices : (T, n, 3) float
    edges : (E, 2) int, unique undirected edges
    n_vertices : int, optional (default ``vertices.shape[1]``)

    Returns
    -------
    vertex_deviation : (n,) float64, L_d per vertex (units: length squared); 0 for a single frame
    edge_deviation : (E,) float64, the inner sum of Eq. 1 for each edge

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [2, 0, 0]]], float)
    >>> edge_length_deviation(V, np.array([[0, 1]]))[0]
    array([1., 1.])
    """
    vertices = np.asarray(vertices)
    n = vertices.shape[-2] if n_vertices is None else n_vertices
    lengths = edge_lengths(vertices, edges)
    edge_dev = np.square(np.diff(lengths, axis=0)).sum(axis=0)
    ends = edges.ravel()
    total = np.bincount(ends, weights=np.repeat(edge_dev, 2), minlength=n)
    degree = np.bincount(ends, minlength=n)
    vertex_dev = np.divide(total, degree, out=np.zeros(n), where=degree > 0)
    return vertex_dev, edge_dev
