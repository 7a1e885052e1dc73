"""A working surface of at most a fixed number of vertices, for meshes far finer than the skeleton needs.

The stages after L_d (feature points, f, the Reeb graph and its contours, motion boundaries, embedding,
joint fits) depend on the shape's topology and a smooth f, not on the mesh's resolution: the elephant's
skeleton has the same nodes at 42k vertices as at 677k. Above :data:`VERTEX_BUDGET` vertices they run on
a simplified surface whose vertices are a subset of the input's, so that its T frames are those of the
input at those vertices (no resampling of the motion), its L_d is measured on its own edges
(:func:`budget_deviation`), the tips of the full surface's diameter maps are among them
(:func:`sweep_extrema`), and every input vertex is carried by the simplified vertex it was collapsed into
(:attr:`~kinskel.surface.Surface.representative`: f, segments and arcs reach every input vertex through
:meth:`~kinskel.surface.Surface.to_input`, as for a welded duplicate). The joint fits weigh each of its
vertices by the input vertices it carries (:func:`carried_weights`) and pick the most rigid by the input's L_d
(:func:`cluster_deviation`).

The simplification is half-edge collapse (a vertex moves onto a neighbour, which stays where it is),
cheapest first from a priority queue, in one pass (:mod:`kinskel._collapse`, compiled by numba and
cached on disk), as in Garland & Heckbert's quadric simplification and its descendants (meshoptimizer,
fast-simplification). A collapse's cost is its edge's squared length, plus :data:`QUADRIC_WEIGHT` times
the mean squared distance of the target to the planes of both stars (0 by default: shortest edges first
keep the surface evenly sampled, as the stages' edge paths, contours and fits want; a quadric keeps flat
parts coarse, where contours then cross few, long triangles). Each collapse is checked when it leaves the
queue: the link condition (the two ends share exactly the vertices opposite their edge, so the topology
does not change) and no face turned over. After a collapse only its target and the target's neighbours
are costed again. Boundary vertices and pieces under :data:`MIN_PIECE_VERTICES` vertices are kept as
they are. Cost O(n log n) (the previous rounds of independent collapses were O(n) each and removed a
sixth of what was left: 41 s for the 677k-vertex elephant, where the queue takes 10-13 s on the same
loaded machine).
"""

from __future__ import annotations

import numpy as np

from .geodesic import distance_field
from .geometry import components, mesh_edges, sort_order
from .surface import Surface

__all__ = ["VERTEX_BUDGET", "GEODESIC_BUDGET", "MIN_PIECE_VERTICES", "decimate", "within_budget",
           "budget_distance_field", "budget_deviation", "on_full_surface", "coarse_sweep", "sweep_extrema",
           "carried_weights", "profile_deviation", "cluster_deviation"]

#: Vertices above which the stages after L_d run on a simplified surface: above every recorded input
#: (the elephant has 42,321), and enough for contours a few mean edge lengths apart on any limb.
VERTEX_BUDGET = 50_000
#: Vertices up to which f is still solved on the full surface (and read at the simplified surface's
#: vertices): the contours and the motion boundaries follow f closely, and f from the heat method on
#: a coarser mesh is smoother (its time step is the mean edge length squared). Above it the heat
#: method's factorisation (about n^1.3) would outweigh every other stage, and f is solved on the
#: simplified surface.
GEODESIC_BUDGET = 100_000
#: Pieces this small are not simplified (a collapse could close them).
MIN_PIECE_VERTICES = 64
#: Weight of the quadric error (mean squared distance to the planes of the two stars) against the
#: squared edge length in a collapse's cost.
QUADRIC_WEIGHT = 0.0
_MIN_COS = 0.2  # a collapse may turn a face's normal by up to about 78 degrees


def _fixed_vertices(faces: np.ndarray, edges: np.ndarray, face_edges: np.ndarray, n: int) -> np.ndarray:
    """(n,) bool: vertices never moved: on a boundary, in no face, or on a small piece."""
    per_edge = np.bincount(face_edges.ravel(), minlength=len(edges))
    fixed = np.ones(n, dtype=bool)
    fixed[faces.ravel()] = False
    fixed[edges[per_edge != 2].ravel()] = True
    _, label = components(edges, n)
    size = np.bincount(label, minlength=label.max(initial=0) + 1)
    return fixed | (size[label] < MIN_PIECE_VERTICES)


