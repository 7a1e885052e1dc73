"""Feature points: the tips of the shape's prominent parts (Tierny, Vandeborre & Daoudi, 3DPVT 2006).

The two ends v1, v2 of the geodesic diameter are found by farthest-point sweeps. A tip is a local maximum of
both geodesic maps d1 = g(v1, .) and d2 = g(v2, .): each map alone also peaks where wavefronts collide on a
body, but only at a tip do both peak together. A vertex is kept when it is the largest of d1 within a
geodesic ball of radius ``radius`` and a maximum of d2 lies within ``tolerance`` of it. Both lengths are fractions of the
geodesic diameter, so they mean the same at every mesh resolution and scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .geodesic import dijkstra_distances, edge_graph, farthest_point_sweeps
from .surface import Surface

__all__ = ["FeaturePoints", "feature_points", "local_maxima"]


@dataclass
class FeaturePoints:
    """Result of :func:`feature_points`.

    Attributes
    ----------
    vertices : (k,) int64, the feature points (tips), the diameter ends first
    diameter_ends : (2,) int64
    diameter : float, geodesic length of the diameter (edge paths)
    """

    vertices: np.ndarray
    diameter_ends: np.ndarray
    diameter: float


def _neighbour_max(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    out = np.full(len(values), -np.inf)
    np.maximum.at(out, edges[:, 0], values[edges[:, 1]])
    np.maximum.at(out, edges[:, 1], values[edges[:, 0]])
    return out


def local_maxima(values: np.ndarray, edges: np.ndarray, graph: sp.csr_matrix, radius: float,
                 symmetric: bool = False) -> np.ndarray:
    """Vertices whose value is the largest within geodesic distance ``radius``.

    Candidates are the vertices above all their neighbours; each is then checked against its geodesic
    ball (a bounded Dijkstra from all candidates at once). Ties go to the lower vertex index.
    ``symmetric``: ``graph`` holds both directions of every edge (:func:`kinskel.geodesic.edge_graph`'s).

    Returns (k,) int64 vertex indices.
    """
    finite = np.isfinite(values)
    vals = np.where(finite, values, -np.inf)
    candidates = np.flatnonzero(finite & (vals >= _neighbour_max(vals, edges)))
    if len(candidates) == 0 or radius <= 0:
        return candidates
    keep = np.ones(len(candidates), dtype=bool)
    # Balls are small, so a block of candidates at a time keeps memory at block x n.
    block = max(1, int(2e7 // max(len(values), 1)))
    for start in range(0, len(candidates), block):
        chunk = candidates[start:start + block]
        ball = np.isfinite(dijkstra_distances(graph, chunk, limit=radius, symmetric=symmetric))
        inside = np.where(ball, vals[None, :], -np.inf)
        higher = inside > vals[chunk, None]
        ties = (inside == vals[chunk, None]) & (np.arange(len(values))[None, :] < chunk[:, None])
        keep[start:start + block] = ~(higher | ties).any(axis=1)
    return candidates[keep]


def feature_points(mesh, edges: np.ndarray | None = None, radius: float = 0.03,
                   tolerance: float = 0.15, sweep=None) -> FeaturePoints:
    """The tips of the prominent parts of one connected piece of a mesh.

    Parameters
    ----------
    mesh : Surface (its piece of the first face is analysed, with its cached edge graph and diameter
        sweeps), or (n, 3) float positions of one frame with ``edges`` (the piece of vertex 0)
    edges : (E, 2) int, with positions only
    radius : float
        Neighbourhood of a local maximum, as a fraction of the geodesic diameter: a tip must be the
        farthest point of its ball. Larger values drop small bumps; 0.03 keeps a horse's ears and mouth.
    tolerance : float
        How far apart (fraction of the diameter) the maxima of the two maps may be and still mark the
        same tip. Wide, round tips (an ear flap) have the maxima of the two maps some way apart. The
        defaults are those of :class:`kinskel.ExtractParams`.
    sweep : (a, b, dist_a, dist_b), optional
        The diameter's ends and their (n,) distance maps, instead of the mesh's own farthest-point
        sweeps (a simplified surface takes those of the full one, read at its vertices:
        :func:`kinskel.simplify.coarse_sweep`).

    Returns
    -------
    FeaturePoints
    """
    if isinstance(mesh, Surface):
        edges, graph = mesh.edges, mesh.edge_graph
        a, b, dist_a, dist_b = mesh.diameter_sweep if sweep is None else sweep
    else:
        edges = np.asarray(edges, dtype=np.int64)
        graph = edge_graph(np.asarray(mesh, dtype=np.float64), edges)
        a, b, dist_a, dist_b = farthest_point_sweeps(graph, 0, symmetric=True)
    diameter = float(dist_a[b])
    if not np.isfinite(diameter) or diameter <= 0:
        return FeaturePoints(np.array([a], dtype=np.int64), np.array([a, a]), 0.0)
    r = radius * diameter
    tol = tolerance * diameter
    # the graph is edge_graph's (both directions of every edge): searched as a directed one
    max_a = local_maxima(dist_a, edges, graph, r, symmetric=True)
    max_b = local_maxima(dist_b, edges, graph, r, symmetric=True)
    # Each map's extrema: its maxima and its source (the minimum).
    ext_a = np.union1d(max_a, [a])
    ext_b = np.union1d(max_b, [b])
    # A tip is an extremum of d_a with an extremum of d_b close by. The maxima of d_a are already
    # distinct tips (each is the farthest point of its ball), so no further merging is needed.
    near_b = dijkstra_distances(graph, ext_b, limit=tol, min_only=True, symmetric=True)
    tips = ext_a[np.isfinite(near_b[ext_a])]
    # Order: diameter ends first, then by decreasing prominence (distance from the nearer end).
    rest = tips[(tips != a) & (tips != b)]
    rest = rest[np.argsort(-np.minimum(dist_a[rest], dist_b[rest]), kind="stable")]
    kept = np.concatenate([[b, a], rest]).astype(np.int64)
    return FeaturePoints(kept, np.array([a, b], dtype=np.int64), diameter)
