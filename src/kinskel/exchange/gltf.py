"""glTF 2.0 (``.gltf`` with embedded or external buffers, ``.glb``): skinned and morph-target animations
sampled to frames (:func:`load`), and a rig written as ``.glb`` (:func:`export_rig`).

The reader evaluates what a viewer would show: node TRS channels sampled with LINEAR (quaternion slerp),
STEP or CUBICSPLINE interpolation, world matrices down the node tree, morph targets weighted by the
``weights`` channel, then linear blend skinning (joint world matrix x inverse bind matrix, weighted by
``JOINTS_n``/``WEIGHTS_n``). As the specification says, a skinned mesh takes only its joints' transforms;
an unskinned one takes its node's world transform. Every mesh primitive of the scene that draws triangles
becomes part of one surface.

Files split vertices along UV seams and normal creases; the reader welds vertices that are at the same
position (within ``weld_tolerance`` x the bounding-box diagonal) in every frame, so the surface is
connected, and keeps the map back: ``meta['vertex_map'][i]`` is the welded vertex of the file's vertex i
(file vertices numbered through the primitives in order).
"""

from __future__ import annotations

import base64
import json
import urllib.parse
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..animation import Animation
from ..errors import FormatError, InputError, KinskelError
from ..geometry import linear_blend_skinning, vertex_normals

__all__ = ["load", "read", "sample_channel", "quaternion_matrices", "weld_by_position", "export_rig",
           "matrices_to_quaternions", "READERS", "RIG_WRITERS"]

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
               5126: np.float32}
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_NORMALISE = {np.int8: 127.0, np.uint8: 255.0, np.int16: 32767.0, np.uint16: 65535.0}
_TRIANGLES, _STRIP, _FAN = 4, 5, 6


# ----------------------------------------------------------------------------------------- file access
def _pygltflib():
    # lazy: pygltflib takes about 0.1 s to import and only glTF files need it
    import pygltflib

    return pygltflib


