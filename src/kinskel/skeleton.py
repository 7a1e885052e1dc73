"""The kinematic skeleton: its nodes (topological and motion), edges, and the surface segments.

:func:`embed` places the skeleton in every frame. Topological nodes sit at the barycenter of their
critical contour (a tip: the vertex itself; a tip on the rim of an open end, a boundary loop that lies
wholly in the tip's arc: the rim's barycenter); motion nodes at the barycenter of their motion boundary;
each Reeb arc is subdivided at its motion nodes, in increasing f, and a vertex's segment is the piece of
its arc between the motion boundaries around its value of f.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from .geometry import point_major
from .reeb import SADDLE, ReebGraph
from .surface import Surface

__all__ = ["SkeletonNode", "Skeleton", "embed", "Embedder"]


@dataclass
class SkeletonNode:
    """A node of the kinematic skeleton.

    Attributes
    ----------
    id : int
        Index of the node in :attr:`Skeleton.nodes`.
    kind : {"topological", "motion"}
        Topological nodes sit at critical points of f (feature points, saddles, maxima); motion nodes at
        motion boundaries (the articulations).
    positions : (T, 3) float64
        Barycenter of the node's contour in every frame (the feature point itself for a tip).
    critical : {"minimum", "saddle", "maximum"} or None
        The kind of critical point of a topological node.
    vertex : int or None
        The critical vertex of a topological node.
    f : float
        Value of f on the node's contour.
    arc : int or None
        The Reeb-graph arc that a motion node subdivides.
    joint_positions : (T, 3) float64 or None
        For a motion node, the joint centre fitted to the rigid motions of the two segments it joins
        (see :mod:`kinskel.joints`), where it could be fitted.
    bend, bend_noise : float or None
        For a motion node whose two rigid parts could be fitted: how far (degrees) the rotation between
        them varies over the animation (:func:`kinskel.joints.rotation_range`), and the standard error
        of that rotation from the fits' residuals (:func:`kinskel.joints.rotation_noise`).
    fit_residual : float or None
        How far apart (RMS over the frames) the two parts carry the fitted joint centre
        (:func:`kinskel.joints.centre_disagreement`): 0 for the pivot of two rigid parts.
    piece : int
        The connected piece of the mesh that the node belongs to (see
        :attr:`kinskel.pipeline.ExtractionResult.pieces`); each kept piece has a connected skeleton.
    """

    id: int
    kind: str
    positions: np.ndarray
    critical: str | None = None
    vertex: int | None = None
    f: float = 0.0
    arc: int | None = None
    joint_positions: np.ndarray | None = None
    piece: int = 0
    bend: float | None = None
    bend_noise: float | None = None
    fit_residual: float | None = None

    @property
    def position(self) -> np.ndarray:
        """(3,) position at frame 0."""
        return self.positions[0]

    def replaced(self, **changes) -> "SkeletonNode":
        """``dataclasses.replace(self, **changes)`` for the fields ``changes`` names, without its
        generic ``__init__`` call and field checks (the articulation tests copy a few hundred nodes
        an extraction)."""
        node = object.__new__(type(self))
        node.__dict__.update(self.__dict__)
        for name, value in changes.items():
            if name not in _NODE_FIELDS:
                raise TypeError(f"SkeletonNode has no field {name!r}")
            node.__dict__[name] = value
        return node


_NODE_FIELDS = frozenset(f.name for f in fields(SkeletonNode))


@dataclass
class Skeleton:
    """Nodes and edges; edge k owns the surface segment whose vertices have label k."""

    nodes: list[SkeletonNode] = field(default_factory=list)
    edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))

    @property
    def positions(self) -> np.ndarray:
        """(T, N, 3) every node's position in every frame."""
        return np.stack([node.positions for node in self.nodes], axis=1)

    @property
    def pieces(self) -> np.ndarray:
        """(N,) int64 the mesh piece of each node."""
        return np.array([node.piece for node in self.nodes], dtype=np.int64)

    @property
    def kinds(self) -> np.ndarray:
        """(N,) str kind of each node."""
        return np.array([node.kind for node in self.nodes])

    @property
    def motion_nodes(self) -> list[SkeletonNode]:
        return [node for node in self.nodes if node.kind == "motion"]

    @property
    def topological_nodes(self) -> list[SkeletonNode]:
        return [node for node in self.nodes if node.kind == "topological"]

    def counts(self) -> dict:
        return {"nodes": len(self.nodes), "motion": len(self.motion_nodes),
                "topological": len(self.topological_nodes), "edges": int(len(self.edges))}

    def with_joints(self, joint_positions: dict, bends: dict | None = None) -> "Skeleton":
        """A copy whose nodes ``joint_positions`` (node id: (T, 3) array) have those joint positions,
        and whose nodes ``bends`` (node id: (bend, bend_noise) in degrees) those bends."""
        bends = bends or {}
        nodes = []
        for node in self.nodes:
            if node.id in joint_positions:
                node = node.replaced(joint_positions=joint_positions[node.id])
            if node.id in bends:
                bend = bends[node.id]
                node = node.replaced(bend=bend[0], bend_noise=bend[1],
                                     fit_residual=bend[2] if len(bend) > 2 else node.fit_residual)
            nodes.append(node)
        return Skeleton(nodes, self.edges)

    def renumbered(self, vertex_map: np.ndarray, piece_map: np.ndarray | None = None) -> "Skeleton":
        """A copy whose nodes' vertices are ``vertex_map[vertex]`` (and pieces ``piece_map[piece]``)."""
        nodes = [node.replaced(vertex=None if node.vertex is None else int(vertex_map[node.vertex]),
                               piece=int(node.piece if piece_map is None else piece_map[node.piece]))
                 for node in self.nodes]
        return Skeleton(nodes, self.edges)


