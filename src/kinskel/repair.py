"""Mesh repair before extraction: the faces that the method can work on, and how they map to the input.

Real meshes carry faults that break a Reeb graph or a heat-method solve. :func:`repair_mesh` makes a
*working* mesh from the input's faces, in this order, each step vectorised:

1. **Duplicate vertices** -- referenced vertices whose positions agree to within ``weld_tolerance``
   (1e-6 of the bounding-box diagonal of frame 0) in *every* frame are one point of the surface (a seam
   split by a file format); their faces are redirected to the lowest index of the group. Vertices that
   meet in frame 0 only (lips that part, a contact) stay apart: they move apart, so the surface is cut.
2. **Degenerate faces** with a repeated vertex index (including those that welding creates) have no
   surface: they are dropped. **Zero-area faces** with three distinct vertices (a sliver, a T-junction
   fix) are kept and counted: dropping them would open a slit in the surface, and both the heat method
   (with its intrinsic mollification) and the piecewise-linear topology cope with them.
3. **Duplicate faces** -- the same three vertices, in either orientation: the first one is kept.
4. **Non-manifold edges** (more than two faces): on each such edge the faces are paired, a face that
   runs along the edge one way with a face that runs the other way, lowest face indices first; paired
   faces stay joined across the edge, every other face is cut off along it (the edge becomes a
   boundary of that face's sheet).
5. **Non-manifold vertices** (the faces around a vertex form several fans, as where two cones touch at
   their apex, or after step 4): each fan but the one of the vertex's first face gets its own copy of
   the vertex, as trimesh and libigl do. Faces that would still share an edge with more than one other
   face after the split (a cut sheet that closes around both ends of its edge) are dropped.
6. **Unreferenced vertices** (in no face) are left alone: they take part in nothing, and their
   per-vertex outputs are the "none" values (segment -1).

The working vertices are the input's vertices ``0..n-1`` followed by the copies of step 5, so that a
per-vertex array of the working mesh maps back to the input with :meth:`kinskel.surface.Surface.to_input` (a
welded duplicate takes its representative's value, a split vertex that of its first fan). On a clean mesh
the working faces are the input's faces and nothing is copied.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .geometry import _cross, mesh_edges

__all__ = ["Repairs", "RepairedMesh", "repair_mesh", "duplicate_vertices", "face_fans", "MIN_PIECE_FACES"]

WELD_TOLERANCE = 1e-6
ZERO_AREA = 1e-9
MIN_PIECE_FACES = 20
FACE_BLOCK = 1 << 16  # faces per block of the per-face passes: their temporaries stay in cache


@dataclass
class Repairs:
    """What :func:`repair_mesh` found and did (counts).

    Attributes
    ----------
    welded_vertices : vertices merged into another one at the same place in every frame
    degenerate_faces : faces with a repeated vertex index, dropped
    zero_area_faces : faces of zero area in frame 0 with three distinct vertices, kept
    duplicate_faces : faces with the vertices of an earlier face, dropped
    non_manifold_edges : edges with more than two faces, cut apart
    non_manifold_vertices : vertices whose faces formed several fans, split
    vertex_copies : copies that the split added
    dropped_faces : faces on an edge that stayed non-manifold after the split, dropped
    unreferenced_vertices : vertices in no face (left alone)
    """

    welded_vertices: int = 0
    degenerate_faces: int = 0
    zero_area_faces: int = 0
    duplicate_faces: int = 0
    non_manifold_edges: int = 0
    non_manifold_vertices: int = 0
    vertex_copies: int = 0
    dropped_faces: int = 0
    unreferenced_vertices: int = 0

    def to_dict(self) -> dict:
        return {k: int(v) for k, v in asdict(self).items()}

    @property
    def changed(self) -> bool:
        """Whether the working mesh differs from the input's faces."""
        return any((self.welded_vertices, self.degenerate_faces, self.duplicate_faces,
                    self.non_manifold_edges, self.non_manifold_vertices, self.dropped_faces))

    def describe(self) -> str:
        """One line: the faults found and what was done, or "none"."""
        words = {"welded_vertices": "duplicate vertices welded",
                 "degenerate_faces": "degenerate faces dropped",
                 "zero_area_faces": "zero-area faces kept",
                 "duplicate_faces": "duplicate faces dropped",
                 "non_manifold_edges": "non-manifold edges cut",
                 "non_manifold_vertices": "non-manifold vertices split",
                 "vertex_copies": "vertex copies added",
                 "dropped_faces": "faces on unresolvable edges dropped",
                 "unreferenced_vertices": "unreferenced vertices ignored"}
        parts = [f"{v} {words[k]}" for k, v in self.to_dict().items() if v]
        return ", ".join(parts) if parts else "none"


