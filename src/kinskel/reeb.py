"""Critical points, contours and the Reeb graph of a piecewise-linear function on a triangle mesh.

The Reeb graph is that of the PL function itself (ties broken by vertex index, "simulation of
simplicity"), computed without tracing contours one by one and without binning f:

1. **Critical points** from the vertex links: a vertex is regular when its lower link and its upper link
   are each one connected piece (counted as #link vertices - #link edges on each side; boundary vertices
   have a path for a link). Minima, maxima, saddles, and the boundary vertices where a contour meets a
   hole, are the candidates.
2. **Cylinders**: the candidate values (and any extra contour levels asked for) cut the range of f into
   open intervals. Inside a triangle, the part of an interval is one convex piece (a "cell"); cells of
   the same interval that share an edge are glued, and the connected components (scipy's union-find) are
   the components of f^-1(interval): cylinders, each a product contour x interval.
3. **Arcs**: a cylinder whose top contour does not pass through the critical vertex at that level
   continues into the cylinder above through the triangles that cross the level; chains of cylinders are
   the arcs, and each arc runs from the critical vertex its bottom touches to the one its top touches.
   Candidates with one arc below and one above (a hole's rim, for instance) are not nodes.
4. **Simplification** by persistence: leaf arcs and loops shorter than ``persistence`` in f are noise
   (a bump of the surface, a small hole) and are folded into their neighbours.

Cost: sorting (O(n log n)) plus the number of cells, which is m plus the number of (triangle, level)
crossings, O(n) for levels spaced like the mesh's edges. Loops in Python run over the nodes and arcs of
the (small) graph, never over vertices or faces.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .animation import mesh_edges

__all__ = ["ReebGraph", "reeb_graph", "critical_points", "ContourSet"]

MIN, SADDLE, MAX = "minimum", "saddle", "maximum"
FRAME_BLOCK = 256  # frames per block when contours are measured in every frame


@dataclass
class ContourSet:
    """Contours given as line segments across triangles.

    Segment s lies in a triangle and joins the point ``(1 - t1[s]) p[a1[s]] + t1[s] p[b1[s]]`` to
    ``(1 - t2[s]) p[a2[s]] + t2[s] p[b2[s]]`` (p: vertex positions in any frame); it belongs to contour
    ``segment_contour[s]``.
    """

    segment_contour: np.ndarray
    a1: np.ndarray
    b1: np.ndarray
    t1: np.ndarray
    a2: np.ndarray
    b2: np.ndarray
    t2: np.ndarray
    n_contours: int

    def points(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment end points: two (..., S, 3) float64 arrays for positions (..., n, 3)."""
        t1 = self.t1[:, None]
        t2 = self.t2[:, None]
        p1 = (1 - t1) * positions[..., self.a1, :] + t1 * positions[..., self.b1, :]
        p2 = (1 - t2) * positions[..., self.a2, :] + t2 * positions[..., self.b2, :]
        return p1, p2

    def _matrix(self) -> sp.csr_matrix:
        """(C, S) sparse indicator of the contour of every segment."""
        matrix = getattr(self, "_indicator", None)
        if matrix is None or matrix.shape[1] != len(self.segment_contour):
            n_segments = len(self.segment_contour)
            matrix = sp.csr_matrix((np.ones(n_segments), (self.segment_contour, np.arange(n_segments))),
                                   shape=(self.n_contours, n_segments))
            self._indicator = matrix
        return matrix

    def _sums(self, values: np.ndarray) -> np.ndarray:
        """Per-contour sums over segments: (F, C, k) for values (F, S, k), one sparse product."""
        F, S, k = values.shape
        flat = np.ascontiguousarray(values.transpose(1, 0, 2)).reshape(S, F * k)
        return np.asarray(self._matrix() @ flat).reshape(self.n_contours, F, k).transpose(1, 0, 2)

    def _per_frame(self, positions: np.ndarray, compute) -> np.ndarray:
        """``compute(block)`` on blocks of frames of ``positions`` (..., n, 3), concatenated: the (block,
        S, 3) temporaries stay small on long sequences (a loop over blocks of frames, not frames)."""
        positions = np.asarray(positions)
        if positions.ndim == 2:
            return compute(positions[None])[0]
        lead = positions.shape[:-2]
        frames = positions.reshape(-1, *positions.shape[-2:])
        blocks = [compute(frames[i:i + FRAME_BLOCK]) for i in range(0, len(frames), FRAME_BLOCK)]
        out = np.concatenate(blocks) if blocks else compute(frames)
        return out.reshape(*lead, *out.shape[1:])

    def lengths(self, positions: np.ndarray) -> np.ndarray:
        """(..., C) length of each contour."""
        def compute(block):
            p1, p2 = self.points(block)
            return self._sums(np.linalg.norm(p2 - p1, axis=-1)[..., None])[..., 0]
        return self._per_frame(positions, compute)

    def barycenters(self, positions: np.ndarray) -> np.ndarray:
        """(..., C, 3) barycenter of each contour as a curve (segments weighted by length).

        A contour of zero length (a single point) gives the mean of its points.
        """
        count = np.bincount(self.segment_contour, minlength=self.n_contours)

        def compute(block):
            p1, p2 = self.points(block)
            seg = np.linalg.norm(p2 - p1, axis=-1)[..., None]
            mid = 0.5 * (p1 + p2)
            num = self._sums(seg * mid)
            den = self._sums(seg)
            plain = self._sums(mid) / np.maximum(count, 1)[:, None]
            return np.where(den > 1e-300, num / np.maximum(den, 1e-300), plain)
        return self._per_frame(positions, compute)

    def mean(self, positions: np.ndarray, values: np.ndarray) -> np.ndarray:
        """(C,) length-weighted mean over each contour of a per-vertex field ``values`` (n,)."""
        p1, p2 = self.points(positions)
        seg = np.linalg.norm(p2 - p1, axis=-1)
        v1 = (1 - self.t1) * values[self.a1] + self.t1 * values[self.b1]
        v2 = (1 - self.t2) * values[self.a2] + self.t2 * values[self.b2]
        v = 0.5 * (v1 + v2)
        num = np.bincount(self.segment_contour, seg * v, minlength=self.n_contours)
        den = np.bincount(self.segment_contour, seg, minlength=self.n_contours)
        cnt = np.bincount(self.segment_contour, minlength=self.n_contours)
        plain = np.bincount(self.segment_contour, v, minlength=self.n_contours) / np.maximum(cnt, 1)
        return np.where(den > 0, num / np.where(den > 0, den, 1), plain)

    def subset(self, contours: np.ndarray) -> "ContourSet":
        """The contours listed in ``contours``, renumbered 0..len(contours)-1 in that order."""
        contours = np.asarray(contours, dtype=np.int64)
        remap = np.full(self.n_contours, -1, dtype=np.int64)
        remap[contours] = np.arange(len(contours))
        keep = remap[self.segment_contour] >= 0
        return ContourSet(remap[self.segment_contour[keep]], self.a1[keep], self.b1[keep],
                          self.t1[keep], self.a2[keep], self.b2[keep], self.t2[keep], len(contours))


