"""Bones an animator can use: joint rest axes along the bones, and names by place in the tree.

Rest axes. Rigging tools orient every joint along its bone, so that a turn about a joint's local axis is a
bend of the limb. Joint j's local +Y (glTF's and Blender's bone axis) points from its pivot to its bone's
end; its local +X is the bend axis, the principal axis of its rotations relative to its parent over the
animation (the eigenvector of ``sum_t w_t w_t^T``, ``w_t`` the rotation vectors), made perpendicular to
Y; its Z completes a right-handed frame. Where the joint does not bend (or only twists about the bone),
X is carried down from the parent (its X made perpendicular to the bone), and X's sign follows the
parent's, so that the roll is stable along a chain.

Names. The root bone is ``root``; the other bones of the root's rigid body (the torso: edges joined at
topological nodes, :mod:`kinskel.rig.hierarchy`) are ``spine_1``, ``spine_2``, ... in the hierarchy's
order. Every other bone belongs to a *limb*, a chain of bones each the only child at its parent's end;
limbs are numbered in the hierarchy's order and their bones counted from 1 (``limb2_3``). Where the rest
shape has a mirror symmetry (a plane through its centroid, normal to one of its principal axes, that maps
most of the surface onto itself; of those, the one that pairs the most limbs), two limbs at mirror places
(the mean of their bones' midpoints; a leg may start on the plane, at the saddle where it leaves the
body) share a number and get the sides ``_L`` (the side the plane's normal points to: +x when
the plane is x = const) and ``_R``. The names
depend only on the skeleton's shape and the hierarchy, so a rerun on the same input gives the same names.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

__all__ = ["rest_orientations", "bone_names", "mirror_planes"]

MIRROR_TOLERANCE = 0.05
"""A shape is mirror-symmetric when the median distance of its reflected vertices to the surface is at
most this fraction of its diagonal."""

PAIR_TOLERANCE = 0.1
"""Two limbs are mirror images when one's reflected place is this close (fraction of the diagonal) to
the other's (and they are each other's nearest): loose, as the rest pose may be a step of a gait."""


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-300)


def rest_orientations(heads: np.ndarray, tails: np.ndarray, parents: np.ndarray, order: np.ndarray,
                      local_rotations: np.ndarray) -> np.ndarray:
    """(K, 3, 3) every joint's rest axes in the world: columns X (bend axis), Y (along the bone), Z.

    Parameters
    ----------
    heads, tails : (K, 3) rest pivot and end of every bone
    parents, order : (K,) the hierarchy (-1 for the root), bones with every parent first
    local_rotations : (T, K, 3, 3) every joint's rotation relative to its parent, in world axes
    """
    K = len(parents)
    T = len(local_rotations)
    spin = Rotation.from_matrix(local_rotations.reshape(-1, 3, 3)).as_rotvec().reshape(T, K, 3)
    scatter = np.einsum("tki,tkj->kij", spin, spin) / max(T, 1)                 # (K, 3, 3)
    strength, axes = np.linalg.eigh(scatter)
    frames = np.zeros((K, 3, 3))
    for j in order:  # a loop over bones, parents first (each inherits its parent's roll)
        parent = parents[j]
        along = tails[j] - heads[j]
        if np.linalg.norm(along) <= 1e-12:
            along = frames[parent][:, 1] if parent >= 0 else np.array([0.0, 1.0, 0.0])
        y = _unit(along)
        if parent >= 0:
            reference = frames[parent][:, 0]
        else:
            reference = np.eye(3)[int(np.argmin(np.abs(y)))]
        reference = reference - (reference @ y) * y
        if np.linalg.norm(reference) < 1e-6:  # the parent's X along this bone: any perpendicular
            reference = np.eye(3)[int(np.argmin(np.abs(y)))] - y * y[int(np.argmin(np.abs(y)))]
        bend = axes[j][:, 2] - (axes[j][:, 2] @ y) * y
        bends = parent >= 0 and np.sqrt(strength[j, 2]) > 1e-3 and np.linalg.norm(bend) > 0.3
        x = bend if bends else reference
        if x @ reference < 0:
            x = -x
        x = _unit(x)
        frames[j] = np.stack([x, y, np.cross(x, y)], axis=1)
    return frames


def mirror_planes(vertices: np.ndarray) -> list:
    """The candidate mirror planes of a shape ``vertices`` (n, 3), as (point (3,), unit normal (3,)) pairs,
    best first: the planes through the centroid normal to the principal axes whose reflection maps the
    shape onto itself (median distance of the reflected vertices to the nearest vertex at most
    :data:`MIRROR_TOLERANCE` of the diagonal). Every normal's largest component is positive."""
    vertices = np.asarray(vertices, dtype=np.float64)
    centre = vertices.mean(axis=0)
    diagonal = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    _, _, axes = np.linalg.svd(vertices - centre, full_matrices=False)
    tree = cKDTree(vertices)
    found = []
    for normal in axes:  # three candidate planes
        reflected = vertices - 2.0 * ((vertices - centre) @ normal)[:, None] * normal
        score = _median_distance(tree, reflected, MIRROR_TOLERANCE * diagonal)
        if score <= MIRROR_TOLERANCE * diagonal:
            found.append((score, centre, normal * np.sign(normal[np.argmax(np.abs(normal))])))
    return [(centre, normal) for _, centre, normal in sorted(found, key=lambda f: f[0])]


