"""The kinematic skeleton: its nodes (topological and motion), edges, and the surface segments."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SkeletonNode", "Skeleton"]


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
    """

    id: int
    kind: str
    positions: np.ndarray
    critical: str | None = None
    vertex: int | None = None
    f: float = 0.0
    arc: int | None = None
    joint_positions: np.ndarray | None = None

    @property
    def position(self) -> np.ndarray:
        """(3,) position at frame 0."""
        return self.positions[0]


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


def embed(reeb, boundaries: np.ndarray, positions: np.ndarray, f: np.ndarray):
    """Place the skeleton in every frame and label every vertex with its skeleton edge.

    Topological nodes sit at the barycenter of their critical contour (a tip: the vertex itself); motion
    nodes at the barycenter of their motion boundary; each Reeb arc is subdivided at its motion nodes.

    Parameters
    ----------
    reeb : ReebGraph
    boundaries : (B,) int, contour indices of the motion boundaries
    positions : (T, n, 3) float
    f : (n,) float

    Returns
    -------
    skeleton : Skeleton
    segments : (n,) int64, skeleton edge of every vertex (-1 for vertices in no face)
    """
    from .reeb import SADDLE

    positions = np.asarray(positions, dtype=np.float64)
    n_frames = positions.shape[0]
    nodes: list[SkeletonNode] = []
    saddle_centres = reeb.node_contours.barycenters(positions)  # (T, N, 3)
    saddle_length = reeb.node_contours.lengths(positions[:1])[0]
    for i, (vertex, kind, value) in enumerate(zip(reeb.node_vertex, reeb.node_kind, reeb.node_f)):
        if kind == SADDLE and saddle_length[i] > 0:
            pos = saddle_centres[:, i]
        else:
            pos = positions[:, vertex]
        nodes.append(SkeletonNode(i, "topological", pos.copy(), critical=str(kind), vertex=int(vertex),
                                  f=float(value)))
    boundaries = np.asarray(boundaries, dtype=np.int64)
    centres = reeb.contours.subset(boundaries).barycenters(positions) if len(boundaries) else \
        np.zeros((n_frames, 0, 3))
    b_arc = reeb.contour_arc[boundaries]
    b_f = reeb.contour_f[boundaries]
    for j, contour in enumerate(boundaries):
        nodes.append(SkeletonNode(len(nodes), "motion", centres[:, j].copy(), f=float(b_f[j]),
                                  arc=int(b_arc[j])))
    motion_ids = np.arange(len(reeb.node_vertex), len(nodes))
    edges = []
    edge_base = np.zeros(len(reeb.arcs) + 1, dtype=np.int64)
    for arc, (down, up) in enumerate(reeb.arcs):  # a loop over arcs
        on_arc = motion_ids[b_arc == arc]
        on_arc = on_arc[np.argsort(b_f[b_arc == arc], kind="stable")]
        chain = [int(down), *on_arc.tolist(), int(up)]
        edges.extend(zip(chain[:-1], chain[1:]))
        edge_base[arc + 1] = len(edges)
    # Segment of a vertex: its arc's first edge plus the number of the arc's boundaries below it.
    n = len(f)
    segments = np.full(n, -1, dtype=np.int64)
    ok = reeb.vertex_arc >= 0
    key_scale = 4.0 * (np.abs(f).max() + np.abs(b_f).max(initial=0.0) + 1.0)
    b_key = np.sort(b_arc * key_scale + b_f)
    v_arc = reeb.vertex_arc[ok]
    below = np.searchsorted(b_key, v_arc * key_scale + f[ok], side="right") \
        - np.searchsorted(b_key, v_arc * key_scale - 0.5 * key_scale)
    segments[ok] = edge_base[v_arc] + below
    return Skeleton(nodes, np.array(edges, dtype=np.int64).reshape(-1, 2)), segments
