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