class _File:
    """A parsed glTF document and lazy access to its buffers and accessors."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.doc = _pygltflib().GLTF2().load(str(path))
        except Exception as exc:  # noqa: BLE001 - pygltflib raises many kinds on malformed input
            raise FormatError(f"{path}: not a readable glTF file ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'malformed'})") from None
        if self.doc is None:
            raise FormatError(f"{path}: not a readable glTF file")
        version = getattr(self.doc.asset, "version", None) if self.doc.asset else None
        if version is None or not str(version).startswith("2"):
            raise FormatError(f"{path}: glTF version {version!r}; only glTF 2.0 is read")
        required = set(self.doc.extensionsRequired or [])
        unsupported = required - {"KHR_mesh_quantization", "KHR_materials_unlit", "KHR_texture_transform"}
        if unsupported:
            raise FormatError(f"{path}: needs the glTF extension(s) {', '.join(sorted(unsupported))}, which "
                              "kinskel does not read")
        self._buffers: dict[int, bytes] = {}

    def buffer(self, index: int) -> bytes:
        if index in self._buffers:
            return self._buffers[index]
        try:
            info = self.doc.buffers[index]
        except (IndexError, TypeError):
            raise FormatError(f"{self.path}: buffer {index} does not exist") from None
        uri = info.uri
        if uri is None:
            data = self.doc.binary_blob()
            if data is None:
                raise FormatError(f"{self.path}: buffer {index} has no uri and the file no binary chunk")
        elif uri.startswith("data:"):
            try:
                data = base64.b64decode(uri.split(",", 1)[1], validate=False)
            except (IndexError, ValueError):
                raise FormatError(f"{self.path}: buffer {index} has a malformed data URI") from None
        else:
            external = self.path.parent / urllib.parse.unquote(uri)
            try:
                data = external.read_bytes()
            except OSError:
                raise FormatError(f"{self.path}: buffer {index}: external file {external.name!r} cannot be "
                                  "read") from None
        if info.byteLength is not None and len(data) < info.byteLength:
            raise FormatError(f"{self.path}: buffer {index} is truncated: {len(data)} bytes of "
                              f"{info.byteLength}")
        self._buffers[index] = bytes(data)
        return self._buffers[index]

    def accessor(self, index: int) -> np.ndarray:
        """(count, width) array of an accessor (floats for normalised integers), sparse values applied."""
        try:
            acc = self.doc.accessors[index]
        except (IndexError, TypeError):
            raise FormatError(f"{self.path}: accessor {index} does not exist") from None
        where = f"{self.path}: accessor {index}"
        if acc.componentType not in _COMPONENTS or acc.type not in _WIDTHS:
            raise FormatError(f"{where}: unknown component type {acc.componentType} or type {acc.type!r}")
        dtype = np.dtype(_COMPONENTS[acc.componentType]).newbyteorder("<")
        width = _WIDTHS[acc.type]
        count = int(acc.count)
        if acc.bufferView is None:
            values = np.zeros((count, width), dtype=dtype)
        else:
            values = self._view(acc.bufferView, acc.byteOffset or 0, dtype, count, width, where)
        if acc.sparse is not None and acc.sparse.count:
            values = values.copy()
            sparse = acc.sparse
            k = int(sparse.count)
            rows = self._view(sparse.indices.bufferView, sparse.indices.byteOffset or 0,
                              np.dtype(_COMPONENTS[sparse.indices.componentType]).newbyteorder("<"), k, 1,
                              where + " sparse indices").reshape(-1).astype(np.int64)
            if rows.max(initial=0) >= count:
                raise FormatError(f"{where}: sparse index out of range")
            values[rows] = self._view(sparse.values.bufferView, sparse.values.byteOffset or 0, dtype, k,
                                      width, where + " sparse values")
        if acc.normalized and dtype.type in _NORMALISE:
            return np.maximum(values.astype(np.float64) / _NORMALISE[dtype.type], -1.0)
        return values

    def _view(self, view_index, offset, dtype, count, width, where) -> np.ndarray:
        try:
            view = self.doc.bufferViews[view_index]
        except (IndexError, TypeError):
            raise FormatError(f"{where}: buffer view {view_index} does not exist") from None
        data = self.buffer(view.buffer)
        element = dtype.itemsize * width
        stride = view.byteStride or element
        start = (view.byteOffset or 0) + offset
        needed = 0 if count == 0 else stride * (count - 1) + element
        if offset + needed > view.byteLength or start + needed > len(data):
            raise FormatError(f"{where}: reads past the end of its buffer (truncated file?)")
        if count == 0:
            return np.zeros((0, width), dtype=dtype)
        array = np.ndarray((count, width), dtype=dtype, buffer=data, offset=start,
                           strides=(stride, dtype.itemsize))
        return array.copy()

    def node(self, index: int):
        try:
            return self.doc.nodes[index]
        except (IndexError, TypeError):
            raise FormatError(f"{self.path}: node {index} does not exist") from None


# ----------------------------------------------------------------------------------------- sampling
def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of unit quaternions ``q`` (..., 4) in glTF order (x, y, z, w)."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def _slerp(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    dot = np.sum(a * b, axis=-1)
    b = np.where(dot[:, None] < 0, -b, b)  # the shorter way round
    dot = np.abs(dot)
    close = dot > 0.9995
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    safe = np.where(close, 1.0, sin)
    wa = np.where(close, 1 - u, np.sin((1 - u) * theta) / safe)
    wb = np.where(close, u, np.sin(u * theta) / safe)
    out = wa[:, None] * a + wb[:, None] * b
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def sample_channel(key_times, values, interpolation: str, times, rotation: bool = False) -> np.ndarray:
    """Sample one animation channel at ``times``.

    Parameters
    ----------
    key_times : (K,) float
        The sampler's input, increasing.
    values : (K, c) or, for CUBICSPLINE, (3K, c) float
        The sampler's output (for CUBICSPLINE: in-tangent, value, out-tangent of every key).
    interpolation : {'LINEAR', 'STEP', 'CUBICSPLINE'}
    times : (T,) float
        Before the first key the first value holds, after the last the last.
    rotation : bool
        Quaternions: LINEAR becomes slerp and results are normalised.

    Returns
    -------
    (T, c) float64
    """
    key_times = np.asarray(key_times, dtype=np.float64).reshape(-1)
    values = np.asarray(values, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    cubic = interpolation == "CUBICSPLINE"
    if cubic:
        tangent_in, points, tangent_out = values[0::3], values[1::3], values[2::3]
    else:
        points = values
    K = len(key_times)
    if K == 1:
        return np.repeat(points[:1], len(times), axis=0)
    k = np.clip(np.searchsorted(key_times, times, side="right") - 1, 0, K - 2)
    span = key_times[k + 1] - key_times[k]
    u = np.clip((times - key_times[k]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    if interpolation == "STEP":
        out = points[np.where(times >= key_times[k + 1], k + 1, k)]
    elif cubic:
        u2, u3 = u * u, u * u * u
        h00, h10 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u
        h01, h11 = -2 * u3 + 3 * u2, u3 - u2
        out = (h00[:, None] * points[k] + (h10 * span)[:, None] * tangent_out[k]
               + h01[:, None] * points[k + 1] + (h11 * span)[:, None] * tangent_in[k + 1])
    elif rotation:
        out = _slerp(points[k], points[k + 1], u)
    else:
        out = (1 - u)[:, None] * points[k] + u[:, None] * points[k + 1]
    if rotation:
        out = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return out


def _trs_matrices(translation, rotation, scale) -> np.ndarray:
    """(T, 4, 4) local matrices T @ R @ S of (T, 3), (T, 4), (T, 3) arrays."""
    out = np.zeros((len(translation), 4, 4))
    out[:, :3, :3] = quaternion_matrices(rotation) * scale[:, None, :]
    out[:, :3, 3] = translation
    out[:, 3, 3] = 1.0
    return out


def _choose_animation(file: _File, animation):
    animations = file.doc.animations or []
    if not animations:
        if animation is not None:
            raise InputError(f"{file.path}: has no animations (asked for {animation!r})")
        return None, None
    if animation is None:
        return 0, animations[0]
    names = [a.name for a in animations]
    if isinstance(animation, str) and not animation.lstrip("-").isdigit():
        if animation not in names:
            raise InputError(f"{file.path}: no animation named {animation!r} (it has "
                             f"{', '.join(repr(n) for n in names)})")
        index = names.index(animation)
    else:
        index = int(animation)
        if not 0 <= index < len(animations):
            raise InputError(f"{file.path}: animation index {index} out of range ({len(animations)} "
                             "animations)")
    return index, animations[index]


def _key_times(file: _File, anim, fps) -> np.ndarray:
    if anim is None:
        return np.zeros(1)
    inputs = sorted({s.input for s in anim.samplers})
    keys = np.unique(np.concatenate([file.accessor(i).reshape(-1).astype(np.float64) for i in inputs]))
    if fps is not None:
        if not fps > 0:
            raise InputError(f"{file.path}: fps must be positive, got {fps}")
        count = int(np.floor((keys[-1] - keys[0]) * fps + 1e-6)) + 1
        return keys[0] + np.arange(count) / float(fps)
    # the union of the samplers' inputs; float noise can make one key two, keep them 1e-6 s apart
    keep = np.ones(len(keys), dtype=bool)
    keep[1:] = np.diff(keys) > 1e-6
    return keys[keep]


def _node_tracks(file: _File, anim, times) -> dict[tuple[int, str], np.ndarray]:
    tracks: dict[tuple[int, str], np.ndarray] = {}
    if anim is None:
        return tracks
    for number, channel in enumerate(anim.channels):  # a loop over channels, each sampled at all times
        target = channel.target
        if target is None or target.node is None or target.path not in ("translation", "rotation", "scale",
                                                                         "weights"):
            continue
        try:
            sampler = anim.samplers[channel.sampler]
        except (IndexError, TypeError):
            raise FormatError(f"{file.path}: animation channel {number} refers to a missing sampler") from None
        key_times = file.accessor(sampler.input).reshape(-1).astype(np.float64)
        values = file.accessor(sampler.output).astype(np.float64)
        interpolation = sampler.interpolation or "LINEAR"
        if interpolation not in ("LINEAR", "STEP", "CUBICSPLINE"):
            raise FormatError(f"{file.path}: animation sampler {channel.sampler}: unknown interpolation "
                              f"{interpolation!r}")
        per_key = 3 if interpolation == "CUBICSPLINE" else 1
        if len(key_times) == 0 or np.any(np.diff(key_times) < 0):
            raise FormatError(f"{file.path}: animation sampler {channel.sampler}: key times are empty or "
                              "decrease")
        if target.path == "weights":
            if values.size % (len(key_times) * per_key):
                raise FormatError(f"{file.path}: animation sampler {channel.sampler}: {values.size} weights "
                                  f"for {len(key_times)} keys")
            values = values.reshape(len(key_times) * per_key, -1)
        elif len(values) != len(key_times) * per_key:
            raise FormatError(f"{file.path}: animation sampler {channel.sampler}: {len(values)} values for "
                              f"{len(key_times)} keys")
        tracks[(target.node, target.path)] = sample_channel(key_times, values, interpolation, times,
                                                            rotation=target.path == "rotation")
    return tracks


def _world_matrices(file: _File, roots, tracks, n_times) -> tuple[dict[int, np.ndarray], list[int]]:
    """(T, 4, 4) world matrix of every node under ``roots``, and the nodes in tree order."""
    world: dict[int, np.ndarray] = {}
    order: list[int] = []
    stack = [(root, None) for root in reversed(roots)]
    while stack:  # a walk over the node tree (tens of nodes), every step vectorised over frames
        index, parent = stack.pop()
        if index in world:
            raise FormatError(f"{file.path}: node {index} appears twice in the scene tree")
        node = file.node(index)
        if node.matrix is not None and not any((index, p) in tracks for p in ("translation", "rotation",
                                                                              "scale")):
            local = np.broadcast_to(np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T,
                                    (n_times, 4, 4))
        else:
            t = tracks.get((index, "translation"), np.broadcast_to(node.translation or [0.0, 0.0, 0.0],
                                                                   (n_times, 3)))
            r = tracks.get((index, "rotation"), np.broadcast_to(node.rotation or [0.0, 0.0, 0.0, 1.0],
                                                                (n_times, 4)))
            s = tracks.get((index, "scale"), np.broadcast_to(node.scale or [1.0, 1.0, 1.0], (n_times, 3)))
            local = _trs_matrices(np.asarray(t, float), np.asarray(r, float), np.asarray(s, float))
        world[index] = local if parent is None else world[parent] @ local
        order.append(index)
        stack.extend((child, index) for child in reversed(node.children or []))
    return world, order


# ----------------------------------------------------------------------------------------- geometry
def _triangles(file: _File, primitive, n_vertices: int, where: str) -> np.ndarray | None:
    mode = _TRIANGLES if primitive.mode is None else primitive.mode
    if mode not in (_TRIANGLES, _STRIP, _FAN):
        return None  # points and lines have no surface
    if primitive.indices is None:
        corners = np.arange(n_vertices, dtype=np.int64)
    else:
        corners = file.accessor(primitive.indices).reshape(-1).astype(np.int64)
    if mode == _TRIANGLES:
        if len(corners) % 3:
            raise FormatError(f"{where}: {len(corners)} indices is not a whole number of triangles")
        faces = corners.reshape(-1, 3)
    elif mode == _STRIP:
        k = np.arange(len(corners) - 2)
        faces = np.stack([corners[k], corners[k + 1 + k % 2], corners[k + 2 - k % 2]], axis=1)
    else:
        k = np.arange(1, len(corners) - 1)
        faces = np.stack([np.full(len(k), corners[0]), corners[k], corners[k + 1]], axis=1)
    if len(faces) and (faces.min() < 0 or faces.max() >= n_vertices):
        raise FormatError(f"{where}: an index refers to a vertex that does not exist ({n_vertices} vertices)")
    return faces


def _morph_weights(file: _File, mesh, node_index, node, n_targets, tracks, n_times, where) -> np.ndarray:
    animated = tracks.get((node_index, "weights"))
    if animated is not None:
        if animated.shape[1] != n_targets:
            raise FormatError(f"{where}: the weights channel has {animated.shape[1]} weights for "
                              f"{n_targets} morph targets")
        return animated
    node_weights = getattr(node, "weights", None)  # pygltflib drops it; read it when there
    default = node_weights if node_weights is not None else mesh.weights
    default = np.zeros(n_targets) if default is None else np.asarray(default, dtype=np.float64)
    if len(default) != n_targets:
        raise FormatError(f"{where}: {len(default)} default weights for {n_targets} morph targets")
    return np.broadcast_to(default, (n_times, n_targets))


def _skin_matrices(file: _File, node, world, n_times, where) -> tuple[np.ndarray, int]:
    try:
        skin = file.doc.skins[node.skin]
    except (IndexError, TypeError):
        raise FormatError(f"{where}: skin {node.skin} does not exist") from None
    joints = list(skin.joints or [])
    if not joints:
        raise FormatError(f"{where}: skin {node.skin} has no joints")
    missing = [j for j in joints if j not in world]
    if missing:
        raise FormatError(f"{where}: joint node {missing[0]} is not in the scene")
    if skin.inverseBindMatrices is None:
        inverse_bind = np.broadcast_to(np.eye(4), (len(joints), 4, 4))
    else:
        ibm = file.accessor(skin.inverseBindMatrices)
        if ibm.shape != (len(joints), 16):
            raise FormatError(f"{where}: {len(ibm)} inverse bind matrices for {len(joints)} joints")
        inverse_bind = ibm.astype(np.float64).reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
    joint_world = np.stack([world[j] for j in joints], axis=1)  # (T, J, 4, 4)
    return joint_world @ inverse_bind, len(joints)


def _influences(file: _File, attributes, n_vertices, n_joints, where) -> tuple[np.ndarray, np.ndarray]:
    joint_sets, weight_sets = [], []
    for k in range(8):
        j, w = getattr(attributes, f"JOINTS_{k}", None), getattr(attributes, f"WEIGHTS_{k}", None)
        if j is None or w is None:
            break
        joint_sets.append(file.accessor(j).astype(np.int64))
        weight_sets.append(file.accessor(w).astype(np.float64))
    if not joint_sets:
        raise FormatError(f"{where}: a skinned mesh without JOINTS_0/WEIGHTS_0")
    joints, weights = np.concatenate(joint_sets, axis=1), np.concatenate(weight_sets, axis=1)
    if len(joints) != n_vertices or len(weights) != n_vertices:
        raise FormatError(f"{where}: joints or weights for {len(joints)} vertices, POSITION has {n_vertices}")
    used = weights != 0
    if np.any(used & ((joints < 0) | (joints >= n_joints))):
        raise FormatError(f"{where}: a vertex weight refers to joint {int(joints[used].max())} of a skin of "
                          f"{n_joints}")
    joints = np.where(used, joints, 0)
    total = weights.sum(axis=1, keepdims=True)
    weights = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)
    return joints, weights


def _primitive_triangles(file, primitive, where) -> tuple[np.ndarray, np.ndarray] | None:
    """The POSITION (n, 3) and triangles of a primitive, or None when it draws no triangles."""
    attributes = primitive.attributes
    if attributes is None or attributes.POSITION is None:
        raise FormatError(f"{where}: no POSITION attribute")
    positions = file.accessor(attributes.POSITION).astype(np.float64)
    if positions.shape[1] != 3:
        raise FormatError(f"{where}: POSITION is not VEC3")
    faces = _triangles(file, primitive, len(positions), where)
    return None if faces is None else (positions, faces)


def _primitive_frames(file, mesh_index, primitive, positions, node_index, node, world, tracks, times, where,
                      frames):
    """Write the positions of one primitive in every frame into ``frames`` (T, n, 3)."""
    attributes = primitive.attributes
    n = len(positions)
    T = len(times)
    mesh = file.doc.meshes[mesh_index]
    targets = [t for t in (primitive.targets or [])]
    deltas = []
    for k, target in enumerate(targets):
        index = target.get("POSITION") if isinstance(target, dict) else getattr(target, "POSITION", None)
        delta = np.zeros((n, 3)) if index is None else file.accessor(index).astype(np.float64)
        if delta.shape != (n, 3):
            raise FormatError(f"{where}: morph target {k} moves {len(delta)} vertices, POSITION has {n}")
        deltas.append(delta)
    weights = _morph_weights(file, mesh, node_index, node, len(deltas), tracks, T, where) if deltas else None
    deltas = np.stack(deltas) if deltas else None
    skinned = node.skin is not None
    if skinned:
        skin, n_joints = _skin_matrices(file, node, world, T, where)
        joints, joint_weights = _influences(file, attributes, n, n_joints, where)
    homogeneous = np.ones((n, 4))
    for t in range(T):  # one vectorised evaluation of all vertices per frame
        if weights is None:
            rest = positions
        else:
            active = np.flatnonzero(weights[t])  # often few targets are on at a time
            rest = positions + np.tensordot(weights[t][active], deltas[active], 1)
        if skinned:  # frame by frame: morph targets change the rest shape, and memory stays O(n)
            frames[t] = linear_blend_skinning(rest, joints, joint_weights, skin[t:t + 1])[0]
        else:
            homogeneous[:, :3] = rest
            frames[t] = homogeneous @ world[node_index][t][:3, :].T


# ----------------------------------------------------------------------------------------- welding
def weld_by_position(vertices: np.ndarray, tolerance: float) -> np.ndarray:
    """Merge vertices that stay within ``tolerance`` of each other in every frame.

    Parameters
    ----------
    vertices : (T, n, 3) float
    tolerance : float
        Absolute distance; 0 merges exact duplicates only.

    Returns
    -------
    (n,) int64 ``vertex_map``: the welded index of every vertex. Welded vertices are numbered in the
    order of their first file vertex.
    """
    n = vertices.shape[1]
    if tolerance > 0:
        from scipy.spatial import cKDTree  # 0.2 s to import: only when a glTF is read

        pairs = cKDTree(vertices[0]).query_pairs(tolerance, output_type="ndarray")
    else:
        _, inverse = np.unique(vertices[0], axis=0, return_inverse=True)
        order = np.argsort(inverse.reshape(-1), kind="stable")
        same = inverse.reshape(-1)[order][1:] == inverse.reshape(-1)[order][:-1]
        pairs = np.stack([order[:-1][same], order[1:][same]], axis=1)
    if len(pairs) and len(vertices) > 1:
        apart = np.linalg.norm(vertices[:, pairs[:, 0]] - vertices[:, pairs[:, 1]], axis=2).max(axis=0)
        pairs = pairs[apart <= tolerance]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) \
        else coo_matrix((n, n))
    _, component = connected_components(graph, directed=False)
    first = np.full(component.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, component, np.arange(n))
    rank = np.empty_like(first)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[component].astype(np.int64)


# ----------------------------------------------------------------------------------------- reader
def read(path, animation=None, fps: float | None = None, scene: int | None = None, dtype=np.float64):
    """Evaluate a glTF file's meshes over an animation, without welding.

    Returns
    -------
    vertices : (T, N, 3) ``dtype``, every file vertex of every drawn triangle primitive
    faces : (m, 3) int64
    times : (T,) float64 seconds
    info : dict with the animation's ``index`` and ``name`` and the ``animations`` names
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    file = _File(path)
    try:
        return _read(file, animation, fps, scene, dtype)
    except KinskelError:
        raise
    except (AttributeError, TypeError, KeyError, IndexError, ValueError, OverflowError) as exc:
        # pygltflib takes the JSON as it is: a field of the wrong type or a null where an object belongs
        # surfaces as one of these wherever it is used
        detail = str(exc).splitlines()[0] if str(exc) else "malformed"
        raise FormatError(f"{path}: malformed glTF document ({type(exc).__name__}: {detail})") from None


