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

from .geometry import ContourSet, components, level_segments
from .surface import Surface

__all__ = ["ReebGraph", "reeb_graph", "critical_points", "contour_levels", "ContourSet"]

MIN, SADDLE, MAX = "minimum", "saddle", "maximum"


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
    simplified : dict, leaves and loops folded away
    spacing : float, the spacing in f of the contour levels (0: levels given one by one)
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
    spacing: float = 0.0

    @property
    def n_cycles(self) -> int:
        """Independent cycles: arcs - nodes + connected components of the graph."""
        n_nodes = len(self.node_vertex)
        if n_nodes == 0:
            return 0
        n_pieces = components(self.arcs, n_nodes)[0]
        return int(len(self.arcs) - n_nodes + n_pieces)

    def arc_contours(self, arc: int) -> np.ndarray:
        """Contours of ``arc`` in increasing order of f (equal levels in index order)."""
        order, arc_of = self._contours_by_arc()
        begin, end = np.searchsorted(arc_of, (arc, arc + 1))
        return order[begin:end].copy()

    def _contours_by_arc(self):
        """``(order (C,), arc (C,))``: the contours sorted by arc, then f, then index (each arc's a run;
        lexsort is stable), and their arcs in that order; sorted once for the arrays the graph holds
        (the articulation tests ask for some arc's contours a thousand times an extraction)."""
        held = self.__dict__.get("_by_arc")
        if held is None or held[0] is not self.contour_arc or held[1] is not self.contour_f:
            order = np.lexsort((self.contour_f, self.contour_arc))
            held = (self.contour_arc, self.contour_f, order, self.contour_arc[order])
            self.__dict__["_by_arc"] = held
        return held[2], held[3]

    def counts(self) -> dict:
        kinds = list(self.node_kind)
        return {"minima": kinds.count(MIN), "saddles": kinds.count(SADDLE),
                "maxima": kinds.count(MAX), "arcs": int(len(self.arcs)), "cycles": self.n_cycles}


def _ranks(f: np.ndarray) -> np.ndarray:
    order = np.argsort(f, kind="stable")
    rank = np.empty(len(f), dtype=np.int64)
    rank[order] = np.arange(len(f))
    return rank