def embed(reeb: ReebGraph, boundaries: np.ndarray, surface: Surface, f: np.ndarray,
          vertex_piece: np.ndarray | None = None):
    """Place the skeleton in every frame and label every vertex with its skeleton edge (see the module
    docstring).

    Parameters
    ----------
    reeb : ReebGraph, of f on ``surface``
    boundaries : (B,) int, contour indices of the motion boundaries
    surface : Surface, with its positions (T, n, 3); tips on its boundary loops are placed at the loops'
        barycenters
    f : (n,) float
    vertex_piece : (n,) int, optional, the piece of every vertex (stored on the nodes; default
        ``surface.pieces.vertex_piece``)

    Returns
    -------
    skeleton : Skeleton
    segments : (n,) int64, skeleton edge of every vertex (-1 for vertices in no face)
    """
    return Embedder(reeb, surface, f, vertex_piece)(boundaries)


class Embedder:
    """:func:`embed` of one Reeb graph for many sets of boundaries (the rounds of
    :func:`kinskel.articulations.articulations`): the topological nodes, and the barycenters of every
    contour that was a boundary once, are computed once (each is a function of its own contour only).

    Parameters are those of :func:`embed`; call it with the boundaries.
    """

    def __init__(self, reeb: ReebGraph, surface: Surface, f: np.ndarray,
                 vertex_piece: np.ndarray | None = None):
        self.reeb, self.surface, self.f = reeb, surface, f
        self.positions = np.asarray(surface.positions)  # float32 stays float32: gathered as float64
        self.by_point = point_major(self.positions)  # the contours' points gathered in rows, if small
        self.vertex_piece = surface.pieces.vertex_piece if vertex_piece is None else vertex_piece
        self._topological = None
        self._centres: dict = {}
        self._embedded: dict = {}  # the last boundaries' bytes -> (nodes, edges, segments)

    def __call__(self, boundaries: np.ndarray):
        """``(skeleton, segments)`` of ``boundaries`` (B,) int, as :func:`embed` returns them (new
        arrays and nodes every call: the rounds embed some sets of boundaries twice, and the last
        embedding of each is kept to be copied)."""
        boundaries = np.asarray(boundaries, dtype=np.int64)
        key = boundaries.tobytes()
        if key not in self._embedded:
            if self._topological is None:
                self._topological = _topological_nodes(self.reeb, self.surface, self.positions,
                                                       self.vertex_piece, self.by_point)
            nodes = self._topological + _motion_nodes(self.reeb, boundaries, self._barycenters(boundaries),
                                                      self.vertex_piece, len(self._topological))
            edges, edge_base = _edges_along_arcs(self.reeb, boundaries)
            self._embedded = {key: (nodes, edges, _segments(self.reeb, boundaries, self.f, edge_base))}
        nodes, edges, segments = self._embedded[key]
        return Skeleton([node.replaced(positions=node.positions.copy()) for node in nodes],
                        edges.copy()), segments.copy()

    def _barycenters(self, boundaries: np.ndarray) -> np.ndarray:
        """(T, B, 3) barycenters of the contours ``boundaries`` in every frame."""
        missing = [c for c in dict.fromkeys(boundaries.tolist()) if c not in self._centres]
        if missing:
            centres = self.reeb.contours.subset(np.array(missing, dtype=np.int64)).barycenters(
                self.positions, self.by_point)
            self._centres.update({c: centres[:, k] for k, c in enumerate(missing)})
        if not len(boundaries):
            return np.zeros((self.positions.shape[0], 0, 3))
        return np.stack([self._centres[c] for c in boundaries.tolist()], axis=1)


def _topological_nodes(reeb: ReebGraph, surface: Surface, positions, vertex_piece,
                       by_point=None) -> list[SkeletonNode]:
    """A node at every Reeb node: a saddle at its critical contour's barycenter, a tip on a rim at the
    rim's, any other at its vertex (``by_point``: the positions point-major, if at hand)."""
    saddle_centres = reeb.node_contours.barycenters(positions, by_point)  # (T, N, 3)
    saddle_length = reeb.node_contours.lengths(positions[:1])[0]
    rim_centres, node_rim = _rim_tips(reeb, surface, positions)
    nodes = []
    for i, (vertex, kind, value) in enumerate(zip(reeb.node_vertex, reeb.node_kind, reeb.node_f)):
        if kind == SADDLE and saddle_length[i] > 0:
            pos = saddle_centres[:, i]
        elif node_rim[i] >= 0:
            pos = rim_centres[:, node_rim[i]]
        else:
            pos = positions[:, vertex].astype(np.float64)
        nodes.append(SkeletonNode(i, "topological", pos.copy(), critical=str(kind), vertex=int(vertex),
                                  f=float(value), piece=int(vertex_piece[vertex])))
    return nodes