def _read(file: _File, animation, fps, scene, dtype):
    path, doc = file.path, file.doc
    index, anim = _choose_animation(file, animation)
    times = _key_times(file, anim, fps)
    tracks = _node_tracks(file, anim, times)
    scenes = doc.scenes or []
    if scene is None:
        scene = doc.scene if doc.scene is not None else 0
    if scenes:
        if not 0 <= scene < len(scenes):
            raise InputError(f"{path}: scene {scene} out of range ({len(scenes)} scenes)")
        roots = list(scenes[scene].nodes or [])
    else:
        children = {c for n in doc.nodes for c in (n.children or [])}
        roots = [i for i in range(len(doc.nodes)) if i not in children]
    world, order = _world_matrices(file, roots, tracks, len(times))
    drawn = []  # (node, mesh, primitive, positions, triangles) of every triangle primitive in the scene
    for node_index in order:
        node = doc.nodes[node_index]
        if node.mesh is None:
            continue
        try:
            mesh = doc.meshes[node.mesh]
        except (IndexError, TypeError):
            raise FormatError(f"{path}: node {node_index} refers to mesh {node.mesh}, which does not exist") \
                from None
        for p, primitive in enumerate(mesh.primitives or []):
            if primitive.extensions and "KHR_draco_mesh_compression" in primitive.extensions:
                raise FormatError(f"{path}: mesh {node.mesh} is Draco-compressed, which kinskel does not read")
            where = f"{path}: mesh {node.mesh} primitive {p}"
            geometry = _primitive_triangles(file, primitive, where)
            if geometry is not None:
                drawn.append((node_index, node, primitive, *geometry, where))
    if not drawn:
        raise FormatError(f"{path}: the scene has no triangle meshes")
    # one array for all frames of all primitives, each primitive evaluated into its columns
    vertices = np.empty((len(times), sum(len(d[3]) for d in drawn), 3), dtype=dtype)
    faces, offset = [], 0
    for node_index, node, primitive, positions, triangles, where in drawn:
        n = len(positions)
        _primitive_frames(file, node.mesh, primitive, positions, node_index, node, world, tracks, times,
                          where, vertices[:, offset:offset + n])
        faces.append(triangles + offset)
        offset += n
    info = {"index": index, "name": None if anim is None else anim.name,
            "animations": [a.name for a in doc.animations or []]}
    info.update(_drawing(file, [(d[2], len(d[3]), len(d[4]), d[5]) for d in drawn]))
    return vertices, np.concatenate(faces), times, info