def _link_components(surface: Surface, rank: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex: components of the lower link and of the upper link."""
    faces, edges = surface.faces, surface.edges
    n = len(rank)
    lower_end = np.where(rank[edges[:, 0]] < rank[edges[:, 1]], edges[:, 0], edges[:, 1])
    upper_end = edges[:, 0] + edges[:, 1] - lower_end
    n_lower = np.bincount(upper_end, minlength=n)
    n_upper = np.bincount(lower_end, minlength=n)
    by_rank = np.take_along_axis(faces, np.argsort(rank[faces], axis=1), axis=1)
    lower_link_edges = np.bincount(by_rank[:, 2], minlength=n)
    upper_link_edges = np.bincount(by_rank[:, 0], minlength=n)
    lower = n_lower - lower_link_edges
    upper = n_upper - upper_link_edges
    closed = ~surface.on_boundary
    lower[closed & (n_upper == 0)] = 1  # an interior maximum: the whole link (a cycle) is lower
    upper[closed & (n_lower == 0)] = 1
    return lower, upper


def critical_points(mesh, f: np.ndarray) -> dict:
    """Critical vertices of the PL function ``f`` (ties broken by index).

    Parameters
    ----------
    mesh : Surface, or (m, 3) int faces
    f : (n,) float

    Returns a dict of int64 arrays: ``minima``, ``maxima``, ``saddles`` (interior vertices whose lower
    link has two or more pieces), ``saddle_multiplicity`` (pieces - 1: a monkey saddle counts twice) and
    ``boundary`` (other critical vertices on the mesh boundary). On a closed surface of genus g,
    len(minima) - saddle_multiplicity.sum() + len(maxima) = 2 - 2g.
    """
    surface = Surface.of(mesh, len(f))
    rank = _ranks(np.asarray(f, dtype=np.float64))
    lower, upper = _link_components(surface, rank)
    referenced = np.zeros(len(rank), dtype=bool)
    referenced[surface.faces.ravel()] = True
    on_boundary = np.zeros(len(rank), dtype=bool)
    on_boundary[surface.boundary_edges.ravel()] = True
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
    corners = by_rank[tri]
    return level_segments(corners, f, value, rank[corners[:, 1]] > position, contour, n_contours)


def _union(n: int, pairs_a: np.ndarray, pairs_b: np.ndarray) -> np.ndarray:
    return components(np.stack([pairs_a, pairs_b], axis=1), n)[1]


@dataclass
class _Levels:
    """The levels that cut f, in rank space: critical ranks (integers) and contour levels (half-integers),
    in increasing order."""

    pos: np.ndarray       # (L,) float64 position in rank space
    value: np.ndarray     # (L,) float64 value in f
    vertex: np.ndarray    # (L,) int64 critical vertex of the level (-1: a contour level)
    of_vertex: np.ndarray  # (n,) int64 level of every critical vertex (-1: none)


def _levels(f: np.ndarray, rank: np.ndarray, crit_vertices: np.ndarray, levels) -> _Levels:
    """The critical levels and the contour levels ``levels`` inside the range of f, one per gap between
    consecutive values of f (the first level of each gap)."""
    f_sorted = f[np.argsort(rank)]
    levels = np.unique(np.asarray(levels, dtype=np.float64))
    levels = levels[(levels > f_sorted[0]) & (levels < f_sorted[-1])]
    sample_pos = np.searchsorted(f_sorted, levels, side="left") - 0.5
    sample_pos, first = np.unique(sample_pos, return_index=True)
    levels = levels[first]
    pos = np.concatenate([rank[crit_vertices].astype(np.float64), sample_pos])
    value = np.concatenate([f[crit_vertices], levels])
    vertex = np.concatenate([crit_vertices, np.full(len(levels), -1, dtype=np.int64)])
    order = np.argsort(pos, kind="stable")
    pos, value, vertex = pos[order], value[order], vertex[order]
    of_vertex = np.full(len(f), -1, dtype=np.int64)
    of_vertex[vertex[vertex >= 0]] = np.flatnonzero(vertex >= 0)
    return _Levels(pos, value, vertex, of_vertex)


@dataclass
class _Cells:
    """The (triangle, interval) pieces of the surface; interval k lies between levels k-1 and k."""

    by_rank: np.ndarray    # (m, 3) corners of every triangle by increasing rank
    lo_rank: np.ndarray    # (m,) rank of every triangle's lowest and highest corner
    hi_rank: np.ndarray
    first: np.ndarray      # (m,) first and last interval of every triangle
    last: np.ndarray
    start: np.ndarray      # (m,) first cell of every triangle
    tri: np.ndarray        # (K,) triangle and interval of every cell
    interval: np.ndarray

    def of(self, tri, interval):
        return self.start[tri] + interval - self.first[tri]


def _cells(faces: np.ndarray, rank: np.ndarray, lev_pos: np.ndarray) -> _Cells:
    by_rank = np.take_along_axis(faces, np.argsort(rank[faces], axis=1), axis=1)
    lo_rank = rank[by_rank[:, 0]]
    hi_rank = rank[by_rank[:, 2]]
    first = np.searchsorted(lev_pos, lo_rank, side="right")
    last = np.searchsorted(lev_pos, hi_rank, side="left")
    count = last - first + 1
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    n_cells = int(count.sum())
    tri = np.repeat(np.arange(len(faces)), count)
    interval = first[tri] + (np.arange(n_cells) - start[tri])
    return _Cells(by_rank, lo_rank, hi_rank, first, last, start, tri, interval)


def _cylinders(surface: Surface, rank: np.ndarray, lev_pos: np.ndarray, cells: _Cells) -> np.ndarray:
    """(K,) cylinder of every cell: cells of one interval glued across the edges they share."""
    edges, side_edge = surface.edges, surface.face_edges.ravel()
    side_tri = np.repeat(np.arange(surface.n_faces), 3)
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
    return _union(len(cells.tri), cells.of(t_a[rep], interval), cells.of(t_b[rep], interval))


def _cylinder_ends(faces, candidate, rank, levels: _Levels, cells: _Cells, cyl, n_cyl):
    """The critical vertex that every cylinder closes on (top) and starts from (bottom), -1: none."""
    corner_tri = np.repeat(np.arange(len(faces)), 3)
    corner_vertex = faces.ravel()
    crit_corner = candidate[corner_vertex]
    c_tri, c_vertex = corner_tri[crit_corner], corner_vertex[crit_corner]
    c_level = levels.of_vertex[c_vertex]
    below = rank[c_vertex] > cells.lo_rank[c_tri]
    above = rank[c_vertex] < cells.hi_rank[c_tri]
    top = np.full(n_cyl, -1, dtype=np.int64)
    bottom = np.full(n_cyl, -1, dtype=np.int64)
    top[cyl[cells.of(c_tri[below], c_level[below])]] = c_vertex[below]
    bottom[cyl[cells.of(c_tri[above], c_level[above] + 1)]] = c_vertex[above]
    return top, bottom


@dataclass
class _Prearcs:
    """Chains of cylinders through levels that are not their critical contour."""

    of_cyl: np.ndarray     # (Y,) prearc of every cylinder
    down: np.ndarray       # (P,) critical vertex at the bottom and the top of every prearc
    up: np.ndarray
    spanning: np.ndarray   # cells whose triangle goes on up past their interval's top level
    top_level: np.ndarray  # (len(spanning),) that level


def _prearcs(levels: _Levels, cells: _Cells, cyl, cyl_top, cyl_bottom) -> _Prearcs:
    n_cyl = len(cyl_top)
    spanning = np.flatnonzero(cells.interval < cells.last[cells.tri])
    k = cells.interval[spanning]
    glue = (levels.vertex[k] < 0) | (cyl_top[cyl[spanning]] != levels.vertex[k])
    lower_cells = spanning[glue]
    of_cyl = _union(n_cyl, cyl[lower_cells], cyl[lower_cells + 1])
    n_prearcs = int(of_cyl.max()) + 1 if n_cyl else 0
    up = np.full(n_prearcs, -1, dtype=np.int64)
    down = np.full(n_prearcs, -1, dtype=np.int64)
    up[of_cyl[cyl_top >= 0]] = cyl_top[cyl_top >= 0]
    down[of_cyl[cyl_bottom >= 0]] = cyl_bottom[cyl_bottom >= 0]
    if (up < 0).any() or (down < 0).any():  # pragma: no cover - an internal invariant
        raise RuntimeError("Reeb graph: an arc has no end node; the mesh may be non-manifold")
    return _Prearcs(of_cyl, down, up, spanning, k)


def _vertex_arcs(faces, rank, levels: _Levels, cells: _Cells, cyl, prearc_of_cyl, prearc_arc):
    """(n,) the arc of every vertex: the cell of one of its triangles in the interval that holds it."""
    n, m = len(rank), len(faces)
    corner_tri = np.repeat(np.arange(m), 3)
    first_corner = np.full(n, -1, dtype=np.int64)
    first_corner[faces.ravel()[::-1]] = np.arange(3 * m)[::-1]
    vertex_arc = np.full(n, -1, dtype=np.int64)
    ref = np.flatnonzero(first_corner >= 0)
    v_tri = corner_tri[first_corner[ref]]
    v_interval = np.searchsorted(levels.pos, rank[ref], side="left")
    is_level = levels.of_vertex[ref] >= 0
    goes_up = rank[ref] < cells.hi_rank[v_tri]
    v_interval = np.where(is_level & goes_up, v_interval + 1, v_interval)
    vertex_arc[ref] = prearc_arc[prearc_of_cyl[cyl[cells.of(v_tri, v_interval)]]]
    return vertex_arc


def _arc_contours(f, rank, levels: _Levels, cells: _Cells, cyl, pre: _Prearcs, prearc_arc, prearc_live):
    """Contours at the requested levels, one per cylinder whose top is such a level: (contours,
    contour_f, contour_arc)."""
    n_cyl = int(cyl.max()) + 1 if len(cyl) else 0
    top_level = np.full(n_cyl, -1, dtype=np.int64)
    top_level[cyl[pre.spanning]] = pre.top_level
    contour_cyl = np.flatnonzero((top_level >= 0) & (levels.vertex[np.maximum(top_level, 0)] < 0))
    cyl_contour = np.full(n_cyl, -1, dtype=np.int64)
    cyl_contour[contour_cyl] = np.arange(len(contour_cyl))
    seg_cells = pre.spanning[cyl_contour[cyl[pre.spanning]] >= 0]
    seg_level = cells.interval[seg_cells]
    contours = _segments(cells.by_rank, rank, f, cells.tri[seg_cells], levels.pos[seg_level],
                         levels.value[seg_level], cyl_contour[cyl[seg_cells]], len(contour_cyl))
    contour_f = levels.value[top_level[contour_cyl]]
    contour_prearc = pre.of_cyl[contour_cyl]
    contour_arc = np.where(prearc_live[contour_prearc], prearc_arc[contour_prearc], -1)
    return contours, contour_f, contour_arc


def _node_contours(f, rank, cells: _Cells, cyl, cyl_top, node_vertex, node_kind) -> ContourSet:
    """Critical contours of the saddle nodes: the contours that close on the vertex from below."""
    n = len(rank)
    node_of_vertex = np.full(n, -1, dtype=np.int64)
    node_of_vertex[node_vertex] = np.arange(len(node_vertex))
    is_saddle_node = np.zeros(n, dtype=bool)
    is_saddle_node[node_vertex[node_kind == SADDLE]] = True
    cell_top = cyl_top[cyl]
    closes = (cell_top >= 0) & is_saddle_node[np.maximum(cell_top, 0)]
    closes &= cells.hi_rank[cells.tri] >= rank[np.maximum(cell_top, 0)]
    cc = np.flatnonzero(closes)
    return _segments(cells.by_rank, rank, f, cells.tri[cc], rank[cell_top[cc]] - 0.5,
                     f[cell_top[cc]], node_of_vertex[cell_top[cc]], len(node_vertex))


def _graph_of(f, rank, pre: _Prearcs, upper, persistence, fold_maxima: bool):
    """The small graph of the prearcs, merged through regular candidates and simplified: (graph,
    what was removed, prearc_arc, prearc_live, arcs, node_vertex)."""
    n_prearcs = len(pre.up)
    graph = _Graph(f, rank)
    for p in range(n_prearcs):  # a loop over the prearcs of the (small) graph
        graph.add_arc(p, int(pre.down[p]), int(pre.up[p]))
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
    return removed, prearc_arc, prearc_live, arcs, np.array(nodes, dtype=np.int64)


def contour_levels(f: np.ndarray, spacing: float) -> np.ndarray:
    """(L,) levels ``spacing / 2 + k spacing`` below the largest value of ``f``: the contours the
    pipeline looks for motion boundaries on."""
    return np.arange(spacing * 0.5, float(np.max(f)), spacing)


def reeb_graph(mesh, f: np.ndarray, levels: np.ndarray | None = None, persistence=0.0,
               fold_maxima: bool = True, spacing: float | None = None) -> ReebGraph:
    """The Reeb graph of the PL function ``f`` on a triangle mesh, and contours along its arcs.

    Parameters
    ----------
    mesh : Surface, or (m, 3) int faces
    f : (n,) float, one value per vertex
    levels : (L,) float, optional
        Values of f at which to extract contours along the arcs (every connected component of every
        level set); levels outside the range of f are ignored, and of several levels between the same
        two consecutive values of f only the first is kept.
    persistence : float or (n,) float
        Leaf arcs and loops whose extent in f is below this are folded into their neighbours (0 keeps
        the exact Reeb graph of f). Per vertex, the threshold of an arc is that of its lower node: each
        connected piece of a mesh can have its own.
    fold_maxima : bool
        Also fold every leaf arc that ends at a maximum of f, whatever its length (default, as
        :class:`kinskel.ExtractParams`: for f a distance to the tips of the shape, maxima are not parts
        of it).
    spacing : float, optional
        Instead of ``levels``: contours every ``spacing`` in f (:func:`contour_levels`), recorded as
        :attr:`ReebGraph.spacing`.

    Returns
    -------
    ReebGraph
    """
    f = np.asarray(f, dtype=np.float64)
    surface = Surface.of(mesh, len(f))
    faces = surface.faces
    if spacing is not None:
        levels = contour_levels(f, spacing)
    rank = _ranks(f)
    lower, upper = _link_components(surface, rank)
    referenced = np.zeros(len(f), dtype=bool)
    referenced[faces.ravel()] = True
    candidate = referenced & ((lower != 1) | (upper != 1))
    crit_vertices = np.flatnonzero(candidate)
    crit_vertices = crit_vertices[np.argsort(rank[crit_vertices])]
    lev = _levels(f, rank, crit_vertices, np.zeros(0) if levels is None else levels)
    cells = _cells(faces, rank, lev.pos)
    cyl = _cylinders(surface, rank, lev.pos, cells)
    n_cyl = int(cyl.max()) + 1 if len(cyl) else 0
    cyl_top, cyl_bottom = _cylinder_ends(faces, candidate, rank, lev, cells, cyl, n_cyl)
    pre = _prearcs(lev, cells, cyl, cyl_top, cyl_bottom)
    removed, prearc_arc, prearc_live, arcs, node_vertex = _graph_of(f, rank, pre, upper, persistence,
                                                                     fold_maxima)
    # A node's kind is that of its vertex in f (a saddle whose branches were folded stays a saddle).
    node_kind = np.where(lower[node_vertex] == 0, MIN,
                         np.where(upper[node_vertex] == 0, MAX, SADDLE)).astype(str)
    vertex_arc = _vertex_arcs(faces, rank, lev, cells, cyl, pre.of_cyl, prearc_arc)
    contours, contour_f, contour_arc = _arc_contours(f, rank, lev, cells, cyl, pre, prearc_arc, prearc_live)
    node_contours = _node_contours(f, rank, cells, cyl, cyl_top, node_vertex, node_kind)
    n_components = len(np.unique(components(surface.edges, len(f))[1][referenced]))
    return ReebGraph(node_vertex, node_kind, f[node_vertex], arcs, vertex_arc, contour_f, contour_arc,
                     contours, node_contours, n_components, removed, 0.0 if spacing is None else float(spacing))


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