def _motion_nodes(reeb: ReebGraph, boundaries, centres, vertex_piece, first_id: int) -> list[SkeletonNode]:
    """A node at the barycenter ``centres`` (T, B, 3) of every motion boundary, numbered from
    ``first_id``."""
    if not len(boundaries):
        return []
    b_arc = reeb.contour_arc[boundaries]
    b_f = reeb.contour_f[boundaries]
    nodes = []
    for j in range(len(boundaries)):  # a loop over the few motion nodes
        down_vertex = reeb.node_vertex[reeb.arcs[b_arc[j], 0]]
        nodes.append(SkeletonNode(first_id + j, "motion", centres[:, j].copy(), f=float(b_f[j]),
                                  arc=int(b_arc[j]), piece=int(vertex_piece[down_vertex])))
    return nodes


def _edges_along_arcs(reeb: ReebGraph, boundaries) -> tuple[np.ndarray, np.ndarray]:
    """Skeleton edges (K, 2): each arc's chain from its lower node through its motion nodes (in
    increasing f) to its upper node; and (A + 1,) the first edge of every arc."""
    b_arc = reeb.contour_arc[boundaries]
    b_f = reeb.contour_f[boundaries]
    motion_ids = np.arange(len(reeb.node_vertex), len(reeb.node_vertex) + len(boundaries))
    edges = []
    edge_base = np.zeros(len(reeb.arcs) + 1, dtype=np.int64)
    for arc, (down, up) in enumerate(reeb.arcs):  # a loop over arcs
        on_arc = motion_ids[b_arc == arc]
        on_arc = on_arc[np.argsort(b_f[b_arc == arc], kind="stable")]
        chain = [int(down), *on_arc.tolist(), int(up)]
        edges.extend(zip(chain[:-1], chain[1:]))
        edge_base[arc + 1] = len(edges)
    return np.array(edges, dtype=np.int64).reshape(-1, 2), edge_base


def _segments(reeb: ReebGraph, boundaries, f: np.ndarray, edge_base: np.ndarray) -> np.ndarray:
    """(n,) skeleton edge of every vertex: its arc's first edge plus the number of the arc's boundaries
    below it (-1: in no arc)."""
    b_arc = reeb.contour_arc[boundaries]
    b_f = reeb.contour_f[boundaries]
    segments = np.full(len(f), -1, dtype=np.int64)
    ok = reeb.vertex_arc >= 0
    key_scale = 4.0 * (np.abs(f).max() + np.abs(b_f).max(initial=0.0) + 1.0)
    b_key = np.sort(b_arc * key_scale + b_f)
    v_arc = reeb.vertex_arc[ok]
    below = np.searchsorted(b_key, v_arc * key_scale + f[ok], side="right") \
        - np.searchsorted(b_key, v_arc * key_scale - 0.5 * key_scale)
    segments[ok] = edge_base[v_arc] + below
    return segments


def _rim_tips(reeb: ReebGraph, surface: Surface, positions: np.ndarray):
    """Barycenters (T, L, 3) of the boundary loops, and for every Reeb node the loop it stands for (-1:
    none): a leaf minimum on a loop whose vertices all lie on the node's one arc (an open end; a loop
    that spreads over several arcs, the rim of a sheet, is no tip)."""
    n_nodes = len(reeb.node_vertex)
    none = np.full(n_nodes, -1, dtype=np.int64)
    if n_nodes == 0 or len(reeb.arcs) == 0:
        return np.zeros((positions.shape[0], 0, 3)), none
    vertex_loop, loops = surface.boundary_loops
    if loops.n_contours == 0:
        return np.zeros((positions.shape[0], 0, 3)), none
    loop = vertex_loop[reeb.node_vertex]
    degree = np.bincount(reeb.arcs.ravel(), minlength=n_nodes)
    leaf_arc = np.full(n_nodes, -1, dtype=np.int64)
    leaf_arc[reeb.arcs[:, 0]] = np.arange(len(reeb.arcs))
    on_loop = vertex_loop >= 0
    arc_lo = np.full(loops.n_contours, np.iinfo(np.int64).max)
    arc_hi = np.full(loops.n_contours, -1)
    np.minimum.at(arc_lo, vertex_loop[on_loop], reeb.vertex_arc[on_loop])
    np.maximum.at(arc_hi, vertex_loop[on_loop], reeb.vertex_arc[on_loop])
    single = arc_lo == arc_hi
    tip = (loop >= 0) & (reeb.node_kind == "minimum") & (degree == 1)
    tip &= single[np.maximum(loop, 0)] & (arc_lo[np.maximum(loop, 0)] == leaf_arc)
    node_rim = np.where(tip, loop, -1)
    if not tip.any():
        return np.zeros((positions.shape[0], 0, 3)), none
    return loops.barycenters(positions), node_rim