def _drawing(file: _File, primitives) -> dict:
    """What the file draws its surface with: ``uv`` (N, 2) float32 TEXCOORD_0 of every file vertex (None
    when no primitive has one; zeros for a primitive without), ``face_material`` (m,) int64 material of
    every triangle (-1: none) and ``materials`` (:func:`_material_arrays`, or None without materials).
    ``primitives`` lists (primitive, vertex count, triangle count, where) in file order."""
    uvs, face_material = [], []
    for primitive, n, m, where in primitives:  # a loop over primitives
        accessor = getattr(primitive.attributes, "TEXCOORD_0", None)
        uv = None if accessor is None else file.accessor(accessor)
        if uv is not None and uv.shape != (n, 2):
            raise FormatError(f"{where}: TEXCOORD_0 has shape {uv.shape}, POSITION has {n} vertices")
        uvs.append(uv)
        face_material.append(np.full(m, -1 if primitive.material is None else int(primitive.material)))
    if all(uv is None for uv in uvs):
        return {"uv": None, "face_material": None, "materials": None}
    uv = np.concatenate([np.zeros((p[1], 2)) if u is None else u for u, p in zip(uvs, primitives)])
    return {"uv": uv.astype(np.float32), "face_material": np.concatenate(face_material).astype(np.int64),
            "materials": _material_arrays(file) if file.doc.materials else None}


