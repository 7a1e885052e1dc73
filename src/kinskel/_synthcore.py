"""What both synthetic families share: the generated animation and its ground truth, and the mesh,
rotation, joint-order and skinning helpers that :mod:`kinskel.synth` and :mod:`kinskel.synth_random`
both build with.

It is its own module so that ``synth_random`` need not import ``synth`` (which re-exports the random
family): every name here is public through :mod:`kinskel.synth`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from .animation import Animation
from .errors import InputError

__all__ = ["SynthAnimation", "GroundTruth", "check_closed_manifold", "largest_component", "fit_face_count",
           "largest_influences"]


# ----------------------------------------------------------------------------------------- the output

@dataclass
class SynthAnimation:
    """A generated skeleton-driven animation and its ground truth.

    Attributes
    ----------
    vertices : (T, n, 3) float64
    faces : (m, 3) int64
    joints : (T, J, 3) float64 joint positions in every frame
    joint_parents : (J,) int64, -1 for the root
    articulated : (J,) bool, the articulations (interior joints that rotate)
    joint_names : list of str
    shape : str
    rest_vertices : (n, 3) float64 the mesh before any motion or noise
    skin_indices, skin_weights : (n, 4) the influences of every vertex (segments are joint indices)
    transforms : (T, J, 4, 4) world transform of every joint's segment
    genus : int, the genus the shape is built with
    params : dict, the arguments of :func:`generate`
    """

    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    joint_parents: np.ndarray
    articulated: np.ndarray
    joint_names: list
    shape: str
    rest_vertices: np.ndarray = None
    skin_indices: np.ndarray = None
    skin_weights: np.ndarray = None
    transforms: np.ndarray = None
    genus: int = 0
    params: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return self.vertices.shape[0]

    def animation(self):
        """This animation as a :class:`kinskel.Animation`."""
        return Animation(self.vertices, self.faces, source=f"synth:{self.shape}", meta=dict(self.params))

    def truth(self) -> "GroundTruth":
        return GroundTruth(self.joints, self.joint_parents, self.articulated, list(self.joint_names),
                           source=f"synth:{self.shape}")

    def save(self, path) -> None:
        """Write an ``.npz``: ``vertices`` float32 (T, n, 3), ``faces`` int32 (m, 3), ``joints`` float32
        (T, J, 3), ``joint_parents`` int32 (J,), ``articulated`` bool (J,), ``joint_names`` str (J,)."""
        np.savez_compressed(
            path, vertices=self.vertices.astype(np.float32), faces=self.faces.astype(np.int32),
            joints=self.joints.astype(np.float32), joint_parents=self.joint_parents.astype(np.int32),
            articulated=self.articulated.astype(bool), joint_names=np.array(self.joint_names),
            shape=np.array(self.shape))


@dataclass
class GroundTruth:
    """Joint positions of a rigged animation.

    Attributes
    ----------
    joints : (T, J, 3) float64
    joint_parents : (J,) int64
    articulated : (J,) bool or None, the articulations when the file says (else computed by the
        evaluation from the joint motion)
    joint_names : list of str
    source : str
    """

    joints: np.ndarray
    joint_parents: np.ndarray
    articulated: np.ndarray | None = None
    joint_names: list | None = None
    source: str = "<arrays>"


# --------------------------------------------------------------------------------------------- meshes

def largest_component(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The largest edge-connected piece of a mesh, with unused vertices dropped and faces reindexed."""
    n = len(vertices)
    rows = faces[:, [0, 1, 2]].ravel()
    cols = faces[:, [1, 2, 0]].ravel()
    graph = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    used = np.zeros(n, bool)
    used[faces.ravel()] = True
    sizes = np.bincount(labels[used], minlength=labels.max() + 1)
    keep_vertex = (labels == np.argmax(sizes)) & used
    keep_face = keep_vertex[faces[:, 0]]
    new_index = np.cumsum(keep_vertex) - 1
    return vertices[keep_vertex], new_index[faces[keep_face]]


