"""The joint hierarchy of a rig: a root and a parent for every bone.

Bones are the skeleton edges, and a bone is a joint of the rig (as in glTF skins and BVH files, where a
joint node carries the bone that starts at it): bone k starts at its *head* node, ends at its *tail* node
and owns the vertices of segment k.

Root rule. The root is looked for in the largest *rigid body*: the edges that meet at topological nodes
(not at motion nodes) move together, so they are merged into one body, and the body with the largest
surface area (the sum of its segments' areas) is taken: the torso of an animal, even when its Reeb graph
splits it into several edges at the saddles where the legs, neck and tail branch off. Inside that body
the root's head is the most central node: the one of least eccentricity (largest distance, along the
skeleton's edges at rest, to any other node of the skeleton); ties go to the higher degree, then the
lower id. The root bone is the body's largest-area edge at that node. Without node kinds every edge is
its own body (the largest segment); without positions, distances count edges.

The other bones are ordered by a breadth-first search over bones that share a node, starting from the
root bone; a bone's parent is the bone it was reached from, and its head the node they share. A skeleton
in several disconnected pieces gets the rule in every piece; the root of the largest piece is the rig's
root, and the other pieces' roots are its children (one tree, as glTF skins and BVH files want). On a
skeleton with loops (genus > 0) every edge stays a bone, but the loop is cut where the two search fronts
meet: the bone that closes it keeps only one parent, so its tail is also the tail (or head) of another
bone, and its rest offset does not follow that other bone in re-posing.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, shortest_path

__all__ = ["Hierarchy", "bone_hierarchy"]


@dataclass
class Hierarchy:
    """Attributes
    ----------
    parents : (K,) int64, parent bone of every bone, -1 for the root
    heads, tails : (K,) int64, skeleton nodes where every bone starts and ends
    order : (K,) int64, bones with every parent before its children (the search order)
    root : int, the root bone
    loop_closures : list of int, bones whose tail was already reached by another bone (a cycle)
    bodies : (K,) int64, the rigid body of every bone (bones joined at topological nodes share one)
    """

    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    order: np.ndarray
    root: int
    loop_closures: list = field(default_factory=list)
    bodies: np.ndarray | None = None


def _components(n_nodes: int, edges: np.ndarray, joined: np.ndarray) -> np.ndarray:
    """(K,) label of every edge: edges that share a node where ``joined`` (n_nodes,) bool get one label."""
    K = len(edges)
    ends = edges.ravel()
    keep = joined[ends]
    incidence = sp.csr_matrix((np.ones(int(keep.sum())), (np.repeat(np.arange(K), 2)[keep], ends[keep])),
                              shape=(K, n_nodes))
    return connected_components(incidence @ incidence.T, directed=False)[1]


def _eccentricity(n_nodes: int, edges: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(n_nodes,) largest shortest-path distance from every node to a node of its own piece."""
    pairs = np.sort(edges, axis=1)
    order = np.lexsort((lengths, pairs[:, 1], pairs[:, 0]))   # parallel edges: keep the shortest
    pairs, lengths = pairs[order], lengths[order]
    first = np.ones(len(pairs), bool)
    first[1:] = np.any(pairs[1:] != pairs[:-1], axis=1)
    pairs, lengths = pairs[first], lengths[first]
    graph = sp.csr_matrix((np.maximum(lengths, 1e-12), (pairs[:, 0], pairs[:, 1])), shape=(n_nodes, n_nodes))
    distance = shortest_path(graph, directed=False)
    return np.where(np.isfinite(distance), distance, -np.inf).max(axis=1)


def bone_hierarchy(edges: np.ndarray, segment_sizes: np.ndarray, motion: np.ndarray | None = None,
                   node_positions: np.ndarray | None = None) -> Hierarchy:
    """Root, parents and head/tail orientation of the bones of a skeleton.

    Parameters
    ----------
    edges : (K, 2) int, skeleton edges (node ids)
    segment_sizes : (K,) float, size of each edge's segment (surface area, or number of vertices)
    motion : (N,) bool, optional, which nodes are motion nodes (the others, topological, join rigid
        bodies); default: every node is a motion node
    node_positions : (N, 3) float, optional, rest positions of the nodes (for the eccentricity);
        default: every edge has length 1

    Returns
    -------
    Hierarchy (see the module docstring for the rule)
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    K = len(edges)
    if K == 0:
        raise ValueError("a skeleton without edges has no bones")
    sizes = np.asarray(segment_sizes, dtype=np.float64)
    n_nodes = int(edges.max()) + 1
    if node_positions is not None:
        n_nodes = max(n_nodes, len(node_positions))
    degree = np.bincount(edges.ravel(), minlength=n_nodes)
    joined = np.zeros(n_nodes, bool) if motion is None else ~np.asarray(motion, dtype=bool)
    bodies = _components(n_nodes, edges, joined)
    pieces = _components(n_nodes, edges, np.ones(n_nodes, bool))
    if node_positions is None:
        lengths = np.ones(K)
    else:
        positions = np.asarray(node_positions, dtype=np.float64)
        lengths = np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1)
    eccentricity = _eccentricity(n_nodes, edges, lengths)
    body_size = np.bincount(bodies, weights=sizes)
    piece_size = np.bincount(pieces, weights=sizes)

    heads = np.full(K, -1, dtype=np.int64)
    tails = np.full(K, -1, dtype=np.int64)
    parents = np.full(K, -1, dtype=np.int64)
    incident: dict[int, list[int]] = {}
    for k, (u, v) in enumerate(edges):
        incident.setdefault(int(u), []).append(k)
        incident.setdefault(int(v), []).append(k)
    seen = np.zeros(K, bool)
    order, closures, roots = [], [], []
    for piece in np.argsort(-piece_size, kind="stable"):  # a loop over pieces, the largest first
        in_piece = np.flatnonzero(pieces == piece)
        body = max(np.unique(bodies[in_piece]), key=lambda b: (body_size[b], -b))
        members = in_piece[bodies[in_piece] == body]
        nodes = np.unique(edges[members])
        head = min(nodes, key=lambda v: (eccentricity[v], -degree[v], v))
        at_head = members[np.any(edges[members] == head, axis=1)]
        root = int(max(at_head, key=lambda k: (sizes[k], -k)))
        heads[root], tails[root] = head, edges[root, 0] + edges[root, 1] - head
        parents[root] = roots[0] if roots else -1
        roots.append(root)
        seen[root] = True
        reached = {int(heads[root]), int(tails[root])}
        order.append(root)
        queue = deque([root])
        while queue:  # a loop over bones
            k = queue.popleft()
            # bones at the tail first (a chain continues there), then siblings at the head
            for node in (int(tails[k]), int(heads[k])):
                for j in incident[node]:
                    if seen[j]:
                        continue
                    seen[j] = True
                    parents[j], heads[j] = k, node
                    tails[j] = edges[j, 0] + edges[j, 1] - node
                    if int(tails[j]) in reached:
                        closures.append(j)
                    reached.add(int(tails[j]))
                    order.append(j)
                    queue.append(j)
    return Hierarchy(parents, heads, tails, np.asarray(order, dtype=np.int64), roots[0], closures,
                     np.asarray(bodies, dtype=np.int64))