def _median_distance(tree, points: np.ndarray, tolerance: float) -> float:
    """The median distance of ``points`` (n, 3) to their nearest point of ``tree`` where it is at most
    ``tolerance``; some value over ``tolerance`` (possibly inf) where it is not. A search bounded at
    ``tolerance`` finds the exact distances of the points that near (the nearest points: the same on any
    threads); the median is theirs when over half of the points are found, and over ``tolerance`` when
    under half are; only in between (half of them, exactly) does a search bounded at twice the tolerance
    decide, which finds both middle distances of a median within it. Bounded at twice the tolerance
    from the start, the search cost two to three times as much (a reflected point off the surface looks
    at every vertex within the bound)."""
    n = len(points)
    bound = tolerance * (1.0 + 1e-9) + 1e-300
    distances = tree.query(points, workers=-1, distance_upper_bound=bound)[0]
    near = int(np.count_nonzero(distances <= bound))
    if 2 * near < n:  # both middle distances over the tolerance
        return np.inf
    if near <= n // 2:  # the upper middle distance unknown: bounded further
        distances = tree.query(points, workers=-1, distance_upper_bound=2.0 * tolerance * (1.0 + 1e-9) + 1e-300)[0]
    return float(np.median(distances))


def _limbs(parents: np.ndarray, heads_nodes: np.ndarray, tails_nodes: np.ndarray, order: np.ndarray,
           spine: np.ndarray) -> list:
    """The limbs: lists of bones (outside the spine), each bone the only child at its predecessor's end."""
    children = [[] for _ in parents]
    for j in order:  # a loop over bones
        if parents[j] >= 0:
            children[parents[j]].append(int(j))
    limbs, limb_of = [], {}
    for j in order:  # a loop over bones, parents first
        if spine[j]:
            continue
        parent = parents[j]
        at_end = [c for c in children[parent] if heads_nodes[c] == tails_nodes[parent]] if parent >= 0 else []
        if parent >= 0 and not spine[parent] and at_end == [j]:
            limbs[limb_of[int(parent)]].append(int(j))
            limb_of[int(j)] = limb_of[int(parent)]
        else:
            limb_of[int(j)] = len(limbs)
            limbs.append([int(j)])
    return limbs


def bone_names(parents: np.ndarray, heads_nodes: np.ndarray, tails_nodes: np.ndarray, order: np.ndarray,
               spine: np.ndarray, midpoints: np.ndarray, vertices: np.ndarray) -> list:
    """Names of the bones by their place in the tree (see the module docstring).

    Parameters
    ----------
    parents, order : (K,) the hierarchy; heads_nodes, tails_nodes : (K,) skeleton nodes of every bone
    spine : (K,) bool, the bones of the root's rigid body (the root included)
    midpoints : (K, 3) rest midpoint of every bone (between its skeleton nodes); vertices : (n, 3) the rest
        shape (for its mirror plane)

    Returns
    -------
    list of K str
    """
    K = len(parents)
    names = [""] * K
    root = int(np.flatnonzero(np.asarray(parents) < 0)[0])
    names[root] = "root"
    spine = np.asarray(spine, dtype=bool).copy()
    spine[root] = True
    for i, j in enumerate(j for j in order if spine[j] and j != root):
        names[j] = f"spine_{i + 1}"
    limbs = _limbs(parents, heads_nodes, tails_nodes, order, spine)
    sides = _mirror_pairs([midpoints[limb].mean(axis=0) for limb in limbs], vertices)
    number, numbers = 0, [0] * len(limbs)
    for a, limb in enumerate(limbs):  # a loop over limbs, in the hierarchy's order
        partner = sides[a][1]
        if partner is not None and partner < a:
            numbers[a] = numbers[partner]
            continue
        number += 1
        numbers[a] = number
    for a, limb in enumerate(limbs):
        side = sides[a][0]
        for i, j in enumerate(limb):
            names[j] = f"limb{numbers[a]}_{i + 1}" + (f"_{side}" if side else "")
    return names


def _mirror_pairs(starts: list, vertices: np.ndarray) -> list:
    """For every limb's place (3,), its side ('L', 'R' or '') and its mirror partner's index (or None), by
    the candidate plane (:func:`mirror_planes`) that pairs the most limbs (a thin body is also nearly
    symmetric front to back; its limbs are not)."""
    best = [("", None)] * len(starts)
    if len(starts) < 2:
        return best
    diagonal = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    starts = np.asarray(starts, dtype=np.float64)
    for centre, normal in mirror_planes(vertices):  # at most three planes
        pairs = _pairs_across(starts, centre, normal, diagonal)
        if sum(p is not None for _, p in pairs) > sum(p is not None for _, p in best):
            best = pairs
    return best


def _pairs_across(starts: np.ndarray, centre: np.ndarray, normal: np.ndarray, diagonal: float) -> list:
    """:func:`_mirror_pairs` for one plane: mutual nearest mirror images of ``starts`` (L, 3)."""
    out = [("", None)] * len(starts)
    offset = (starts - centre) @ normal
    reflected = starts - 2.0 * offset[:, None] * normal
    distance = np.linalg.norm(reflected[:, None] - starts[None], axis=2)     # (L, L)
    away = np.abs(offset) > 0.2 * PAIR_TOLERANCE * diagonal
    distance[~(away[:, None] & away[None] & (np.sign(offset)[:, None] != np.sign(offset)[None]))] = np.inf
    nearest = np.argmin(distance, axis=1)
    for a, b in enumerate(nearest):  # a loop over limbs
        if np.isfinite(distance[a, b]) and nearest[b] == a and distance[a, b] <= PAIR_TOLERANCE * diagonal:
            out[a] = ("L" if offset[a] > 0 else "R", int(b))
    return out
