"""The working surface that the stages share: the repaired mesh, in pieces, with its topology cached.

A :class:`Surface` holds the positions (T, n, 3) and faces (m, 3) that the method runs on, the input vertex
of each of its vertices (:attr:`Surface.origin`), and what :func:`kinskel.repair.repair_mesh` did. Its
derived data (edges, face edges, boundary edges and loops, face areas, mean edge length, edge graph,
connected pieces, geodesic diameter) is computed on first use by the free functions of
:mod:`kinskel.geometry` and cached, as trimesh's ``Trimesh`` caches over its free functions.

:meth:`Surface.piece` and :meth:`Surface.restrict` cut a surface down to some of its pieces, with a
numbering of their own (in the same order); :meth:`Surface.to_input` carries a per-vertex array of any
surface back to the input's vertices. A surface is never changed after it is made.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from . import geometry
from .geodesic import edge_graph, farthest_point_sweeps
from .repair import MIN_PIECE_FACES, Repairs, repair_mesh

__all__ = ["Surface", "Pieces", "working_surface", "MIN_PIECE_FACES"]


@dataclass
class Pieces:
    """The connected pieces of a surface, largest area first, and what became of each.

    As :func:`find_pieces` makes it, a piece is kept when it has at least ``min_area`` of the total
    surface area (frame 0) and at least :data:`MIN_PIECE_FACES` faces (when no piece is, the largest
    one): those are the pieces large enough for the single-surface method. :func:`kinskel.extract`
    then groups the pieces by how they move (:mod:`kinskel.bodies`) and reports here what every piece
    became (``role``): no piece is left out for being small, only when it is too small or flat to fit
    and near no other piece (then its vertices take part in nothing: segment -1, f 0).

    Attributes
    ----------
    vertex_piece : (n,) int64, piece of every vertex (-1: in no face)
    faces, vertices : (P,) int64, size of every piece
    area : (P,) float64, fraction of the total surface area
    kept : (P,) bool, pieces with a skeleton (not left out)
    diameter : (P,) float64, geodesic diameter (edge paths) of every analysed piece, 0 for the others
    min_area : float
    role : (P,) str or None, what every piece became: "analysed" (the single-surface method), "body" (in
        a rigid body of pieces), "follows" (in the segment of a neighbour), "left out" (None: pieces
        as :func:`find_pieces` found them)
    skeleton : (P,) int64 or None, the connected skeleton that holds every piece (-1: none)
    """

    vertex_piece: np.ndarray
    faces: np.ndarray
    vertices: np.ndarray
    area: np.ndarray
    kept: np.ndarray
    diameter: np.ndarray
    min_area: float = 0.01
    role: np.ndarray | None = None
    skeleton: np.ndarray | None = None

    @property
    def n_pieces(self) -> int:
        return len(self.faces)

    @property
    def n_kept(self) -> int:
        return int(self.kept.sum())

    @property
    def n_skeletons(self) -> int:
        """Connected skeletons over the pieces (the kept pieces, when not known)."""
        if self.skeleton is None:
            return self.n_kept
        return len(np.unique(self.skeleton[self.skeleton >= 0]))

    def left_out(self) -> dict:
        """Count, faces and vertices of the pieces left out."""
        out = ~self.kept
        return {"count": int(out.sum()), "faces": int(self.faces[out].sum()),
                "vertices": int(self.vertices[out].sum())}

    def to_dict(self) -> dict:
        kept = np.flatnonzero(self.kept)
        doc = {"count": self.n_pieces, "kept": self.n_kept, "min_area": self.min_area,
               "min_faces": MIN_PIECE_FACES, "left_out": self.left_out(),
               "pieces": [{"id": int(p), "faces": int(self.faces[p]), "vertices": int(self.vertices[p]),
                           "area": round(float(self.area[p]), 6),
                           "diameter": round(float(self.diameter[p]), 9)} for p in kept]}
        if self.role is not None:
            doc["skeletons"] = self.n_skeletons
            for entry in doc["pieces"]:
                entry["role"] = str(self.role[entry["id"]])
                entry["skeleton"] = int(self.skeleton[entry["id"]]) if self.skeleton is not None else -1
        return doc

    def describe(self) -> str | None:
        """A one-line note on the pieces left out, or None."""
        out = self.left_out()
        if not out["count"]:
            return None
        if self.role is not None:
            return (f"left out {out['count']} piece(s) too small or flat to fit and near no other piece "
                    f"({out['faces']} faces, {out['vertices']} vertices): their vertices have segment -1")
        return (f"left out {out['count']} piece(s) under {self.min_area:.2%} of the surface area or "
                f"{MIN_PIECE_FACES} faces ({out['faces']} faces, {out['vertices']} vertices): their "
                f"vertices have segment -1")


def find_pieces(faces: np.ndarray, face_area: np.ndarray, n_vertices: int, edges: np.ndarray,
                min_area: float = 0.01) -> Pieces:
    """The connected pieces of a mesh (vertices joined by edges), largest area first, and which are kept
    (see :class:`Pieces`; diameters 0).

    Parameters
    ----------
    faces : (m, 3) int
    face_area : (m,) float, area of every face
    n_vertices : int
    edges : (E, 2) int, the mesh's edges
    min_area : float, fraction of the total area below which a piece is left out
    """
    referenced = np.zeros(n_vertices, dtype=bool)
    referenced[faces.ravel()] = True
    n_labels, label = geometry.components(edges, n_vertices)
    face_label = label[faces[:, 0]]
    area = np.bincount(face_label, face_area, minlength=n_labels)
    n_faces = np.bincount(face_label, minlength=n_labels)
    n_verts = np.bincount(label[referenced], minlength=n_labels)
    used = np.flatnonzero(n_faces > 0)
    # Largest area first; ties by the piece's lowest vertex, so that the order is the same every time.
    first_vertex = np.full(n_labels, n_vertices, dtype=np.int64)
    np.minimum.at(first_vertex, label, np.arange(n_vertices))
    order = used[np.lexsort((first_vertex[used], -area[used]))]
    piece_of_label = np.full(n_labels, -1, dtype=np.int64)
    piece_of_label[order] = np.arange(len(order))
    total = float(area.sum())
    fraction = area[order] / total if total > 0 else np.full(len(order), 1.0 / max(len(order), 1))
    kept = (fraction >= min_area) & (n_faces[order] >= MIN_PIECE_FACES)
    if not kept.any():
        kept[0] = True
    vertex_piece = np.where(referenced, piece_of_label[label], -1)
    return Pieces(vertex_piece, n_faces[order].astype(np.int64), n_verts[order].astype(np.int64), fraction,
                  kept, np.zeros(len(order)), float(min_area))


@dataclass(eq=False)
class Surface:
    """A triangle mesh with T frames of positions, the input vertex of each of its vertices, and its
    topology cached (see the module docstring).

    Parameters
    ----------
    faces : (m, 3) int64
    positions : (T, n, 3) float, or None for a surface known by its faces only (topology alone)
    origin : (n,) int64, input vertex of every vertex (default: ``0..n-1``)
    representative : (n_input,) int64, the vertex that carries each input vertex's values (-1: none on
        this surface; default: ``0..n-1``)
    repairs : Repairs, what the repair found and did
    min_piece_area : float, the rule of :attr:`pieces` for which pieces are kept
    piece_ids : (P,) int64, for a surface cut from another (:meth:`restrict`), the id there of each of
        its pieces (None: ``0..P-1``)
    parent_vertices : (n,) int64, for a surface cut from another, the vertex there of each of its
        vertices (None: ``0..n-1``)
    """

    faces: np.ndarray
    positions: np.ndarray | None = None
    origin: np.ndarray | None = None
    representative: np.ndarray | None = None
    repairs: Repairs = field(default_factory=Repairs)
    min_piece_area: float = 0.01
    piece_ids: np.ndarray | None = None
    parent_vertices: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        n = self.n_vertices
        if self.origin is None:
            self.origin = np.arange(n, dtype=np.int64)
        if self.representative is None:
            self.representative = np.arange(n, dtype=np.int64)

    @classmethod
    def of(cls, mesh, n_vertices: int | None = None) -> "Surface":
        """``mesh`` itself when it is a Surface, else the Surface (topology alone) of faces ``mesh``
        (m, 3) on ``n_vertices`` vertices (default: the largest index plus one)."""
        if isinstance(mesh, Surface):
            return mesh
        faces = np.asarray(mesh, dtype=np.int64)
        n = int(faces.max(initial=-1)) + 1 if n_vertices is None else int(n_vertices)
        return cls(faces, origin=np.arange(n, dtype=np.int64))

    # ------------------------------------------------------------------ sizes and positions
    @property
    def n_vertices(self) -> int:
        if self.positions is not None:
            return int(self.positions.shape[1])
        if self.origin is not None:
            return len(self.origin)
        return int(self.faces.max(initial=-1)) + 1

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @cached_property
    def rest(self) -> np.ndarray:
        """(n, 3) float64 positions of frame 0, on which the topology of f is computed."""
        return self.positions[0].astype(np.float64)

    # ------------------------------------------------------------------ cached topology
    @cached_property
    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        return geometry.mesh_edges(self.faces)

    @property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 unique undirected edges, rows sorted (:func:`kinskel.geometry.mesh_edges`)."""
        return self._edges[0]

    @property
    def face_edges(self) -> np.ndarray:
        """(m, 3) int64 edge of each face side (corner k to corner k + 1)."""
        return self._edges[1]

    @cached_property
    def edge_face_count(self) -> np.ndarray:
        """(E,) int64 faces on each edge."""
        return geometry.edge_face_counts(self.face_edges, len(self.edges))

    @cached_property
    def boundary_edges(self) -> np.ndarray:
        """(B, 2) int64 edges of a single face."""
        return self.edges[self.edge_face_count == 1]

    @cached_property
    def on_boundary(self) -> np.ndarray:
        """(n,) bool vertices on a boundary edge."""
        on = np.zeros(self.n_vertices, dtype=bool)
        on[self.boundary_edges.ravel()] = True
        return on

    @cached_property
    def referenced(self) -> np.ndarray:
        """(n,) bool vertices in a face."""
        used = np.zeros(self.n_vertices, dtype=bool)
        used[self.faces.ravel()] = True
        return used

    @cached_property
    def boundary_loops(self):
        """The boundary loops: ``(vertex_loop, loops)``, the (n,) int64 loop of every vertex (-1: not on
        the boundary) and a :class:`~kinskel.geometry.ContourSet` with loop k as a closed curve (its
        barycenters are those of the loops as curves)."""
        rim = self.boundary_edges
        vertex_loop, n_loops = geometry.boundary_loops(rim, self.n_vertices)
        if n_loops == 0:
            return vertex_loop, geometry.ContourSet.empty()
        zero = np.zeros(len(rim))
        loops = geometry.ContourSet(vertex_loop[rim[:, 0]], rim[:, 0], rim[:, 0], zero, rim[:, 1],
                                    rim[:, 1], zero, n_loops)
        return vertex_loop, loops

    @cached_property
    def face_areas(self) -> np.ndarray:
        """(m,) float64 area of every face in frame 0."""
        return geometry.face_areas(self.rest, self.faces)

    @cached_property
    def mean_edge_length(self) -> float:
        """Mean length of the edges in frame 0."""
        rest = self.rest
        return float(np.linalg.norm(rest[self.edges[:, 0]] - rest[self.edges[:, 1]], axis=1).mean())

    @cached_property
    def edge_graph(self):
        """Symmetric sparse (n, n) matrix of the edge lengths in frame 0."""
        return edge_graph(self.rest, self.edges, self.n_vertices)

    @cached_property
    def pieces(self) -> Pieces:
        """The connected pieces, largest first, and which are kept (``min_piece_area``); diameters 0."""
        area = self.face_areas if self.positions is not None else np.ones(self.n_faces)
        return find_pieces(self.faces, area, self.n_vertices, self.edges, self.min_piece_area)

    @cached_property
    def diameter_sweep(self) -> tuple[int, int, np.ndarray, np.ndarray]:
        """Farthest-point sweeps (:func:`kinskel.geodesic.farthest_point_sweeps`) from the first face's
        first vertex: ``(a, b, dist_a, dist_b)``, the ends of the geodesic diameter of that vertex's
        piece and their (n,) edge-path distance maps."""
        return farthest_point_sweeps(self.edge_graph, int(self.faces[0, 0]), symmetric=True)

    @property
    def diameter(self) -> float:
        """Geodesic diameter (edge paths) of the piece of the first face."""
        a, b, dist_a, _ = self.diameter_sweep
        return float(dist_a[b])

    # ------------------------------------------------------------------ pieces and the input
    def restrict(self, pieces) -> "Surface":
        """The Surface of the pieces ``pieces`` (ids into :attr:`pieces`) alone: their faces in the same
        order, their vertices numbered in the same order, mapped back by :attr:`origin` and
        :meth:`to_input`; its own pieces are numbered as here (largest first), ``piece_ids`` maps them
        to the ids of this surface's pieces' origins."""
        pieces = np.sort(np.atleast_1d(np.asarray(pieces, dtype=np.int64)))
        vertex_piece = self.pieces.vertex_piece
        keep_vertex = np.isin(vertex_piece, pieces)
        face_keep = keep_vertex[self.faces[:, 0]]
        local = np.cumsum(keep_vertex) - 1
        kept = np.flatnonzero(keep_vertex)
        rep = self.representative
        rep = np.where(rep >= 0, np.where(keep_vertex[np.maximum(rep, 0)], local[np.maximum(rep, 0)], -1), -1)
        positions = None if self.positions is None else np.take(self.positions, kept, axis=1)  # C-ordered
        return Surface(local[self.faces[face_keep]], positions, self.origin[kept], rep, self.repairs,
                       self.min_piece_area, self.piece_id(pieces), kept)

    def parent_vertex(self, local):
        """The vertex (or vertices) ``local`` in the surface this one was cut from."""
        return local if self.parent_vertices is None else self.parent_vertices[local]

    def piece_id(self, local):
        """The id of piece(s) ``local`` in the surface this one was cut from (the same when it was not)."""
        return local if self.piece_ids is None else self.piece_ids[local]

    def piece(self, k: int) -> "Surface":
        """The Surface of piece ``k`` alone (see :meth:`restrict`)."""
        return self.restrict([k])

    def kept(self) -> "Surface":
        """The Surface of the kept pieces (all of them when every piece is kept and every vertex is in a
        face: then this surface itself)."""
        pieces = self.pieces
        if pieces.n_kept == pieces.n_pieces and self.referenced.all():
            return self
        return self.restrict(np.flatnonzero(pieces.kept))

    @property
    def _is_input(self) -> bool:
        n = self.n_vertices
        return len(self.representative) == n and not self.repairs.welded_vertices and \
            bool(np.array_equal(self.representative, np.arange(n)))

    def to_input(self, values: np.ndarray, fill=0) -> np.ndarray:
        """A per-vertex array of this surface (n, ...) as one of the input (n_input, ...): a welded
        duplicate takes its representative's value, a split vertex that of its first fan, an input
        vertex not on this surface ``fill``. Returns ``values`` itself when the numberings agree."""
        values = np.asarray(values)
        if self._is_input:
            return values
        rep = self.representative
        out = values[np.maximum(rep, 0)]
        if (rep < 0).any():
            out = np.where((rep >= 0).reshape((-1,) + (1,) * (values.ndim - 1)), out,
                           np.asarray(fill, dtype=values.dtype))
        return out


def working_surface(vertices: np.ndarray, faces: np.ndarray, min_piece_area: float = 0.01, edges=None,
                    face_edges=None) -> Surface:
    """The Surface the method runs on: the input's faces repaired (see :mod:`kinskel.repair`).

    Parameters
    ----------
    vertices : (T, n, 3) float
    faces : (m, 3) int64, indices in range
    min_piece_area : float, see :class:`Pieces`
    edges, face_edges : optional, :func:`~kinskel.geometry.mesh_edges` of ``faces`` when known

    Returns
    -------
    Surface, whose vertices are the input's followed by the copies the repair made (the input's array
    itself when there are none)
    """
    repaired = repair_mesh(vertices, faces, edges, face_edges)
    positions = np.take(vertices, repaired.origin, axis=1) if len(repaired.origin) > vertices.shape[1] \
        else vertices  # np.take: C-ordered frames, as the input's
    surface = Surface(repaired.faces, positions, repaired.origin, repaired.representative,
                      repaired.repairs, min_piece_area)
    if not repaired.repairs.changed and edges is not None and face_edges is not None:
        surface._edges = (edges, face_edges)  # the input's topology, already computed
    return surface
