"""A working surface of at most a fixed number of vertices, for meshes far finer than the skeleton needs.

The stages after L_d (feature points, f, the Reeb graph and its contours, motion boundaries, embedding,
joint fits) depend on the shape's topology and a smooth f, not on the mesh's resolution: the elephant's
skeleton has the same nodes at 42k vertices as at 677k. Above :data:`VERTEX_BUDGET` vertices they run on
a simplified surface whose vertices are a subset of the input's, so that its T frames are those of the
input at those vertices (no resampling of the motion), its L_d is the one measured on the full mesh at
those vertices, and every input vertex is carried by the simplified vertex it was collapsed into
(:attr:`~kinskel.surface.Surface.representative`: f, segments and arcs reach every input vertex through
:meth:`~kinskel.surface.Surface.to_input`, as for a welded duplicate).

The simplification is half-edge collapse (a vertex moves onto a neighbour, which stays where it is), the
shortest edges first, in rounds: every round takes, all at once, collapses that touch no vertex another
one has changed (taken greedily, shortest first), so that each can be checked on the mesh before the
round: the link condition (the two ends share exactly the vertices opposite their edge, so the topology
does not change) and no face turned over. Boundary vertices and pieces under
:data:`MIN_PIECE_VERTICES` vertices are kept as they are. Cost O(n) per round, each round removing a
fixed fraction of what is left: O(n) in all.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp

from ._numba import load as load_numba
from .geodesic import distance_field
from .geometry import components, mesh_edges
from .surface import Surface

__all__ = ["VERTEX_BUDGET", "GEODESIC_BUDGET", "MIN_PIECE_VERTICES", "decimate", "within_budget",
           "budget_distance_field", "on_full_surface", "coarse_sweep"]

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
_ROUNDS = 200
_MIN_COS = 0.2  # a collapse may turn a face's normal by up to about 78 degrees


def _shortest_edges(adjacency: sp.csr_matrix, movable):
    """Per vertex, its shortest edge (the first in its row among equals): (squared length (n,),
    neighbour (n,)); inf and -1 where it may not move. ``adjacency`` holds the squared lengths.

    The shortest edges are collapsed first so that the surface stays evenly sampled, as the stages'
    edge paths, contours and fits want (a quadric error would keep flat parts coarse and curved ones
    fine: the feature points and the saddles of f then move)."""
    n = adjacency.shape[0]
    degree = np.diff(adjacency.indptr)
    source = np.repeat(np.arange(n), degree)
    rows = np.flatnonzero(degree > 0)
    best_cost = np.full(n, np.inf)
    best_cost[rows] = np.minimum.reduceat(adjacency.data, adjacency.indptr[rows])
    best_cost[~movable] = np.inf
    at_best = np.flatnonzero(adjacency.data == best_cost[source])
    first = at_best[np.r_[True, source[at_best[1:]] != source[at_best[:-1]]]] if len(at_best) else at_best
    best_target = np.full(n, -1, dtype=np.int64)
    best_target[source[first]] = adjacency.indices[first]
    return best_cost, best_target


@functools.lru_cache(maxsize=None)
def _greedy_kernel():
    """The compiled greedy pass of :func:`_independent_collapses` (numba is imported only for meshes
    above the budget, where its 0.5 s is a small part of the work; cached on disk)."""
    numba = load_numba()

    @numba.njit(cache=True, nogil=True)
    def accept(order, target, indptr, indices, n):  # pragma: no cover - compiled
        locked = np.zeros(n, dtype=np.bool_)
        chosen = np.zeros(len(order), dtype=np.bool_)
        for i in range(len(order)):  # cheapest first
            u = order[i]
            v = target[u]
            if locked[u] or locked[v]:
                continue
            chosen[i] = True
            locked[u] = True
            locked[v] = True
            for k in range(indptr[u], indptr[u + 1]):
                locked[indices[k]] = True
        return chosen

    return accept


def _independent_collapses(order, target, adjacency: sp.csr_matrix) -> np.ndarray:
    """The collapses u -> target[u] for u in ``order`` (cheapest first) taken greedily so that none
    touches the vertices another has changed: u and its target not yet in the star of a collapse taken
    (u, its target and u's neighbours). Then the link condition and the faces around u, checked on the
    mesh before the round, still hold after it. Returns the vertices taken, in ``order``'s order."""
    chosen = _greedy_kernel()(order, target, adjacency.indptr, adjacency.indices, adjacency.shape[0])
    return order[chosen]


def _link_ok(adjacency: sp.csr_matrix, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(k,) bool: the collapse of each interior edge (u, v) keeps the topology: the two ends have exactly
    two common neighbours, the vertices opposite the edge (the link condition)."""
    pattern = adjacency.astype(bool)
    common = np.asarray(pattern[u].multiply(pattern[v]).sum(axis=1)).ravel()
    return common == 2


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _no_flip(rest, faces, target_of) -> np.ndarray:
    """(n,) bool: moving each vertex u with ``target_of[u] >= 0`` alone onto it turns none of u's faces
    that survive over (their normals turn by less than about 78 degrees)."""
    bad = np.zeros(len(rest), dtype=bool)
    touched = faces[(target_of[faces] >= 0).any(axis=1)]  # at most one moving corner each
    for k in range(3):  # the faces whose corner k would move: (moved, next, previous) corners
        moved = touched[target_of[touched[:, k]] >= 0]
        u, b, c = moved[:, k], moved[:, (k + 1) % 3], moved[:, (k + 2) % 3]
        v = target_of[u]
        survives = (v != b) & (v != c)
        u, b, c, v = u[survives], b[survives], c[survives], v[survives]
        before = _cross(rest[b] - rest[u], rest[c] - rest[u])
        after = _cross(rest[b] - rest[v], rest[c] - rest[v])
        dot = np.einsum("fk,fk->f", before, after)
        squares = np.einsum("fk,fk->f", before, before) * np.einsum("fk,fk->f", after, after)
        bad[u[(dot <= 0) | (dot * dot <= _MIN_COS ** 2 * squares)]] = True
    return ~bad


def _fixed_vertices(faces: np.ndarray, edges: np.ndarray, face_edges: np.ndarray, n: int) -> np.ndarray:
    """(n,) bool: vertices never moved: on a boundary, in no face, or on a small piece."""
    per_edge = np.bincount(face_edges.ravel(), minlength=len(edges))
    fixed = np.ones(n, dtype=bool)
    fixed[faces.ravel()] = False
    fixed[edges[per_edge != 2].ravel()] = True
    _, label = components(edges, n)
    size = np.bincount(label, minlength=label.max(initial=0) + 1)
    return fixed | (size[label] < MIN_PIECE_VERTICES)


def _round(rest, faces, edges, movable, excess: int):
    """One round of collapses on the mesh ``faces`` with ``edges`` (E, 2): (moved (k,), target (k,),
    refused (r,)), at most ``excess`` moved; the refused ones broke the link condition or would turn a
    face over."""
    n = len(rest)
    d = rest[edges[:, 0]] - rest[edges[:, 1]]
    # squared lengths, kept apart from 0 so that the sparse matrix keeps every edge
    length = np.maximum(np.einsum("ek,ek->e", d, d), 1e-300)
    adjacency = sp.csr_matrix((np.concatenate([length, length]), (edges.ravel("F"), edges[:, ::-1].ravel("F"))),
                              shape=(n, n))
    cost, target = _shortest_edges(adjacency, movable)
    u = np.flatnonzero(target >= 0)
    # cheapest first; equal costs (a regular region) in a scrambled but fixed order, so that the
    # collapses taken spread over the region instead of following the vertex numbering
    scramble = (u * 2654435761) % 4294967296
    u = _independent_collapses(u[np.lexsort((scramble, cost[u]))], np.maximum(target, 0), adjacency)
    v = target[u]
    ok = _link_ok(adjacency, u, v)
    target_of = np.full(n, -1, dtype=np.int64)
    target_of[u[ok]] = v[ok]
    ok &= _no_flip(rest, faces, target_of)[u]
    taken = np.flatnonzero(ok)[:excess]  # the shortest of those allowed
    return u[taken], v[taken], u[~ok]


def _collapsed_edges(edges: np.ndarray, target_of: np.ndarray) -> np.ndarray:
    """The edges (E', 2) after every vertex u moved onto ``target_of[u]``: renamed, the collapsed ones
    dropped, the doubled ones once, rows sorted as :func:`kinskel.geometry.mesh_edges` gives them."""
    e = target_of[edges]
    e = np.sort(e[e[:, 0] != e[:, 1]], axis=1)
    n = int(target_of.shape[0])
    codes = np.sort(e[:, 0] * n + e[:, 1])
    codes = codes[np.r_[True, codes[1:] != codes[:-1]]]
    return np.stack([codes // n, codes % n], axis=1)


def decimate(rest: np.ndarray, faces: np.ndarray, budget: int):
    """Half-edge collapses (see the module docstring) until at most ``budget`` vertices are left or no
    collapse is allowed.

    Parameters
    ----------
    rest : (n, 3) float, positions the collapses are judged on
    faces : (m, 3) int64, a manifold mesh (boundaries allowed)
    budget : int

    Returns
    -------
    keep : (k,) int64, the vertices left, in increasing order
    faces : (m', 3) int64, the simplified faces, numbered as ``keep``
    cluster : (n,) int64, the index in ``keep`` of the vertex each vertex was collapsed into (-1: a vertex
        in no face)
    """
    rest = np.asarray(rest, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = len(rest)
    edges, face_edges = mesh_edges(faces)
    fixed = _fixed_vertices(faces, edges, face_edges, n)
    alive = np.zeros(n, dtype=bool)
    alive[faces.ravel()] = True
    parent = np.arange(n)
    refused = np.zeros(0, dtype=np.int64)
    for _ in range(_ROUNDS):  # a loop over rounds, each removing a fraction of what is left
        excess = int(alive.sum()) - budget
        if excess <= 0:
            break
        movable = alive & ~fixed
        movable[refused] = False  # refused last round: not again until the mesh around has changed
        u, v, refused = _round(rest, faces, edges, movable, excess)
        if len(u) == 0 and len(refused) == 0:
            break
        target_of = np.arange(n)
        target_of[u] = v
        faces = target_of[faces]
        faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])]
        edges = _collapsed_edges(edges, target_of)
        parent[u] = v
        alive[u] = False
    while True:  # follow the collapses to the vertex left (a few steps: the depth of the rounds)
        grand = parent[parent]
        if np.array_equal(grand, parent):
            break
        parent = grand
    keep = np.flatnonzero(alive)
    local = np.full(n, -1, dtype=np.int64)
    local[keep] = np.arange(len(keep))
    return keep, local[faces], local[parent]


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
    keep, faces, cluster = decimate(surface.rest, surface.faces, budget)
    rep = surface.representative
    representative = np.where(rep >= 0, cluster[np.maximum(rep, 0)], -1)
    working = Surface(faces, surface.positions[:, keep], surface.origin[keep], representative,
                      surface.repairs, surface.min_piece_area, surface.piece_ids, surface.parent_vertex(keep))
    return working, cluster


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