class RepairedMesh(NamedTuple):
    """What :func:`repair_mesh` returns; :func:`kinskel.surface.working_surface` makes the Surface of it.

    Attributes
    ----------
    faces : (m', 3) int64, triangles on the working vertices
    origin : (n',) int64, input vertex of every working vertex (``origin[:n]`` is ``0..n-1``)
    representative : (n,) int64, working vertex that carries each input vertex's values
    face_origin : (m',) int64, input face of every working face
    repairs : Repairs
    """

    faces: np.ndarray
    origin: np.ndarray
    representative: np.ndarray
    face_origin: np.ndarray
    repairs: Repairs


def duplicate_vertices(vertices: np.ndarray, candidates: np.ndarray, tolerance: float) -> np.ndarray:
    """Representative of every vertex: the lowest index of the vertices within ``tolerance`` of it in
    every frame (chains of close vertices are one group).

    Parameters
    ----------
    vertices : (T, n, 3) float
    candidates : (n,) bool, the vertices that may be welded
    tolerance : float

    Returns
    -------
    (n,) int64 (``rep[v] == v`` for a vertex with no duplicate)
    """
    n = vertices.shape[1]
    rep = np.arange(n, dtype=np.int64)
    ids = np.flatnonzero(candidates)
    if len(ids) < 2:
        return rep
    rest = vertices[0, ids].astype(np.float64)
    # Close points are close along any direction: sort along one and compare within the window.
    direction = np.array([0.5773502, 0.5773503, 0.5773503]) + np.array([1e-3, -2e-3, 1e-3])
    key = rest @ direction
    order = np.argsort(key, kind="stable")
    key = key[order]
    reach = np.searchsorted(key, key + tolerance, side="right") - np.arange(len(key)) - 1
    if not reach.any():
        return rep
    if reach.sum() > 20 * len(key):  # a mesh flat across the direction: a k-d tree instead
        from scipy.spatial import cKDTree

        pairs = cKDTree(rest).query_pairs(tolerance, output_type="ndarray")
        first, second = pairs[:, 0], pairs[:, 1]
    else:
        first = np.repeat(np.arange(len(key)), reach)
        second = first + 1 + (np.arange(len(first)) - np.repeat(np.cumsum(reach) - reach, reach))
        first, second = order[first], order[second]
    a, b = ids[first], ids[second]
    close = np.ones(len(a), dtype=bool)
    for frame in range(vertices.shape[0]):  # a loop over frames, each a vectorised test of the pairs
        d = vertices[frame, a[close]].astype(np.float64) - vertices[frame, b[close]]
        close[np.flatnonzero(close)[np.einsum("ij,ij->i", d, d) > tolerance ** 2]] = False
        if not close.any():
            return rep
    a, b = a[close], b[close]
    graph = sp.coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    lowest = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(lowest, label, np.arange(n))
    return lowest[label]