def _material_arrays(file: _File) -> dict[str, np.ndarray]:
    """The file's materials with their textures, samplers and images, as arrays an .npz holds:
    ``materials`` a JSON string (lists ``materials``, ``textures``, ``samplers``, ``images`` without their
    data, and the ``extensionsUsed``) and ``image_K`` (bytes,) uint8 the data of image K."""
    doc = file.doc
    images, data = [], {}
    for k, image in enumerate(doc.images or []):  # a loop over images
        raw, mime = _image_bytes(file, image, k)
        images.append({"name": image.name, "mimeType": mime})
        data[f"image_{k}"] = np.frombuffer(raw, dtype=np.uint8)
    used = sorted(set(doc.extensionsUsed or []) - {"KHR_mesh_quantization"})
    description = {"materials": [m.to_dict() for m in doc.materials or []],
                   "textures": [t.to_dict() for t in doc.textures or []],
                   "samplers": [s.to_dict() for s in doc.samplers or []], "images": images,
                   "extensionsUsed": used}
    return {"materials": np.array(json.dumps(description)), **data}


def _image_bytes(file: _File, image, k: int) -> tuple[bytes, str]:
    """The encoded data (PNG, JPEG...) of image ``k`` and its MIME type, wherever the file keeps it."""
    uri = image.uri
    if image.bufferView is not None:
        view = file.doc.bufferViews[image.bufferView]
        start = view.byteOffset or 0
        raw = file.buffer(view.buffer)[start:start + view.byteLength]
    elif uri and uri.startswith("data:"):
        raw = base64.b64decode(uri.split(",", 1)[1])
    elif uri:
        try:
            raw = (file.path.parent / urllib.parse.unquote(uri)).read_bytes()
        except OSError:
            raise FormatError(f"{file.path}: image {k}: external file {uri!r} cannot be read") from None
    else:
        raise FormatError(f"{file.path}: image {k} has neither a uri nor a buffer view")
    mime = image.mimeType or ("image/png" if raw[:4] == b"\x89PNG" else "image/jpeg")
    return raw, mime