@dataclass
class ReebGraph:
    """The Reeb graph of f, with its contours.

    Attributes
    ----------
    node_vertex : (N,) int64, the critical vertex of each node
    node_kind : (N,) str, "minimum", "saddle" or "maximum"
    node_f : (N,) float64
    arcs : (A, 2) int64, [lower node, upper node] of each arc
    vertex_arc : (n,) int64, the arc whose part of the surface holds each vertex (-1: unreferenced)
    contour_f : (C,) float64, the level of each contour
    contour_arc : (C,) int64, the arc of each contour (-1: on a part removed by simplification)
    contours : ContourSet, the segments of the contours along the arcs
    node_contours : ContourSet, contour n is the critical contour of node n (the union of the contours
        just below its vertex that close on it); empty for minima and maxima of f
    n_components : int, connected pieces of the mesh
    """

    node_vertex: np.ndarray
    node_kind: np.ndarray
    node_f: np.ndarray
    arcs: np.ndarray
    vertex_arc: np.ndarray
    contour_f: np.ndarray
    contour_arc: np.ndarray
    contours: ContourSet
    node_contours: ContourSet
    n_components: int = 1
    simplified: dict = field(default_factory=dict)

    @property
    def n_cycles(self) -> int:
        """Independent cycles: arcs - nodes + connected components of the graph."""
        n_nodes = len(self.node_vertex)
        if n_nodes == 0:
            return 0
        graph = sp.coo_matrix((np.ones(len(self.arcs)), (self.arcs[:, 0], self.arcs[:, 1])),
                              shape=(n_nodes, n_nodes))
        n_pieces = connected_components(graph, directed=False)[0]
        return int(len(self.arcs) - n_nodes + n_pieces)

    def arc_contours(self, arc: int) -> np.ndarray:
        """Contours of ``arc`` in increasing order of f."""
        ids = np.flatnonzero(self.contour_arc == arc)
        return ids[np.argsort(self.contour_f[ids], kind="stable")]

    def counts(self) -> dict:
        kinds = list(self.node_kind)
        return {"minima": kinds.count(MIN), "saddles": kinds.count(SADDLE),
                "maxima": kinds.count(MAX), "arcs": int(len(self.arcs)), "cycles": self.n_cycles}


