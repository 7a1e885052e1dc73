"""A rig as glTF 2.0 binary (``.glb``): the rest mesh skinned to a joint hierarchy, and its animation.

Layout: node 0 holds the mesh and the skin; nodes 1..J are the joints (joint j is node j + 1), nested
as :attr:`Rig.parents` says, each at its pivot's rest offset from its parent with identity rotation. The
inverse bind matrices undo the rest pivots. One animation ("kinskel") has a translation and a rotation
channel for every joint node, sampled (LINEAR) at the frame times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core import Rig

__all__ = ["export", "vertex_normals", "matrices_to_quaternions"]

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) unit area-weighted vertex normals (a unit +Z where a vertex has no area)."""
    v = np.asarray(vertices, dtype=np.float64)
    face_n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    normals = np.zeros_like(v)
    for corner in range(3):
        np.add.at(normals, faces[:, corner], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 1e-30, normals / np.maximum(length, 1e-300), [0.0, 0.0, 1.0])


def matrices_to_quaternions(R: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) of rotations (..., 3, 3), sign-continuous along axis 0."""
    from scipy.spatial.transform import Rotation

    shape = R.shape[:-2]
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(shape + (4,))
    if q.ndim >= 2 and len(q) > 1:  # flip to the hemisphere of the previous frame (no long-way slerp)
        for t in range(1, len(q)):
            flip = np.sum(q[t] * q[t - 1], axis=-1) < 0
            q[t] = np.where(flip[..., None], -q[t], q[t])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


class _Blob:
    """The binary chunk: aligned buffer views and accessors."""

    def __init__(self, gltf):
        self.gltf = gltf
        self.data = bytearray()

    def add(self, array: np.ndarray, component: int, kind: str, target=None, bounds=False) -> int:
        import pygltflib

        array = np.ascontiguousarray(array)
        while len(self.data) % 4:
            self.data.append(0)
        offset = len(self.data)
        self.data += array.tobytes()
        view = pygltflib.BufferView(buffer=0, byteOffset=offset, byteLength=array.nbytes, target=target)
        self.gltf.bufferViews.append(view)
        count = array.shape[0]
        accessor = pygltflib.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=component,
                                      count=count, type=kind)
        if bounds:
            flat = array.reshape(count, -1)
            accessor.min = flat.min(axis=0).astype(float).tolist()
            accessor.max = flat.max(axis=0).astype(float).tolist()
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1


def export(rig: Rig, path, vertices=None, transforms=None, times=None, name: str = "kinskel") -> Path:
    """Write ``rig`` as a ``.glb``.

    Parameters
    ----------
    rig : Rig
    path : str or Path
    transforms : (T, J, 4, 4), optional, bone transforms to animate with (default: the rig's own motion;
        pass :func:`kinskel.rig.pose_transforms` for a re-posed animation)
    times : (T,) seconds, optional (default: the rig's times, or 24 fps for other transforms)

    Returns
    -------
    The path written.
    """
    import pygltflib

    from .core import translation_matrices

    transforms = rig.transforms if transforms is None else np.asarray(transforms, dtype=np.float64)
    T, J = transforms.shape[:2]
    if times is None:
        times = rig.times if T == rig.n_frames else np.arange(T) / 24.0
    times = np.asarray(times, dtype=np.float64)
    if T == 1:  # an animation sampler needs an increasing input; one frame is held for 1/24 s
        transforms = np.concatenate([transforms, transforms])
        times = np.array([times[0], times[0] + 1.0 / 24.0])
    world = transforms @ translation_matrices(rig.rest_positions)
    parent = np.where((rig.parents < 0)[None, :, None, None], np.eye(4), world[:, np.maximum(rig.parents, 0)])
    local = np.linalg.solve(parent, world)
    # rigid up to round-off: re-orthonormalise the rotation before taking quaternions
    U, _, Vt = np.linalg.svd(local[..., :3, :3])
    rotations = matrices_to_quaternions(U @ Vt).astype(np.float32)
    translations = local[..., :3, 3].astype(np.float32)

    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator="kinskel"))
    blob = _Blob(gltf)
    rest = rig.rest_vertices.astype(np.float32)
    positions = blob.add(rest, _FLOAT, "VEC3", _ARRAY_BUFFER, bounds=True)
    normals = blob.add(vertex_normals(rig.rest_vertices, rig.faces).astype(np.float32), _FLOAT, "VEC3",
                       _ARRAY_BUFFER)
    weights = rig.weights.astype(np.float32)
    weights /= weights.sum(axis=1, keepdims=True)
    indices = np.where(weights > 0, rig.indices, 0).astype(np.uint16)
    joints = blob.add(indices, _USHORT, "VEC4", _ARRAY_BUFFER)
    weights_acc = blob.add(weights, _FLOAT, "VEC4", _ARRAY_BUFFER)
    faces = blob.add(rig.faces.astype(np.uint32).reshape(-1), _UINT, "SCALAR", _ELEMENT_ARRAY_BUFFER)
    inverse_bind = translation_matrices(-rig.rest_positions).transpose(0, 2, 1).astype(np.float32)  # column-major
    ibm = blob.add(inverse_bind.reshape(J, 16), _FLOAT, "MAT4")
    time_acc = blob.add(times.astype(np.float32), _FLOAT, "SCALAR", bounds=True)

    primitive = pygltflib.Primitive(attributes=pygltflib.Attributes(
        POSITION=positions, NORMAL=normals, JOINTS_0=joints, WEIGHTS_0=weights_acc), indices=faces, mode=4)
    gltf.meshes.append(pygltflib.Mesh(name=name, primitives=[primitive]))
    gltf.nodes.append(pygltflib.Node(name=name, mesh=0, skin=0))
    offsets = rig.rest_offsets
    children = [[] for _ in range(J)]
    for j in range(J):
        if rig.parents[j] >= 0:
            children[rig.parents[j]].append(j + 1)
    for j in range(J):
        gltf.nodes.append(pygltflib.Node(name=rig.joint_names[j], translation=offsets[j].astype(float).tolist(),
                                         children=children[j] or None))
    roots = [j + 1 for j in range(J) if rig.parents[j] < 0]
    gltf.skins.append(pygltflib.Skin(name=name, inverseBindMatrices=ibm, joints=list(range(1, J + 1)),
                                     skeleton=roots[0] if len(roots) == 1 else None))
    gltf.scenes.append(pygltflib.Scene(nodes=[0] + roots))
    gltf.scene = 0
    samplers, channels = [], []
    for j in range(J):  # a loop over joints
        for path_name, values, kind in (("translation", translations[:, j], "VEC3"),
                                        ("rotation", rotations[:, j], "VEC4")):
            samplers.append(pygltflib.AnimationSampler(input=time_acc, output=blob.add(values, _FLOAT, kind),
                                                       interpolation="LINEAR"))
            channels.append(pygltflib.AnimationChannel(
                sampler=len(samplers) - 1, target=pygltflib.AnimationChannelTarget(node=j + 1, path=path_name)))
    gltf.animations.append(pygltflib.Animation(name=name, samplers=samplers, channels=channels))
    while len(blob.data) % 4:
        blob.data.append(0)
    gltf.buffers.append(pygltflib.Buffer(byteLength=len(blob.data)))
    gltf.set_binary_blob(bytes(blob.data))
    path = Path(path)
    gltf.save_binary(str(path))
    return path