def load(path, animation=None, fps: float | None = None, weld: bool = True, weld_tolerance: float = 1e-7,
         scene: int | None = None, **_options) -> Animation:
    """Read a glTF 2.0 animation as frames.

    Parameters
    ----------
    path : str or Path
        ``.gltf`` (embedded or external buffers) or ``.glb``.
    animation : str or int, optional
        The animation to sample, by name or index (default: the first). A file without animations gives
        its rest pose as one frame.
    fps : float, optional
        Sample at this rate from the first key time to the last; default: at the file's own key times
        (the union of the animation's sampler inputs).
    weld : bool
        Merge vertices split for seams and normals (same position in every frame).
    weld_tolerance : float
        Relative to the bounding-box diagonal of frame 0.
    scene : int, optional
        Default: the file's default scene.

    Returns
    -------
    Animation with ``times`` and ``meta``: ``vertex_map`` (file vertex -> welded vertex), ``animation``
    (name), ``animation_index``, ``animations`` (all names); and when the file has TEXCOORD_0, ``uvs``: a
    dict of arrays (an .npz holds it; :func:`export_rig` draws the rig with it) with ``uv`` (N, 2) per file
    vertex, ``vertex_map`` (N,), ``faces`` (m, 3) the file's triangles of file vertices, ``face_material``
    (m,) (-1: none), and, when the file has materials, ``materials`` (a JSON string) and ``image_K``.

    Examples
    --------
    >>> walk = load("CesiumMan.gltf")  # doctest: +SKIP
    >>> walk.vertices.shape, walk.meta["vertex_map"].shape  # doctest: +SKIP
    ((49, 2338, 3), (3273,))
    """
    vertices, faces, times, info = read(path, animation=animation, fps=fps, scene=scene, dtype=np.float32)
    n = vertices.shape[1]
    if weld:
        diagonal = float(np.linalg.norm(vertices[0].max(axis=0) - vertices[0].min(axis=0)))
        vertex_map = weld_by_position(vertices, weld_tolerance * diagonal)
    else:
        vertex_map = np.arange(n, dtype=np.int64)
    n_welded = int(vertex_map.max()) + 1
    representative = np.full(n_welded, n, dtype=np.int64)
    np.minimum.at(representative, vertex_map, np.arange(n))
    file_faces = faces
    faces = vertex_map[faces]
    degenerate = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    if weld and n_welded < n:
        vertices = vertices[:, representative]
    result = Animation(vertices, faces[~degenerate],
                       source=str(path), times=times)
    result.meta.update({"vertex_map": vertex_map, "animation": info["name"],
                        "animation_index": info["index"], "animations": info["animations"]})
    if info["uv"] is not None:
        result.meta["uvs"] = {"uv": info["uv"], "vertex_map": vertex_map, "faces": file_faces,
                              "face_material": info["face_material"], **(info["materials"] or {})}
    return result