def _quadrics(rest: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 10) float64: per vertex, the area-weighted quadric of its faces' planes (Garland & Heckbert),
    the upper triangle of sum_f area_f p_f p_f^T row by row, p_f = (unit normal, -normal . corner)."""
    a, b, c = (rest[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    twice_area = np.linalg.norm(normal, axis=1)
    unit = normal / np.maximum(twice_area, 1e-300)[:, None]
    plane = np.concatenate([unit, -np.einsum("fk,fk->f", unit, a)[:, None]], axis=1)
    rows, cols = np.triu_indices(4)
    per_face = 0.5 * twice_area[:, None] * plane[:, rows] * plane[:, cols]
    corners = faces.ravel()
    return np.stack([np.bincount(corners, weights=np.repeat(per_face[:, k], 3), minlength=len(rest))
                     for k in range(10)], axis=1)


def decimate(rest: np.ndarray, faces: np.ndarray, budget: int, quadric_weight: float | None = None,
             fixed: np.ndarray | None = None, topology=None):
    """Half-edge collapses (see the module docstring) until at most ``budget`` vertices are left or no
    collapse is allowed.

    Parameters
    ----------
    rest : (n, 3) float, positions the collapses are judged on
    faces : (m, 3) int64, a manifold mesh (boundaries allowed)
    budget : int
    quadric_weight : float, optional (default :data:`QUADRIC_WEIGHT`)
    fixed : (k,) int, optional, vertices that must stay (besides the boundaries and the small pieces)
    topology : (edges, face_edges), optional, :func:`~kinskel.geometry.mesh_edges` of ``faces`` when known

    Returns
    -------
    keep : (k,) int64, the vertices left, in increasing order
    faces : (m', 3) int64, the simplified faces, numbered as ``keep``
    cluster : (n,) int64, the index in ``keep`` of the vertex each vertex was collapsed into (-1: a vertex
        in no face)
    """
    from ._collapse import collapse

    rest = np.ascontiguousarray(rest, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = len(rest)
    edges, face_edges = mesh_edges(faces) if topology is None else topology
    movable = ~_fixed_vertices(faces, edges, face_edges, n)
    if fixed is not None:
        movable[np.asarray(fixed, dtype=np.int64)] = False
    weight = QUADRIC_WEIGHT if quadric_weight is None else float(quadric_weight)
    quadrics = _quadrics(rest, faces) if weight > 0 else np.zeros((n, 10))
    # the collapse walks rings at random across the mesh: in an order where neighbours are close in
    # memory (vertices along a Morton curve, faces by their lowest vertex) it takes a third less time;
    # its rings keep the input's order and its ties the input's vertex numbers, so the collapses are
    # the same
    order, face_order = _memory_order(rest, faces)
    place, face_place = _inverse(order), _inverse(face_order)
    # in 32 bits when the corners fit: half the memory traffic; a copy, which the collapse renames
    moved = place[faces[face_order]].astype(np.int32 if 3 * len(faces) < 2 ** 31 else np.int64)
    corners = (3 * face_place[:, None] + np.arange(3)).ravel()
    alive, dead, parent = collapse(rest[order], moved, movable[order], quadrics[order] if weight > 0 else
                                   quadrics, int(budget), weight, _MIN_COS, corners, order, place)
    alive, dead, parent = alive[place], dead[face_place], order[parent[place]]
    while True:  # follow the collapses to the vertex left (pointer jumping: log of the chains' depth)
        grand = parent[parent]
        if np.array_equal(grand, parent):
            break
        parent = grand
    keep = np.flatnonzero(alive)
    local = np.full(n, -1, dtype=np.int64)
    local[keep] = np.arange(len(keep))
    return keep, local[order[moved[face_place[~dead]]]], local[parent]


def _inverse(order: np.ndarray) -> np.ndarray:
    """(k,) int64 the position of every index in the permutation ``order`` (k,)."""
    place = np.empty(len(order), dtype=np.int64)
    place[order] = np.arange(len(order))
    return place


def _memory_order(rest: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n,) vertices along a Morton (Z-order) curve through ``rest`` (n, 3) at 2^10 cells an axis, and
    (m,) ``faces`` (m, 3) by the place of their lowest vertex in it (ties in input order)."""
    low = rest.min(axis=0) if len(rest) else np.zeros(3)
    cell = np.ptp(rest, axis=0).max() / 1023 if len(rest) else 1.0
    grid = np.clip((rest - low) / max(cell, 1e-300), 0, 1023).astype(np.int64)
    code = np.zeros(len(rest), dtype=np.int64)
    for bit in range(10):  # a loop over the 10 bits of each axis
        for axis in range(3):
            code |= ((grid[:, axis] >> bit) & 1) << (3 * bit + axis)
    order = sort_order(code, 1 << 30, stable=True)[0]
    first = _inverse(order)[faces].min(axis=1) if len(faces) else np.zeros(0, dtype=np.int64)
    return order, sort_order(first, max(len(rest), 1), stable=True)[0]


def sweep_extrema(surface: Surface) -> np.ndarray:
    """(k,) int64: the vertices of ``surface`` where a diameter map of their piece
    (:attr:`~kinskel.surface.Surface.diameter_sweep`) is highest in its 1-ring, and the diameters' ends.
    The feature points are among them (:func:`kinskel.features.feature_points` takes the full surface's
    maps, :func:`coarse_sweep`): kept by the simplification, the tips stay where the full surface has
    them instead of moving to a vertex up to a coarse edge away."""
    found = []
    for k in range(surface.pieces.n_pieces):  # a loop over the (few) pieces
        piece = surface.piece(k) if surface.pieces.n_pieces > 1 else surface
        # a piece numbers its vertices in the surface's order
        on_surface = np.flatnonzero(surface.pieces.vertex_piece == k) if piece is not surface else None
        a, b, dist_a, dist_b = piece.diameter_sweep
        i, j = piece.edges.T
        for dist in (dist_a, dist_b):
            around = np.full(piece.n_vertices, -np.inf)
            np.maximum.at(around, i, dist[j])
            np.maximum.at(around, j, dist[i])
            top = np.flatnonzero(np.isfinite(dist) & (dist >= around))
            found.append(top if on_surface is None else on_surface[top])
        found.append(np.array([a, b]) if on_surface is None else on_surface[[a, b]])
    return np.unique(np.concatenate(found)).astype(np.int64)


def within_budget(surface: Surface, budget: int | None = None) -> tuple[Surface, np.ndarray | None]:
    """``surface`` itself when it has at most ``budget`` (default :data:`VERTEX_BUDGET`) vertices, else
    its simplification (:func:`decimate` on frame 0) as a Surface: the positions of its vertices in
    every frame, their input vertices (``origin``), every input vertex carried by the vertex it was
    collapsed into (``representative``), and ``parent_vertices`` into ``surface``'s own parent.

    Returns
    -------
    working : Surface
    cluster : (n,) int64, the vertex of ``working`` that carries each vertex of ``surface`` (None when
        ``working`` is ``surface``)
    """
    budget = VERTEX_BUDGET if budget is None else int(budget)
    if surface.n_vertices <= budget:
        return surface, None
    keep, faces, cluster = decimate(surface.rest, surface.faces, budget, fixed=sweep_extrema(surface),
                                   topology=(surface.edges, surface.face_edges))
    rep = surface.representative
    representative = np.where(rep >= 0, cluster[np.maximum(rep, 0)], -1)
    # np.take keeps the frames C-ordered; positions[:, keep] would put the vertices outermost in memory
    # and every later gather of points (the joint fits, the barycenters) would stride across frames
    working = Surface(faces, np.take(surface.positions, keep, axis=1), surface.origin[keep], representative,
                      surface.repairs, surface.min_piece_area, surface.piece_ids, surface.parent_vertex(keep))
    return working, cluster


def carried_weights(working: Surface, cluster: np.ndarray | None) -> np.ndarray | None:
    """(n_working,) float64: how many vertices of the surface ``working`` simplifies each of its vertices
    carries (``cluster`` from :func:`within_budget`), or None when ``working`` is not simplified.

    A simplified surface is not sampled as the input is: the shortest edges go first, so a vertex of a
    finely meshed part carries more input vertices than one of a coarse part. The joint fits and the
    articulation tests sum over vertices as a stand-in for sums over the input's: weighted by these
    counts, their sums are those over the input's vertices. (On the elephant at 4x and 16x, run with
    the full mesh's L_d so that both runs have the same motion boundaries, the joint centres' median
    offset from the 1x ones fell from 3.3% to 2.1% and from 7.0% to 4.8% of the height; what moves
    them most is which boundaries the L_d profiles give.)"""
    if cluster is None:
        return None
    carried = cluster >= 0
    return np.bincount(cluster[carried], minlength=working.n_vertices).astype(np.float64)


#: L_d of a simplified surface: measured on its own edges ("working"), the mean over the vertices
#: collapsed into each vertex ("cluster"), or the full mesh's at its vertices ("vertex"). With
#: "vertex", the elephant at 4x gives the same counts but the Cat forced to 60% loses 4 motion nodes.
DEVIATION_TRANSFER = "working"


def budget_deviation(full: Surface, working: Surface, cluster: np.ndarray | None, deviation: np.ndarray,
                     measure: str = "variance", rings: int = 1):
    """L_d on ``working``'s vertices, for the motion boundaries and the joint fits: ``deviation`` (on the
    vertices of the surface ``full`` was cut from) at them when ``working`` is ``full``; on a simplified
    surface, L_d measured on its own edges (``measure``, ``rings`` as in
    :func:`kinskel.deviation.edge_length_deviation`). L_d grows as the square of the edge length, and
    the fits read the noise of the positions from its low quantiles: on the full mesh's shorter edges
    both would see a motion four times as quiet at every 4x of faces, and the skeleton would change with
    the resolution.

    Returns
    -------
    (n_working,) float64
    """
    own = _at_vertices(working, deviation)
    if working is full or DEVIATION_TRANSFER == "vertex":
        return own
    if DEVIATION_TRANSFER == "cluster":
        return cluster_deviation(full, working, cluster, deviation)
    from .deviation import edge_length_deviation, ring_pairs

    pairs = ring_pairs(working.edges, working.n_vertices, rings) if rings > 1 else working.edges
    return edge_length_deviation(working.positions, pairs, working.n_vertices, measure=measure)[0]


def cluster_deviation(full: Surface, working: Surface, cluster: np.ndarray | None, deviation: np.ndarray):
    """(n_working,) float64: the mean of ``deviation`` (on the vertices of the surface ``full`` was cut
    from) over the vertices of ``full`` that each vertex of ``working`` carries (``cluster`` from
    :func:`within_budget`; a vertex that carries none keeps its own value); ``deviation`` at
    ``working``'s vertices when it is ``full``.

    The joint fits pick each side's most rigid vertices by L_d (:func:`kinskel.joints.rigid_part`: at
    most twice the side's 10th percentile, a ratio, so the scale of L_d does not matter, its order from
    vertex to vertex does). L_d on a simplified surface's own edges grows as their squared lengths, which
    the simplification leaves uneven: there the most rigid vertices of a side are those where the mesh
    stayed finest. The mean of the input's L_d over what each vertex carries orders them as the input
    does. (On the elephant at 4x, the joint centres' median offset from the 1x ones falls from 3.8% to
    2.4% of the height, at 16x from 3.6% to 2.0%; the shoulders' from 14% to 2.5% at 4x. At 4x it
    also drops a front leg's node that 1x does not have: 17 motion nodes against 1x's 18, where the
    working edges' L_d gave 18 of partly other nodes.)"""
    own = _at_vertices(working, deviation)
    if working is full or cluster is None:
        return own
    on_full = deviation[full.parent_vertex(np.arange(full.n_vertices))]
    carried = cluster >= 0
    count = np.bincount(cluster[carried], minlength=working.n_vertices)
    total = np.bincount(cluster[carried], weights=on_full[carried], minlength=working.n_vertices)
    return np.where(count > 0, total / np.maximum(count, 1), own)


def _at_vertices(working: Surface, deviation: np.ndarray) -> np.ndarray:
    """(n_working,) ``deviation`` (on the vertices of the surface ``working`` was cut from) at the
    vertices of ``working``."""
    return deviation[working.parent_vertex(np.arange(working.n_vertices))]


def profile_deviation(full: Surface, working: Surface, deviation: np.ndarray, working_deviation: np.ndarray):
    """(n_working,) L_d for the profiles of the motion boundaries: ``working_deviation``
    (:func:`budget_deviation`) itself when ``working`` is ``full``, else the full surface's L_d
    ``deviation`` at ``working``'s vertices.

    The profiles are the contours' means of L_d, and their peaks are judged against each other: L_d
    measured on a simplified surface's own edges grows as their squared lengths, which the
    simplification leaves uneven (long where it was coarsest), and moves the peaks there; the full
    surface's L_d is the one the full route reads. On the elephant at 4x, 8 of the 9 peaks of the 1x
    profiles then lie within 0.7% of the height of theirs (4 of 8 with the working edges' L_d), and the
    joint centres' median offset from the 1x ones falls from 4.6% to 2.3% (3.9% at 16x either way);
    with every stage on 60% of their vertices, the Cat and the cylinder kept 22 of 23 and 2 of 2 motion
    nodes (20 and 3 with the working edges' L_d; measured before the Cat's tail root became one node).
    The tests and the fits of :mod:`kinskel.articulations` keep
    ``working_deviation``: their noise floor reads its low quantiles, on the same vertices as their fits
    (with the full surface's there too, the Cat forced to 60% of its vertices has 19 motion nodes)."""
    return working_deviation if working is full else _at_vertices(working, deviation)


def _vertices_in(full: Surface, working: Surface) -> np.ndarray:
    """(n_working,) the vertex of ``full`` that each vertex of ``working`` is (both are numbered in the
    order of the surface ``full`` was cut from)."""
    return np.searchsorted(full.parent_vertex(np.arange(full.n_vertices)),
                           working.parent_vertex(np.arange(working.n_vertices)))


def budget_distance_field(full: Surface, working: Surface, sources, method: str = "heat"):
    """f from ``sources`` (vertices of ``working``, which is ``full`` or :func:`within_budget` of it):
    :func:`kinskel.geodesic.distance_field` solved on ``full`` when it has at most
    :data:`GEODESIC_BUDGET` vertices, else on ``working``.

    Returns
    -------
    f : (n_working,) float64, on ``working``'s vertices
    f_full : (n_full,) float64 on ``full``'s vertices, or None when f was solved on ``working`` alone
    """
    if working is full or full.n_vertices > GEODESIC_BUDGET:
        f = distance_field(working, sources, method)
        return f, (f if working is full else None)
    local = _vertices_in(full, working)
    f_full = distance_field(full, local[np.asarray(sources, dtype=np.int64)], method)
    return f_full[local], f_full


def on_full_surface(full: Surface, working: Surface, cluster: np.ndarray, reeb, f_full):
    """The Reeb graph of ``working`` (its nodes, contours and arcs) on the vertices of ``full``, so that
    the embedding and the joint fits use every vertex: contours keep their crossing points (their
    segments' ends are vertices of both), every vertex of ``full`` takes the arc of the vertex that
    carries it (``cluster``, from :func:`within_budget`). Returns (reeb, f) on ``full``."""
    from dataclasses import replace

    local = _vertices_in(full, working)
    return replace(reeb, node_vertex=local[reeb.node_vertex], vertex_arc=reeb.vertex_arc[cluster],
                   contours=reeb.contours.renumbered(local),
                   node_contours=reeb.node_contours.renumbered(local)), f_full


def coarse_sweep(full: Surface, working: Surface, piece: int):
    """The diameter sweep (:attr:`kinskel.surface.Surface.diameter_sweep`) of piece ``piece`` of
    ``full``, read at the vertices of the same piece of ``working``: ``(a, b, dist_a, dist_b)`` in that
    piece's numbering. Edge paths on a simplified surface are longer across its wider triangles than on
    the full one, which adds spurious maxima to the maps; the full surface's maps have none of them."""
    in_full = _vertices_in(full, working)
    if full.pieces.n_pieces > 1:  # a piece's vertices are numbered in its surface's order
        full_piece = full.piece(piece)
        in_full = in_full[working.piece(piece).parent_vertices]
        local = np.searchsorted(full_piece.parent_vertices, in_full)
    else:
        full_piece, local = full, in_full
    a, b, dist_a, dist_b = full_piece.diameter_sweep
    dist_a, dist_b = dist_a[local], dist_b[local]
    return int(np.argmin(dist_a)), int(np.argmin(dist_b)), dist_a, dist_b