def _ranks(f: np.ndarray) -> np.ndarray:
    order = np.argsort(f, kind="stable")
    rank = np.empty(len(f), dtype=np.int64)
    rank[order] = np.arange(len(f))
    return rank


def _link_components(faces: np.ndarray, rank: np.ndarray, edges: np.ndarray,
                     face_edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per vertex: components of the lower link, of the upper link, and whether it is referenced."""
    n = len(rank)
    lower_end = np.where(rank[edges[:, 0]] < rank[edges[:, 1]], edges[:, 0], edges[:, 1])
    upper_end = edges[:, 0] + edges[:, 1] - lower_end
    n_lower = np.bincount(upper_end, minlength=n)
    n_upper = np.bincount(lower_end, minlength=n)
    by_rank = np.take_along_axis(faces, np.argsort(rank[faces], axis=1), axis=1)
    lower_link_edges = np.bincount(by_rank[:, 2], minlength=n)
    upper_link_edges = np.bincount(by_rank[:, 0], minlength=n)
    faces_per_edge = np.bincount(face_edges.ravel(), minlength=len(edges))
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[edges[faces_per_edge == 1].ravel()] = True
    lower = n_lower - lower_link_edges
    upper = n_upper - upper_link_edges
    closed = ~on_boundary
    lower[closed & (n_upper == 0)] = 1  # an interior maximum: the whole link (a cycle) is lower
    upper[closed & (n_lower == 0)] = 1
    referenced = np.zeros(n, dtype=bool)
    referenced[faces.ravel()] = True
    return lower, upper, referenced


def critical_points(faces: np.ndarray, f: np.ndarray) -> dict:
    """Critical vertices of the PL function ``f`` (ties broken by index).

    Returns a dict of int64 arrays: ``minima``, ``maxima``, ``saddles`` (interior vertices whose lower
    link has two or more pieces), ``saddle_multiplicity`` (pieces - 1: a monkey saddle counts twice) and
    ``boundary`` (other critical vertices on the mesh boundary). On a closed surface of genus g,
    len(minima) - saddle_multiplicity.sum() + len(maxima) = 2 - 2g.
    """
    faces = np.asarray(faces, dtype=np.int64)
    edges, face_edges = mesh_edges(faces)
    rank = _ranks(np.asarray(f, dtype=np.float64))
    lower, upper, referenced = _link_components(faces, rank, edges, face_edges)
    faces_per_edge = np.bincount(face_edges.ravel(), minlength=len(edges))
    on_boundary = np.zeros(len(f), dtype=bool)
    on_boundary[edges[faces_per_edge == 1].ravel()] = True
    interior = referenced & ~on_boundary
    minima = np.flatnonzero(referenced & (lower == 0))
    maxima = np.flatnonzero(referenced & (upper == 0))
    saddle = interior & (lower >= 2)
    other = referenced & on_boundary & ((lower != 1) | (upper != 1)) & (lower > 0) & (upper > 0)
    return {"minima": minima, "maxima": maxima, "saddles": np.flatnonzero(saddle),
            "saddle_multiplicity": (lower[saddle] - 1).astype(np.int64),
            "boundary": np.flatnonzero(other)}


def _segments(by_rank: np.ndarray, rank: np.ndarray, f: np.ndarray, tri: np.ndarray,
              position: np.ndarray, value: np.ndarray, contour: np.ndarray, n_contours: int) -> ContourSet:
    """Segments of level sets across triangles ``tri``: the level sits at ``position`` in rank space
    (vertices of higher rank are above it) and at ``value`` in f."""
    lo, mid, hi = by_rank[tri, 0], by_rank[tri, 1], by_rank[tri, 2]
    mid_above = rank[mid] > position
    a2 = np.where(mid_above, lo, mid)
    b2 = np.where(mid_above, mid, hi)

    def param(a, b):
        span = f[b] - f[a]
        safe = np.where(span > 0, span, 1.0)
        return np.where(span > 0, np.clip((value - f[a]) / safe, 0.0, 1.0), 0.5)

    return ContourSet(contour.astype(np.int64), lo, hi, param(lo, hi), a2, b2, param(a2, b2), n_contours)


def _union(n: int, pairs_a: np.ndarray, pairs_b: np.ndarray) -> np.ndarray:
    graph = sp.coo_matrix((np.ones(len(pairs_a), dtype=np.int8), (pairs_a, pairs_b)), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def reeb_graph(faces: np.ndarray, f: np.ndarray, levels: np.ndarray | None = None,
               persistence: float = 0.0, fold_maxima: bool = False) -> ReebGraph:
    """The Reeb graph of the PL function ``f`` on a triangle mesh, and contours along its arcs.

    Parameters
    ----------
    faces : (m, 3) int
    f : (n,) float, one value per vertex
    levels : (L,) float, optional
        Values of f at which to extract contours along the arcs (every connected component of every
        level set); levels outside the range of f are ignored.
    persistence : float or (n,) float
        Leaf arcs and loops whose extent in f is below this are folded into their neighbours (0 keeps
        the exact Reeb graph of f). Per vertex, the threshold of an arc is that of its lower node: each
        connected piece of a mesh can have its own.
    fold_maxima : bool
        Also fold every leaf arc that ends at a maximum of f, whatever its length (for f a distance to
        the tips of the shape, maxima are not parts of it).

    Returns
    -------
    ReebGraph
    """
    faces = np.asarray(faces, dtype=np.int64)
    f = np.asarray(f, dtype=np.float64)
    n = len(f)
    m = len(faces)
    edges, face_edges = mesh_edges(faces)
    rank = _ranks(f)
    f_sorted = f[np.argsort(rank)]
    lower, upper, referenced = _link_components(faces, rank, edges, face_edges)
    candidate = referenced & ((lower != 1) | (upper != 1))
    crit_vertices = np.flatnonzero(candidate)
    crit_vertices = crit_vertices[np.argsort(rank[crit_vertices])]

    # --- levels in rank space: critical ranks (integers) and contour levels (half-integers) ---
    if levels is None:
        levels = np.zeros(0)
    levels = np.unique(np.asarray(levels, dtype=np.float64))
    levels = levels[(levels > f_sorted[0]) & (levels < f_sorted[-1])]
    sample_pos = np.searchsorted(f_sorted, levels, side="left") - 0.5
    sample_pos, first = np.unique(sample_pos, return_index=True)
    levels = levels[first]
    lev_pos = np.concatenate([rank[crit_vertices].astype(np.float64), sample_pos])
    lev_value = np.concatenate([f[crit_vertices], levels])
    lev_vertex = np.concatenate([crit_vertices, np.full(len(levels), -1, dtype=np.int64)])
    order = np.argsort(lev_pos, kind="stable")
    lev_pos, lev_value, lev_vertex = lev_pos[order], lev_value[order], lev_vertex[order]
    n_levels = len(lev_pos)
    level_of_vertex = np.full(n, -1, dtype=np.int64)
    level_of_vertex[lev_vertex[lev_vertex >= 0]] = np.flatnonzero(lev_vertex >= 0)

    # --- cells: (triangle, interval) pieces; interval k lies between levels k-1 and k ---
    by_rank = np.take_along_axis(faces, np.argsort(rank[faces], axis=1), axis=1)
    tri_lo_rank = rank[by_rank[:, 0]]
    tri_hi_rank = rank[by_rank[:, 2]]
    tri_first = np.searchsorted(lev_pos, tri_lo_rank, side="right")
    tri_last = np.searchsorted(lev_pos, tri_hi_rank, side="left")
    tri_count = tri_last - tri_first + 1
    cell_start = np.concatenate([[0], np.cumsum(tri_count)[:-1]])
    n_cells = int(tri_count.sum())
    cell_tri = np.repeat(np.arange(m), tri_count)
    cell_interval = tri_first[cell_tri] + (np.arange(n_cells) - cell_start[cell_tri])

    def cell_of(tri, interval):
        return cell_start[tri] + interval - tri_first[tri]

    # --- glue cells of one interval across shared edges ---
    side_edge = face_edges.ravel()
    side_tri = np.repeat(np.arange(m), 3)
    by_edge = np.argsort(side_edge, kind="stable")
    same = side_edge[by_edge[1:]] == side_edge[by_edge[:-1]]
    t_a = side_tri[by_edge[:-1]][same]
    t_b = side_tri[by_edge[1:]][same]
    e = side_edge[by_edge[1:]][same]
    e_lo = np.minimum(rank[edges[e, 0]], rank[edges[e, 1]])
    e_hi = np.maximum(rank[edges[e, 0]], rank[edges[e, 1]])
    e_first = np.searchsorted(lev_pos, e_lo, side="right")
    e_count = np.searchsorted(lev_pos, e_hi, side="left") - e_first + 1
    rep = np.repeat(np.arange(len(e)), e_count)
    interval = e_first[rep] + (np.arange(len(rep)) - np.repeat(np.cumsum(e_count) - e_count, e_count))
    cyl = _union(n_cells, cell_of(t_a[rep], interval), cell_of(t_b[rep], interval))
    n_cyl = int(cyl.max()) + 1 if n_cells else 0

    # --- which cylinders touch each critical vertex, from below and from above ---
    corner_tri = np.repeat(np.arange(m), 3)
    corner_vertex = faces.ravel()
    crit_corner = candidate[corner_vertex]
    c_tri, c_vertex = corner_tri[crit_corner], corner_vertex[crit_corner]
    c_level = level_of_vertex[c_vertex]
    below = rank[c_vertex] > tri_lo_rank[c_tri]
    above = rank[c_vertex] < tri_hi_rank[c_tri]
    cyl_top_vertex = np.full(n_cyl, -1, dtype=np.int64)      # critical vertex a cylinder closes on
    cyl_bottom_vertex = np.full(n_cyl, -1, dtype=np.int64)   # critical vertex a cylinder starts from
    cyl_top_vertex[cyl[cell_of(c_tri[below], c_level[below])]] = c_vertex[below]
    cyl_bottom_vertex[cyl[cell_of(c_tri[above], c_level[above] + 1)]] = c_vertex[above]

    # --- chain cylinders through levels that are not their critical contour: the arcs ---
    spanning = np.flatnonzero(cell_interval < tri_last[cell_tri])  # cells whose triangle goes on up
    k = cell_interval[spanning]
    glue = (lev_vertex[k] < 0) | (cyl_top_vertex[cyl[spanning]] != lev_vertex[k])
    lower_cells = spanning[glue]
    prearc_of_cyl = _union(n_cyl, cyl[lower_cells], cyl[lower_cells + 1])
    n_prearcs = int(prearc_of_cyl.max()) + 1 if n_cyl else 0
    prearc_up = np.full(n_prearcs, -1, dtype=np.int64)
    prearc_down = np.full(n_prearcs, -1, dtype=np.int64)
    has_top = cyl_top_vertex >= 0
    prearc_up[prearc_of_cyl[has_top]] = cyl_top_vertex[has_top]
    has_bottom = cyl_bottom_vertex >= 0
    prearc_down[prearc_of_cyl[has_bottom]] = cyl_bottom_vertex[has_bottom]
    if (prearc_up < 0).any() or (prearc_down < 0).any():  # pragma: no cover - an internal invariant
        raise RuntimeError("Reeb graph: an arc has no end node; the mesh may be non-manifold")

    # --- the graph: merge through candidates with one arc below and one above ---
    graph = _Graph(f, rank)
    for p in range(n_prearcs):
        graph.add_arc(p, int(prearc_down[p]), int(prearc_up[p]))
    graph.remove_regular_nodes()
    persistence = np.asarray(persistence, dtype=np.float64)
    removed = graph.simplify(persistence, upper == 0) if fold_maxima or np.any(persistence > 0) else \
        {"leaves": 0, "loops": 0}

    nodes = graph.node_list()
    node_index = {v: i for i, v in enumerate(nodes)}
    final_arcs = graph.arc_list()
    arc_index = {a: i for i, a in enumerate(final_arcs)}
    prearc_arc = np.array([arc_index.get(graph.find(p), -1) for p in range(n_prearcs)], dtype=np.int64)
    prearc_live = np.array([graph.live(p) for p in range(n_prearcs)], dtype=bool)
    arcs = np.array([[node_index[graph.down[a]], node_index[graph.up[a]]] for a in final_arcs],
                    dtype=np.int64).reshape(-1, 2)
    node_vertex = np.array(nodes, dtype=np.int64)
    # A node's kind is that of its vertex in f (a saddle whose branches were folded stays a saddle).
    node_kind = np.where(lower[node_vertex] == 0, MIN,
                         np.where(upper[node_vertex] == 0, MAX, SADDLE)).astype(str)

    # --- every vertex's arc: the cell of one of its triangles in the interval that holds it ---
    first_corner = np.full(n, -1, dtype=np.int64)
    first_corner[corner_vertex[::-1]] = np.arange(3 * m)[::-1]
    vertex_arc = np.full(n, -1, dtype=np.int64)
    ref = np.flatnonzero(first_corner >= 0)
    v_tri = corner_tri[first_corner[ref]]
    v_interval = np.searchsorted(lev_pos, rank[ref], side="left")
    is_level = level_of_vertex[ref] >= 0
    goes_up = rank[ref] < tri_hi_rank[v_tri]
    v_interval = np.where(is_level & goes_up, v_interval + 1, v_interval)
    vertex_arc[ref] = prearc_arc[prearc_of_cyl[cyl[cell_of(v_tri, v_interval)]]]

    # --- contours at the requested levels: one per cylinder whose top is such a level ---
    top_level = np.full(n_cyl, -1, dtype=np.int64)
    top_level[cyl[spanning]] = k
    contour_cyl = np.flatnonzero((top_level >= 0) & (lev_vertex[np.maximum(top_level, 0)] < 0))
    cyl_contour = np.full(n_cyl, -1, dtype=np.int64)
    cyl_contour[contour_cyl] = np.arange(len(contour_cyl))
    seg_cells = spanning[cyl_contour[cyl[spanning]] >= 0]
    seg_level = cell_interval[seg_cells]
    contours = _segments(by_rank, rank, f, cell_tri[seg_cells], lev_pos[seg_level],
                         lev_value[seg_level], cyl_contour[cyl[seg_cells]], len(contour_cyl))
    contour_f = lev_value[top_level[contour_cyl]]
    contour_prearc = prearc_of_cyl[contour_cyl]
    contour_arc = np.where(prearc_live[contour_prearc], prearc_arc[contour_prearc], -1)

    # --- critical contours of the saddle nodes: the contours that close on the vertex from below ---
    node_of_vertex = np.full(n, -1, dtype=np.int64)
    node_of_vertex[node_vertex] = np.arange(len(node_vertex))
    is_saddle_node = np.zeros(n, dtype=bool)
    is_saddle_node[node_vertex[node_kind == SADDLE]] = True
    cell_top = cyl_top_vertex[cyl]
    closes = (cell_top >= 0) & is_saddle_node[np.maximum(cell_top, 0)]
    closes &= tri_hi_rank[cell_tri] >= rank[np.maximum(cell_top, 0)]
    cc = np.flatnonzero(closes)
    node_contours = _segments(by_rank, rank, f, cell_tri[cc], rank[cell_top[cc]] - 0.5,
                              f[cell_top[cc]], node_of_vertex[cell_top[cc]], len(node_vertex))

    n_components = connected_components(
        sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)),
        directed=False)[1][referenced]
    n_components = len(np.unique(n_components))
    return ReebGraph(node_vertex, node_kind, f[node_vertex], arcs, vertex_arc, contour_f, contour_arc,
                     contours, node_contours, n_components, removed)


class _Graph:
    """The small Reeb graph while it is merged and simplified (a union-find over arcs)."""

    def __init__(self, f: np.ndarray, rank: np.ndarray):
        self.f = f
        self.rank = rank
        self.parent: dict[int, int] = {}
        self.down: dict[int, int] = {}
        self.up: dict[int, int] = {}
        self.dropped: set[int] = set()  # arcs folded away: their contours are not kept
        self.node_up: dict[int, set] = {}
        self.node_down: dict[int, set] = {}

    def find(self, a: int) -> int:
        root = a
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[a] != root:
            self.parent[a], a = root, self.parent[a]
        return root

    def live(self, a: int) -> bool:
        return a not in self.dropped

    def add_arc(self, a: int, down: int, up: int) -> None:
        self.parent[a] = a
        self.down[a] = down
        self.up[a] = up
        self.node_up.setdefault(down, set()).add(a)
        self.node_down.setdefault(up, set()).add(a)
        self.node_up.setdefault(up, set())
        self.node_down.setdefault(down, set())

    def _detach(self, a: int) -> None:
        self.node_up[self.down[a]].discard(a)
        self.node_down[self.up[a]].discard(a)

    def _merge_chain(self, lower: int, upper: int) -> None:
        """Join arc ``lower`` (ending at a node) with arc ``upper`` (starting there)."""
        node = self.up[lower]
        self._detach(lower)
        self._detach(upper)
        self.parent[upper] = lower
        self.up[lower] = self.up[upper]
        self.node_down[self.up[lower]].add(lower)
        self.node_up[self.down[lower]].add(lower)
        self._drop_node(node)

    def _drop_node(self, node: int) -> None:
        if not self.node_up.get(node) and not self.node_down.get(node):
            self.node_up.pop(node, None)
            self.node_down.pop(node, None)

    def remove_regular_nodes(self, nodes=None) -> None:
        todo = list(self.node_up) if nodes is None else list(nodes)
        for node in todo:
            ups, downs = self.node_up.get(node), self.node_down.get(node)
            if ups is not None and len(ups) == 1 and len(downs) == 1:
                (up,), (down,) = ups, downs
                if up != down:
                    self._merge_chain(down, up)

    def node_list(self) -> list[int]:
        nodes = [v for v in self.node_up if self.node_up[v] or self.node_down[v]]
        return sorted(nodes, key=lambda v: self.rank[v])

    def arc_list(self) -> list[int]:
        return sorted(a for a in self.parent if self.parent[a] == a)

    def extent(self, a: int) -> float:
        return float(self.f[self.up[a]] - self.f[self.down[a]])

    def simplify(self, threshold, is_maximum: np.ndarray | None = None) -> dict:
        """Fold leaf arcs and double arcs shorter than ``threshold`` in f (a float, or per vertex: the
        value at an arc's lower node), shortest first.

        Leaves that end at a vertex of ``is_maximum`` are folded whatever their length: with f the
        distance to the feature points, every tip is a minimum, and a maximum is where fronts from
        several tips die out on a body, not a part of the shape.
        """
        removed = {"leaves": 0, "loops": 0}
        threshold = np.asarray(threshold, dtype=np.float64)
        per_vertex = threshold.ndim > 0
        if not per_vertex:
            threshold = float(threshold)
        while True:
            best, best_kind, best_key = None, None, (np.inf, np.inf)
            for a in self.arc_list():
                down, up = self.down[a], self.up[a]
                ext = self.extent(a)
                limit = float(threshold[down]) if per_vertex else threshold
                min_leaf = not self.node_down[down] and len(self.node_up[down]) == 1 \
                    and len(self.node_down[up]) + len(self.node_up[up]) >= 2
                max_leaf = not self.node_up[up] and len(self.node_down[up]) == 1 \
                    and len(self.node_down[down]) + len(self.node_up[down]) >= 2
                if max_leaf and is_maximum is not None and is_maximum[up]:
                    key = (0, ext)
                elif (min_leaf or max_leaf) and ext < limit:
                    key = (1, ext)
                else:
                    key = None
                if key is not None and key < best_key:
                    best, best_kind, best_key = a, "leaf", key
                    continue
                if ext < limit and (1, ext) < best_key and \
                        any(b != a and self.up[b] == up for b in self.node_up[down]):
                    best, best_kind, best_key = a, "loop", (1, ext)
            if best is None:
                return removed
            down, up = self.down[best], self.up[best]
            self.dropped |= {p for p in self.parent if self.find(p) == best}
            if best_kind == "leaf":
                # The leaf's part of the surface joins an arc on the far side of its saddle.
                saddle = up if not self.node_down[down] and len(self.node_up[down]) == 1 else down
                tip = down if saddle == up else up
                self._detach(best)
                far_side = self.node_up[saddle] if saddle == up else self.node_down[saddle]
                same_side = self.node_down[saddle] if saddle == up else self.node_up[saddle]
                self.parent[best] = min(far_side) if far_side else min(same_side)
                self.node_up.pop(tip, None)
                self.node_down.pop(tip, None)
                removed["leaves"] += 1
                self.remove_regular_nodes([saddle])
            else:
                twin = next(b for b in self.node_up[down] if b != best and self.up[b] == up)
                self._detach(best)
                self.parent[best] = twin
                removed["loops"] += 1
                self.remove_regular_nodes([down, up])