def check_closed_manifold(n_vertices: int, faces: np.ndarray) -> str | None:
    """Why a mesh is not a closed, oriented 2-manifold in one piece, or None when it is.

    Checks: every undirected edge in exactly two faces, with opposite orientations (closed, manifold,
    consistently oriented); the faces around every vertex form a single fan; one connected piece.
    """
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    if np.any(counts != 2):
        return f"{int(np.sum(counts == 1))} boundary and {int(np.sum(counts > 2))} non-manifold edges"
    if len(np.unique(directed, axis=0)) != len(directed):
        return "faces are not consistently oriented"
    # corners (face, k) around each vertex: link corner of face f at vertex v to the corner of the face
    # across the edge (v, next) -- one cycle per vertex when the vertex is manifold
    m = len(faces)
    corner_vertex = faces.ravel()
    next_vertex = faces[:, [1, 2, 0]].ravel()
    key = corner_vertex * n_vertices + next_vertex
    # the face across directed edge (v, w) holds the directed edge (w, v), whose corner at v is the
    # corner that follows w in that face, i.e. the corner with (prev = w, vertex = v)
    prev_vertex = faces[:, [2, 0, 1]].ravel()
    key_by_prev = corner_vertex * n_vertices + prev_vertex
    order = np.argsort(key_by_prev)
    position = np.searchsorted(key_by_prev[order], key)
    partner = order[np.clip(position, 0, 3 * m - 1)]
    graph = sparse.coo_matrix((np.ones(3 * m), (np.arange(3 * m), partner)), shape=(3 * m, 3 * m))
    n_fans, _ = csgraph.connected_components(graph, directed=False)
    used = len(np.unique(corner_vertex))
    if n_fans != used:
        return f"{n_fans - used} vertices where faces meet in more than one fan"
    rows, cols = undirected.T
    graph = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    pieces, _ = csgraph.connected_components(graph, directed=False)
    if pieces != 1:
        return f"{pieces} connected pieces"
    return None


def fit_face_count(mesh, spacing: float, faces: int, rounds: int) -> tuple[np.ndarray, np.ndarray]:
    """The mesh ``mesh(spacing)`` -> (vertices (n, 3), faces (m, 3)) with about ``faces`` triangles: the
    spacing is scaled by the root of the count's ratio (a triangle count goes as 1 / spacing^2) until the
    count is within 4%, at most ``rounds`` meshes; the last one is returned either way."""
    for _ in range(rounds):
        verts, tris = mesh(spacing)
        ratio = len(tris) / faces
        if abs(ratio - 1.0) <= 0.04:
            break
        spacing *= np.sqrt(ratio)
    return verts, tris


# -------------------------------------------------------------------------------- skinning and motion

def largest_influences(raw: np.ndarray, count: int, min_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` largest of the weights ``raw`` (n, J) of every vertex, normalised, those under
    ``min_weight`` dropped and the rest normalised again.

    Returns
    -------
    indices : (n, count) int64 (an unused influence repeats the largest one's index)
    weights : (n, count) float64, rows sum to 1 (zeros pad the unused influences)
    """
    order = np.argsort(-raw, axis=1)[:, :count]
    weights = np.take_along_axis(raw, order, axis=1)
    weights /= weights.sum(axis=1, keepdims=True)
    weights[weights < min_weight] = 0.0
    weights /= weights.sum(axis=1, keepdims=True)
    indices = np.where(weights > 0, order, order[:, :1])
    return indices.astype(np.int64), weights


def _rotation_matrix(axis, angle) -> np.ndarray:
    """Rodrigues: rotations (..., 3, 3) about unit ``axis`` (..., 3) by ``angle`` (...) radians."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    axis, angle = np.broadcast_arrays(axis, angle[..., None])
    angle = angle[..., 0]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    cross = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                      np.stack([-y, x, zero], -1)], -2)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    outer = axis[..., :, None] * axis[..., None, :]
    return c * np.eye(3) + s * cross + (1.0 - c) * outer


def _topological_order(parents: np.ndarray) -> list[int]:
    """Joint indices with every parent before its children."""
    order, done = [], np.zeros(len(parents), bool)
    while len(order) < len(parents):
        ready = np.flatnonzero(~done & ((parents < 0) | done[np.maximum(parents, 0)]))
        if len(ready) == 0:
            raise InputError("joint_parents has a cycle")
        order.extend(ready.tolist())
        done[ready] = True
    return order