# ----------------------------------------------------------------------------------------- rig writer
# Layout: node 0 holds the mesh and the skin; nodes 1..J are the joints (joint j is node j + 1), nested as
# :attr:`Rig.parents` says, each at its rest frame relative to its parent's (:attr:`Rig.rest_local_matrices`:
# the pivot, and the rest axes with Y along the bone, so Blender's bones lie along the limbs). The inverse
# bind matrices undo the rest frames. One animation (``name``) has a rotation channel for every joint node
# and a translation channel for the root (and, for a rig with free bones, for every joint), sampled
# (LINEAR) at the frame times.
_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def matrices_to_quaternions(R: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) of rotations (..., 3, 3), sign-continuous along axis 0."""
    shape = R.shape[:-2]
    from scipy.spatial.transform import Rotation  # 0.2 s to import: only when a glTF is written

    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(shape + (4,))
    if q.ndim >= 2 and len(q) > 1:  # flip to the hemisphere of the previous frame (no long-way slerp)
        for t in range(1, len(q)):  # each frame's sign depends on the previous one's
            flip = np.sum(q[t] * q[t - 1], axis=-1) < 0
            q[t] = np.where(flip[..., None], -q[t], q[t])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


class _Blob:
    """The binary chunk: aligned buffer views and accessors."""

    def __init__(self, gltf):
        self.gltf = gltf
        self.data = bytearray()

    def view(self, raw: bytes, target=None) -> int:
        """A buffer view of ``raw``, 4-byte aligned; returns its index."""
        while len(self.data) % 4:
            self.data.append(0)
        view = _pygltflib().BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(raw), target=target)
        self.data += raw
        self.gltf.bufferViews.append(view)
        return len(self.gltf.bufferViews) - 1

    def add(self, array: np.ndarray, component: int, kind: str, target=None, bounds=False) -> int:
        gl = _pygltflib()
        array = np.ascontiguousarray(array)
        count = array.shape[0]
        accessor = gl.Accessor(bufferView=self.view(array.tobytes(), target), componentType=component,
                               count=count, type=kind)
        if bounds:
            flat = array.reshape(count, -1)
            accessor.min = flat.min(axis=0).astype(float).tolist()
            accessor.max = flat.max(axis=0).astype(float).tolist()
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1


def export_rig(rig, path, transforms=None, times=None, name: str = "kinskel", uvs=None) -> Path:
    """Write a :class:`kinskel.rig.Rig` as a ``.glb``: the rest mesh skinned to the joint hierarchy, and
    its animation.

    Parameters
    ----------
    rig : Rig
    path : str or Path
    transforms : (T, J, 4, 4), optional, bone transforms to animate with (default: the rig's own motion;
        pass :func:`kinskel.rig.pose_transforms` for a re-posed animation)
    times : (T,) seconds, optional (default: the rig's times, or 24 fps for other transforms)
    name : str, of the mesh node; the mesh is ``NAME_mesh``, the skin ``NAME_rig`` (Blender names the
        armature after it) and the animation ``NAME_motion``, so each is found by its name
    uvs : dict of arrays, optional, the input's own drawing (``Animation.meta['uvs']`` of :func:`load`, or
        a result folder's ``uvs.npz``): the mesh is then written on the file's vertices (each skinned as
        its welded vertex) and triangles, with TEXCOORD_0 and the file's materials

    Returns
    -------
    The path written.
    """
    gl = _pygltflib()
    transforms = rig.transforms if transforms is None else np.asarray(transforms, dtype=np.float64)
    if times is None:
        times = rig.times if len(transforms) == rig.n_frames else np.arange(len(transforms)) / 24.0
    times = np.asarray(times, dtype=np.float64)
    if len(transforms) == 1:  # an animation sampler needs an increasing input; one frame is held for 1/24 s
        transforms = np.concatenate([transforms, transforms])
        times = np.array([times[0], times[0] + 1.0 / 24.0])
    gltf = gl.GLTF2(asset=gl.Asset(version="2.0", generator="kinskel"))
    blob = _Blob(gltf)
    _add_skinned_mesh(gltf, blob, rig, name, uvs)
    _add_joints(gltf, blob, rig, name)
    _add_animation(gltf, blob, rig, transforms, times, name)
    while len(blob.data) % 4:
        blob.data.append(0)
    gltf.buffers.append(gl.Buffer(byteLength=len(blob.data)))
    gltf.set_binary_blob(bytes(blob.data))
    path = Path(path)
    gltf.save_binary(str(path))
    return path


def _add_skinned_mesh(gltf, blob: _Blob, rig, name: str, uvs=None) -> None:
    """Node 0: the rest mesh with normals and its (at most 4) joint influences per vertex; with ``uvs``
    (see :func:`export_rig`) on the file's own vertices, with TEXCOORD_0, a primitive per material."""
    gl = _pygltflib()
    weights = rig.weights.astype(np.float32)
    weights /= weights.sum(axis=1, keepdims=True)
    columns = {"POSITION": rig.rest_vertices.astype(np.float32),
               "NORMAL": vertex_normals(rig.rest_vertices, rig.faces).astype(np.float32),
               "JOINTS_0": np.where(weights > 0, rig.indices, 0).astype(np.uint16), "WEIGHTS_0": weights}
    groups = [(rig.faces, None)]
    if uvs is not None:
        vertex_map = _check_uvs(uvs, len(rig.rest_vertices))
        columns = {key: value[vertex_map] for key, value in columns.items()}
        columns["TEXCOORD_0"] = np.asarray(uvs["uv"], dtype=np.float32)
        groups = _material_groups(uvs, vertex_map)
        materials = _add_materials(gltf, blob, uvs)
        groups = [(faces, m if 0 <= m < materials else None) for faces, m in groups]
    kinds = {"POSITION": ("VEC3", _FLOAT), "NORMAL": ("VEC3", _FLOAT), "JOINTS_0": ("VEC4", _USHORT),
             "WEIGHTS_0": ("VEC4", _FLOAT), "TEXCOORD_0": ("VEC2", _FLOAT)}
    attributes = gl.Attributes(**{key: blob.add(value, kinds[key][1], kinds[key][0], _ARRAY_BUFFER,
                                                bounds=key == "POSITION") for key, value in columns.items()})
    primitives = [gl.Primitive(attributes=attributes, mode=4, material=material,
                               indices=blob.add(faces.astype(np.uint32).reshape(-1), _UINT, "SCALAR",
                                                _ELEMENT_ARRAY_BUFFER)) for faces, material in groups]
    gltf.meshes.append(gl.Mesh(name=f"{name}_mesh", primitives=primitives))
    gltf.nodes.append(gl.Node(name=name, mesh=0, skin=0))


def _check_uvs(uvs, n_vertices: int) -> np.ndarray:
    """The (N,) int64 ``vertex_map`` of ``uvs``, checked against the rig's ``n_vertices`` and its UVs."""
    vertex_map = np.asarray(uvs["vertex_map"], dtype=np.int64).reshape(-1)
    if len(vertex_map) == 0 or vertex_map.min() < 0 or vertex_map.max() >= n_vertices:
        raise InputError(f"uvs: the vertex map does not map onto the rig's {n_vertices} vertices")
    if np.shape(uvs["uv"]) != (len(vertex_map), 2):
        raise InputError(f"uvs: uv has shape {np.shape(uvs['uv'])}, the vertex map {len(vertex_map)} vertices")
    return vertex_map


def _material_groups(uvs, vertex_map: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """The file's triangles (k, 3) of each material, in material order (-1 first), without those that
    welding made degenerate (the rig does not have them either)."""
    faces = np.asarray(uvs["faces"], dtype=np.int64).reshape(-1, 3)
    welded = vertex_map[faces]
    keep = (welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2]) & (welded[:, 0] != welded[:, 2])
    material = np.asarray(uvs.get("face_material", np.full(len(faces), -1)), dtype=np.int64)[keep]
    faces = faces[keep]
    return [(faces[material == m], int(m)) for m in np.unique(material)]


def _add_materials(gltf, blob: _Blob, uvs) -> int:
    """Copy the materials, textures, samplers and images of ``uvs`` (see :func:`_material_arrays`) into
    ``gltf``, the images into the binary chunk; returns the number of materials."""
    if "materials" not in uvs:
        return 0
    gl = _pygltflib()
    description = json.loads(str(np.asarray(uvs["materials"])))
    for k, image in enumerate(description["images"]):  # a loop over images
        raw = np.asarray(uvs[f"image_{k}"], dtype=np.uint8).tobytes()
        gltf.images.append(gl.Image(name=image.get("name"), mimeType=image["mimeType"], bufferView=blob.view(raw)))
    gltf.samplers = [gl.Sampler.from_dict(s) for s in description["samplers"]]
    gltf.textures = [gl.Texture.from_dict(t) for t in description["textures"]]
    gltf.materials = [gl.Material.from_dict(m) for m in description["materials"]]
    if description.get("extensionsUsed"):
        gltf.extensionsUsed = list(description["extensionsUsed"])
    return len(gltf.materials)


def _add_joints(gltf, blob: _Blob, rig, name: str) -> None:
    """Nodes 1..J (the joints at their rest offsets), the skin with its inverse bind matrices, the scene."""
    gl = _pygltflib()
    J = rig.n_joints
    inverse_bind = np.linalg.inv(rig.joint_frames).transpose(0, 2, 1).astype(np.float32)  # column-major
    ibm = blob.add(inverse_bind.reshape(J, 16), _FLOAT, "MAT4")
    rest = rig.rest_local_matrices
    turns = matrices_to_quaternions(rest[:, :3, :3])
    for j, children in enumerate(rig.children):
        gltf.nodes.append(gl.Node(name=rig.joint_names[j], translation=rest[j, :3, 3].astype(float).tolist(),
                                  rotation=turns[j].astype(float).tolist(),
                                  children=[c + 1 for c in children] or None))
    roots = [j + 1 for j in range(J) if rig.parents[j] < 0]
    gltf.skins.append(gl.Skin(name=f"{name}_rig", inverseBindMatrices=ibm, joints=list(range(1, J + 1)),
                              skeleton=roots[0] if len(roots) == 1 else None))
    gltf.scenes.append(gl.Scene(nodes=[0] + roots))
    gltf.scene = 0


def _add_animation(gltf, blob: _Blob, rig, transforms: np.ndarray, times: np.ndarray, name: str) -> None:
    """A rotation channel for every joint node, and a translation channel for the root (every joint
    when the rig's bones are free), sampled at ``times`` (T,)."""
    gl = _pygltflib()
    local, rotations = rig.local_motion(transforms)
    rotations = matrices_to_quaternions(rotations).astype(np.float32)
    translations = local[..., :3, 3].astype(np.float32)
    time_acc = blob.add(times.astype(np.float32), _FLOAT, "SCALAR", bounds=True)
    samplers, channels = [], []
    for j in range(rig.n_joints):  # a loop over joints
        moves = rig.parents[j] < 0 or not getattr(rig, "chain", False)  # a chain's joints only turn
        for path_name, values, kind in (("translation", translations[:, j], "VEC3"),
                                        ("rotation", rotations[:, j], "VEC4"))[0 if moves else 1:]:
            samplers.append(gl.AnimationSampler(input=time_acc, output=blob.add(values, _FLOAT, kind),
                                                interpolation="LINEAR"))
            channels.append(gl.AnimationChannel(
                sampler=len(samplers) - 1, target=gl.AnimationChannelTarget(node=j + 1, path=path_name)))
    gltf.animations.append(gl.Animation(name=f"{name}_motion", samplers=samplers, channels=channels))


READERS = {".gltf": load, ".glb": load}
"""The file extensions this module reads."""
RIG_WRITERS = {".glb": export_rig}
"""The file extensions this module writes a rig as: ``writer(rig, path, transforms=None, times=None)``."""