def _edge_sides(face_edges: np.ndarray, n_edges: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E,) int64 each: the number of face sides on every edge, and its first and last side (3 f + k)."""
    side_edge = face_edges.ravel()
    n_sides = len(side_edge)
    count = np.bincount(side_edge, minlength=n_edges)
    first = np.empty(n_edges, dtype=np.int64)
    first[side_edge[::-1]] = np.arange(n_sides - 1, -1, -1)
    last = np.empty(n_edges, dtype=np.int64)
    last[side_edge] = np.arange(n_sides)
    return count, first, last


def _glued_sides(faces: np.ndarray, face_edges: np.ndarray, n_edges: int,
                 sides=None) -> tuple[np.ndarray, int]:
    """The side (3 f + k) joined to every face side across its edge (-1: none), and the number of
    non-manifold edges; ``sides`` is :func:`_edge_sides` when known.

    An edge with two faces joins them; on an edge with more, the faces that run along it one way are
    paired with those that run the other way, lowest face indices first (see the module docstring).
    """
    side_edge = face_edges.ravel()
    n_sides = len(side_edge)
    count, first, last = _edge_sides(face_edges, n_edges) if sides is None else sides
    two = count == 2
    partner = np.full(n_sides, -1, dtype=np.int64)
    partner[first[two]] = last[two]
    partner[last[two]] = first[two]
    n_bad = int((count > 2).sum())
    if not n_bad:
        return partner, 0
    sides = np.flatnonzero(count[side_edge] > 2)  # in face order
    f, k = np.divmod(sides, 3)
    forward = faces[f, k] < faces[f, (k + 1) % 3]
    edge = side_edge[sides]
    grouped = np.lexsort((sides, ~forward, edge))
    edge, forward, sides = edge[grouped], forward[grouped], sides[grouped]
    start = np.flatnonzero(np.r_[True, (edge[1:] != edge[:-1]) | (forward[1:] != forward[:-1])])
    rank = np.arange(len(sides)) - np.repeat(start, np.diff(np.r_[start, len(sides)]))
    key = edge * (len(sides) + 1) + rank
    fw, bw = np.flatnonzero(forward), np.flatnonzero(~forward)
    _, i_fw, i_bw = np.intersect1d(key[fw], key[bw], assume_unique=True, return_indices=True)
    partner[sides[fw[i_fw]]] = sides[bw[i_bw]]
    partner[sides[bw[i_bw]]] = sides[fw[i_fw]]
    return partner, n_bad


def _face_blocks(m: int):
    """Slices of at most ``FACE_BLOCK`` faces covering range(m)."""
    return (slice(start, min(start + FACE_BLOCK, m)) for start in range(0, m, FACE_BLOCK))


def face_fans(faces: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """(3 m,) fan label of every corner (3 f + k): the corners of one vertex whose faces are joined,
    side by side, around it share a label; fans are numbered in order of their lowest corner (as
    scipy's connected components number them).

    ``partner`` (3 m,) is the side joined to each side (-1: none), as from :func:`_glued_sides`.
    """
    n_corners = 3 * len(faces)
    neighbours = _corner_neighbours(faces, partner)
    lowest = _lowest_on_cycles(neighbours, int(np.bincount(faces.ravel()).max(initial=0)))
    if lowest is None:
        lowest = _lowest_in_component(neighbours)
    if lowest is None:  # a fan too long for the label passes (a vertex of very high valence)
        index = np.int32 if 2 * n_corners < np.iinfo(np.int32).max else np.int64  # what scipy keeps
        graph = sp.csr_matrix((np.ones(2 * n_corners), neighbours.T.astype(index).ravel(),
                               np.arange(0, 2 * n_corners + 1, 2, dtype=index)), shape=(n_corners, n_corners))
        return connected_components(graph, directed=False)[1]
    first = lowest == np.arange(n_corners)
    return (np.cumsum(first, dtype=np.int32 if n_corners < 2 ** 31 else np.int64) - 1)[lowest]


def _corner_neighbours(faces: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """(2, 3 m) int64: the corner of the same vertex across each of a corner's two sides (itself: none)."""
    corner_vertex = faces.ravel()
    partner = np.asarray(partner).reshape(-1, 3)
    neighbours = np.empty((2, len(faces), 3), dtype=np.int64)  # numpy gathers fastest with int64
    for block in _face_blocks(len(faces)):
        corners = np.arange(3 * block.start, 3 * block.stop).reshape(-1, 3)
        # A corner's two sides: the one that starts at it (side k) and the one that ends at it (side k - 1).
        for j, side in enumerate((partner[block], partner[block][:, [2, 0, 1]])):
            other = np.maximum(side, 0)
            following = other - other % 3 + (other % 3 + 1) % 3  # the corner where side `other` ends
            across = np.where(corner_vertex[other] == corner_vertex[corners], other, following)
            neighbours[j, block] = np.where(side >= 0, across, corners)
    return neighbours.reshape(2, -1)


def _lowest_on_cycles(neighbours: np.ndarray, longest: int) -> np.ndarray | None:
    """(N,) int64 the lowest node on every node's cycle when the first neighbours (2, N) of the nodes
    are a permutation whose inverse is the second, else None. On a closed, consistently oriented
    mesh they are: a corner's two neighbours are the next and the previous corner around its
    vertex. ``longest`` bounds a cycle's length (the most corners at one vertex).

    The graph's edges are then the permutation's steps, and its components the cycles: doubling
    (the lowest over 1, 2, 4, ... steps ahead, then steps twice as long) finds their lowest nodes in
    log2(longest) rounds of two gathers, about a third of :func:`_lowest_in_component`'s passes."""
    step, back = neighbours
    label = np.arange(len(step))
    buffer = np.empty_like(label)
    if not np.array_equal(np.take(back, step, out=buffer, mode="clip"), label):
        return None
    step = step.copy()
    for _ in range(max(longest - 1, 0).bit_length()):  # after k rounds: the lowest over 2^k steps
        np.minimum(label, np.take(label, step, out=buffer, mode="clip"), out=label)
        np.take(step, step, out=buffer, mode="clip")
        step, buffer = buffer, step
    return label


def _lowest_in_component(neighbours: np.ndarray, max_passes: int = 64) -> np.ndarray | None:
    """(N,) int64 the lowest node of every node's component in the symmetric graph of ``neighbours``
    (2, N), or None when ``max_passes`` are not enough.

    Each pass takes the lowest label among a node and its neighbours, then follows every label to the
    label of the node it names (pointer jumping): a fan of L corners settles in about log L passes.
    For a 1M-vertex mesh this costs a third of scipy's components, which build and transpose a sparse
    matrix of its 6M corners. The passes write into three arrays made once: a fresh array of that size
    costs as much as the pass (its pages are faulted in)."""
    a, b = neighbours
    label = np.arange(len(a))
    lower, jumped = np.empty_like(label), np.empty_like(label)
    for _ in range(max_passes):  # mode="clip": np.take buffers ``out`` in its default mode
        np.minimum(label, np.take(label, a, out=lower, mode="clip"), out=lower)
        np.minimum(lower, np.take(label, b, out=jumped, mode="clip"), out=lower)
        np.take(lower, lower, out=jumped, mode="clip")
        if np.array_equal(jumped, label):
            return label
        label, jumped = jumped, label
    return None


def _zero_area(rest: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) bool faces of zero area in frame 0: at most ``ZERO_AREA`` times the squared longest side."""
    rest = np.asarray(rest, dtype=np.float64)
    zero = np.empty(len(faces), dtype=bool)
    for block in _face_blocks(len(faces)):
        p = [rest[faces[block, k]] for k in range(3)]
        u, v = p[1] - p[0], p[2] - p[0]
        longest = np.maximum(np.maximum(np.einsum("ij,ij->i", u, u), np.einsum("ij,ij->i", v, v)),
                             np.einsum("ij,ij->i", v - u, v - u))
        c = _cross(u, v)  # twice face_areas' area to the last bit, without gathering the corners again
        zero[block] = np.sqrt(np.einsum("...k,...k->...", c, c)) <= ZERO_AREA * longest
    return zero


def _duplicate_faces(faces: np.ndarray, face_edges: np.ndarray, sides) -> np.ndarray:
    """(m,) bool: faces with the same three vertices as a face of lower index (either orientation);
    ``sides`` is :func:`_edge_sides` of ``face_edges``.

    Two such faces share all three edges: on an edge of two faces they are its two faces with the same
    opposite vertex; edges of more faces (few) are sorted.
    """
    side_edge = face_edges.ravel()
    count, first, last = sides
    opposite = faces[:, [2, 0, 1]].ravel()  # the vertex opposite side k is corner k + 2
    two = np.flatnonzero(count == 2)
    same = opposite[first[two]] == opposite[last[two]]
    duplicate = np.zeros(len(faces), dtype=bool)
    duplicate[last[two[same]] // 3] = True
    if (count > 2).any():
        many = np.flatnonzero(count[side_edge] > 2)
        key = side_edge[many] * (int(faces.max()) + 1) + opposite[many]
        order = np.lexsort((many, key))
        repeat = key[order][1:] == key[order][:-1]
        duplicate[many[order][1:][repeat] // 3] = True
    return duplicate



def _split_fans(faces: np.ndarray, n_vertices: int, edges=None, face_edges=None, sides=None):
    """Split non-manifold edges and vertices; returns (faces, origin of new vertices, counts).
    ``sides`` is :func:`_edge_sides` of ``face_edges`` when known."""
    if len(faces) == 0:
        return faces, np.zeros(0, dtype=np.int64), 0, 0
    if edges is None:
        edges, face_edges = mesh_edges(faces)
    partner, n_bad_edges = _glued_sides(faces, face_edges, len(edges), sides)
    fan = face_fans(faces, partner)
    corner_vertex = faces.ravel()
    n_fans = int(fan.max()) + 1
    fan_vertex = np.empty(n_fans, dtype=np.int64)
    fan_vertex[fan] = corner_vertex
    fans_per_vertex = np.bincount(fan_vertex, minlength=n_vertices)
    if n_bad_edges == 0 and not (fans_per_vertex > 1).any():
        return faces, np.zeros(0, dtype=np.int64), 0, 0
    # The fan of a vertex's first corner keeps the vertex; every other fan gets a copy.
    first_corner = np.full(n_vertices, len(corner_vertex), dtype=np.int64)
    np.minimum.at(first_corner, corner_vertex, np.arange(len(corner_vertex)))
    primary = np.zeros(n_fans, dtype=bool)
    referenced = first_corner < len(corner_vertex)
    primary[fan[first_corner[referenced]]] = True
    extra = np.flatnonzero(~primary)
    fan_new = fan_vertex.copy()
    fan_new[extra] = n_vertices + np.arange(len(extra))
    n_split = int((fans_per_vertex > 1).sum())
    return fan_new[fan].reshape(-1, 3), fan_vertex[extra], n_bad_edges, n_split


def repair_mesh(vertices: np.ndarray, faces: np.ndarray, edges=None, face_edges=None,
                weld_tolerance: float = WELD_TOLERANCE) -> RepairedMesh:
    """The working mesh of an animation: see the module docstring for the rules.

    Parameters
    ----------
    vertices : (T, n, 3) float
    faces : (m, 3) int64, indices in range
    edges, face_edges : optional, :func:`~kinskel.geometry.mesh_edges` of ``faces`` when known
    weld_tolerance : float, fraction of frame 0's bounding-box diagonal

    Returns
    -------
    RepairedMesh
    """
    faces = np.asarray(faces, dtype=np.int64)
    n = vertices.shape[1]
    m = len(faces)
    repairs = Repairs()
    face_origin = np.arange(m, dtype=np.int64)
    referenced = np.zeros(n, dtype=bool)
    referenced[faces.ravel()] = True
    repairs.unreferenced_vertices = int(n - referenced.sum())
    rest = vertices[0]
    diagonal = float(np.linalg.norm(rest.max(0).astype(np.float64) - rest.min(0)))

    rep = duplicate_vertices(vertices, referenced, weld_tolerance * diagonal)
    welded = rep != np.arange(n)
    if welded.any():
        repairs.welded_vertices = int(welded.sum())
        faces = rep[faces]

    degenerate = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    if degenerate.any():
        repairs.degenerate_faces = int(degenerate.sum())
        faces, face_origin = faces[~degenerate], face_origin[~degenerate]

    repairs.zero_area_faces = int(_zero_area(rest, faces).sum())

    if edges is None or face_edges is None or repairs.changed:
        edges, face_edges = mesh_edges(faces)
    sides = _edge_sides(face_edges, len(edges))
    duplicate = _duplicate_faces(faces, face_edges, sides)
    if duplicate.any():
        repairs.duplicate_faces = int(duplicate.sum())
        faces, face_origin = faces[~duplicate], face_origin[~duplicate]
        edges, face_edges = mesh_edges(faces)
        sides = None

    faces, copies, repairs.non_manifold_edges, repairs.non_manifold_vertices = \
        _split_fans(faces, n, edges, face_edges, sides)
    if repairs.non_manifold_edges:
        # A cut face still on an edge with two others (its sheet closes around both ends of the edge):
        # drop the highest faces of such edges, then split the vertices that this leaves pinched.
        edges, face_edges = mesh_edges(faces)
        count = np.bincount(face_edges.ravel(), minlength=len(edges))
        if (count > 2).any():
            side_edge = face_edges.ravel()
            over = np.flatnonzero(count[side_edge] > 2)
            over = over[np.lexsort((-(over // 3), side_edge[over]))]
            edge = side_edge[over]
            start = np.flatnonzero(np.r_[True, edge[1:] != edge[:-1]])
            rank = np.arange(len(edge)) - np.repeat(start, np.diff(np.r_[start, len(edge)]))
            drop = np.zeros(len(faces), dtype=bool)
            drop[over[rank < count[edge] - 2] // 3] = True
            repairs.dropped_faces = int(drop.sum())
            faces, face_origin = faces[~drop], face_origin[~drop]
            faces, more, _, _ = _split_fans(faces, n + len(copies))
            copies = np.concatenate([copies, np.concatenate([np.arange(n), copies])[more]])
    origin = np.concatenate([np.arange(n, dtype=np.int64), copies])
    repairs.vertex_copies = int(len(copies))
    return RepairedMesh(faces, origin, rep, face_origin, repairs)
