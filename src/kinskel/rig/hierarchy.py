"""The joint hierarchy of a rig: a root and a parent for every bone.

Bones are the skeleton edges, and a bone is a joint of the rig (as in glTF skins and BVH files, where a
joint node carries the bone that starts at it): bone k starts at its *head* node, ends at its *tail* node
and owns the vertices of segment k.

Root rule: the root bone is the skeleton edge with the largest segment (most vertices: the torso of an
animal, the palm of a hand); its head is the endpoint of higher degree in the skeleton (ties: the lower
node id). The other bones are ordered by a breadth-first search over bones that share a node, starting
from the root bone; a bone's parent is the bone it was reached from, and its head the node they share.
On a skeleton with loops (genus > 0) every edge stays a bone, but the loop is cut where the two search
fronts meet: the bone that closes it keeps only one parent, so its tail is also the tail (or head) of
another bone, and its rest offset does not follow that other bone in re-posing.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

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
    """

    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    order: np.ndarray
    root: int
    loop_closures: list = field(default_factory=list)


def bone_hierarchy(edges: np.ndarray, segment_sizes: np.ndarray) -> Hierarchy:
    """Root, parents and head/tail orientation of the bones of a skeleton.

    Parameters
    ----------
    edges : (K, 2) int, skeleton edges (node ids)
    segment_sizes : (K,) number of vertices of each edge's segment

    Returns
    -------
    Hierarchy (see the module docstring for the rule)
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    K = len(edges)
    if K == 0:
        raise ValueError("a skeleton without edges has no bones")
    degree = np.bincount(edges.ravel(), minlength=int(edges.max()) + 1)
    root = int(np.argmax(segment_sizes))
    a, b = edges[root]
    head_root = a if (degree[a], -a) >= (degree[b], -b) else b
    heads = np.full(K, -1, dtype=np.int64)
    tails = np.full(K, -1, dtype=np.int64)
    parents = np.full(K, -1, dtype=np.int64)
    heads[root], tails[root] = head_root, a + b - head_root
    incident: dict[int, list[int]] = {}
    for k, (u, v) in enumerate(edges):
        incident.setdefault(int(u), []).append(k)
        incident.setdefault(int(v), []).append(k)
    seen = np.zeros(K, bool)
    seen[root] = True
    reached = {int(heads[root]), int(tails[root])}
    order, closures = [root], []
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
    # edges in another connected piece of the skeleton: their own roots, parented to the root bone
    for j in np.flatnonzero(~seen):
        parents[j], heads[j], tails[j] = root, edges[j, 0], edges[j, 1]
        order.append(int(j))
    return Hierarchy(parents, heads, tails, np.asarray(order, dtype=np.int64), root, closures)
