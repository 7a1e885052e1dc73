"""Universal Scene Description (``.usd``, ``.usda``, ``.usdc``, ``.usdz``) through Pixar's ``usd-core``
(``pip install 'kinskel[usd]'``): animated meshes read (:func:`load`), rigs written as UsdSkel
(:func:`export_rig`).

The reader takes every ``UsdGeomMesh`` of the stage (purpose default or render) at the time codes where
its points or the transforms above it are sampled, in world space: a skinned mesh (``UsdSkelBindingAPI``)
is first baked on the stage's session layer by ``UsdSkel.BakeSkinning``, so what is read is what a
renderer shows. A Z-up stage is turned to Y-up, (x, y, z) -> (x, z, -y), the axes of kinskel's outputs.

The writer makes a ``UsdSkelRoot`` holding the rest mesh, bound to a ``UsdSkelSkeleton`` by
``primvars:skel:jointIndices`` and ``jointWeights`` (4 per vertex), and a ``UsdSkelAnimation`` with one
time sample of every joint's translation and rotation per frame; the stage is Y-up, one unit a metre (as
glTF), at ``timeCodesPerSecond`` the rig's frame rate.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError
from ..geometry import translation_matrices
from ._timing import frame_rate, rig_times
from .gltf import matrices_to_quaternions

__all__ = ["load", "export_rig", "triangulate_polygons", "READERS", "RIG_WRITERS"]

INSTALL_HINT = "pip install usd-core (or pip install 'kinskel[usd]')"
_Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Row vectors times this: (x, y, z) -> (x, z, -y)."""


def _pxr(path):
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt
    except ImportError:
        raise InputError(f"{path}: kinskel needs Pixar's usd-core for USD files: {INSTALL_HINT}") from None
    return Gf, Sdf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt


# ----------------------------------------------------------------------------------------- reader
def triangulate_polygons(counts: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Fan triangles of polygons given as USD (and OBJ, Alembic) store them.

    Parameters
    ----------
    counts : (P,) int, corners of every polygon (>= 3; smaller ones are dropped)
    corners : (sum(counts),) int, the vertex of every corner, polygon after polygon

    Returns
    -------
    (sum(counts - 2), 3) int64: polygon p with corners c0..ck becomes (c0, ci, ci+1), i = 1..k-1.
    """
    counts = np.asarray(counts, dtype=np.int64)
    corners = np.asarray(corners, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fans = np.maximum(counts - 2, 0)
    first = np.repeat(starts, fans)
    step = np.arange(fans.sum()) - np.repeat(np.cumsum(fans) - fans, fans) + 1
    return np.stack([corners[first], corners[first + step], corners[first + step + 1]], axis=1)


def _open(path: Path):
    Gf, Sdf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt = _pxr(path)
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # noqa: BLE001 - pxr raises Tf.ErrorException with a multi-line text
        raise FormatError(f"{path}: not a readable USD file ({str(exc).strip().splitlines()[-1]})") from None
    if stage is None:
        raise FormatError(f"{path}: not a readable USD file")
    return stage


def _meshes(stage, path: Path) -> list:
    _, _, Usd, UsdGeom, UsdSkel, _, _ = _pxr(path)
    prims = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)
             and UsdGeom.Imageable(p).ComputePurpose() in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)]
    if not prims:
        raise FormatError(f"{path}: the stage has no meshes")
    if any(p.HasAPI(UsdSkel.BindingAPI) for p in prims):
        # bake on the session layer, which is never saved: the file is only read
        stage.SetEditTarget(stage.GetSessionLayer())
        if not UsdSkel.BakeSkinning(stage.Traverse()):
            raise FormatError(f"{path}: UsdSkel could not skin its meshes")
    return [UsdGeom.Mesh(p) for p in prims]


def _time_codes(stage, meshes, fps, path: Path) -> np.ndarray:
    """(T,) the time codes to read: where points or transforms are sampled, or every 1/fps s."""
    _, _, Usd, UsdGeom, _, _, _ = _pxr(path)
    codes = set()
    for mesh in meshes:  # a loop over meshes and their ancestors
        codes.update(mesh.GetPointsAttr().GetTimeSamples())
        prim = mesh.GetPrim()
        while prim and not prim.IsPseudoRoot():
            if prim.IsA(UsdGeom.Xformable):
                codes.update(UsdGeom.Xformable(prim).GetTimeSamples())
            prim = prim.GetParent()
    if not codes:
        return np.array([np.nan])  # NaN: the default time, one frame
    codes = np.array(sorted(codes), dtype=np.float64)
    if fps is not None:
        if not fps > 0:
            raise InputError(f"{path}: fps must be positive, got {fps}")
        per_frame = stage.GetTimeCodesPerSecond() / float(fps)
        codes = codes[0] + per_frame * np.arange(int(np.floor((codes[-1] - codes[0]) / per_frame + 1e-6)) + 1)
    return codes


def _topology(mesh, code, where: str) -> tuple[np.ndarray, int]:
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(code) or [], dtype=np.int64)
    corners = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(code) or [], dtype=np.int64)
    if counts.sum() != len(corners):
        raise FormatError(f"{where}: faceVertexCounts add up to {counts.sum()}, faceVertexIndices has "
                          f"{len(corners)}")
    triangles = triangulate_polygons(counts, corners)
    if mesh.GetOrientationAttr().Get() == "leftHanded":
        triangles = triangles[:, ::-1]
    return triangles, len(corners)


def load(path, fps: float | None = None, y_up: bool = True, **_options) -> Animation:
    """Read the meshes of a USD stage over its animation.

    Parameters
    ----------
    path : str or Path, ``.usd``, ``.usda``, ``.usdc`` or ``.usdz``
    fps : float, optional
        Sample at this rate (seconds from the stage's ``timeCodesPerSecond``) from the first time sample
        to the last; default: at the time codes where points or transforms are sampled.
    y_up : bool
        Turn a Z-up stage to Y-up (a Y-up stage is read as it is).

    Returns
    -------
    Animation with ``times`` (time code / timeCodesPerSecond) and ``meta``: ``prims`` (the mesh paths),
    ``time_codes``, ``up_axis``, ``meters_per_unit``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    _, _, Usd, UsdGeom, _, _, _ = _pxr(path)
    stage = _open(path)
    meshes = _meshes(stage, path)
    codes = _time_codes(stage, meshes, fps, path)
    when = [Usd.TimeCode.Default() if np.isnan(c) else Usd.TimeCode(float(c)) for c in codes]
    faces, offset, sizes = [], 0, []
    for mesh in meshes:  # a loop over meshes: the topology of the first time code
        triangles, _ = _topology(mesh, when[0], f"{path}: {mesh.GetPath()}")
        faces.append(triangles + offset)
        sizes.append(len(mesh.GetPointsAttr().Get(when[0]) or []))
        offset += sizes[-1]
    vertices = np.empty((len(codes), offset, 3), dtype=np.float32)
    for t, code in enumerate(when):  # a loop over frames, each reading whole arrays
        cache, start = UsdGeom.XformCache(code), 0
        for mesh, n in zip(meshes, sizes):
            points = np.asarray(mesh.GetPointsAttr().Get(code) or [], dtype=np.float64).reshape(-1, 3)
            if len(points) != n:
                raise FormatError(f"{path}: {mesh.GetPath()} has {len(points)} points at time {codes[t]:g}, "
                                  f"{n} at {codes[0]:g} (kinskel needs one connectivity throughout)")
            world = np.asarray(cache.GetLocalToWorldTransform(mesh.GetPrim()), dtype=np.float64)
            vertices[t, start:start + n] = points @ world[:3, :3] + world[3, :3]  # USD: row vectors
            start += n
    up = UsdGeom.GetStageUpAxis(stage)
    if y_up and up == UsdGeom.Tokens.z:
        vertices = vertices @ _Z_UP_TO_Y_UP.astype(np.float32)
    per_second = stage.GetTimeCodesPerSecond()
    times = None if np.isnan(codes[0]) else codes / per_second
    animation = Animation(vertices, np.concatenate(faces), source=str(path), times=times)
    animation.meta.update({"prims": [str(m.GetPath()) for m in meshes], "time_codes": codes,
                           "up_axis": str(up), "meters_per_unit": UsdGeom.GetStageMetersPerUnit(stage)})
    return animation


# ----------------------------------------------------------------------------------------- writer
def _joint_frames(rig, transforms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J, 4, 4) every joint's rest matrix in the world and (T, J, 4, 4) its animated matrix relative to
    its parent's, column vectors. The joints' rest axes are the world axes, whatever the rig's bones
    look like: the skinning is then the rig's ``transforms`` exactly."""
    rest = translation_matrices(rig.rest_positions)
    world = transforms @ rest
    parents = np.asarray(rig.parents)
    parent = np.where((parents < 0)[None, :, None, None], np.eye(4), world[:, np.maximum(parents, 0)])
    local = np.linalg.solve(parent, world)
    U, _, Vt = np.linalg.svd(local[..., :3, :3])  # rigid up to round-off: the nearest rotation
    local[..., :3, :3] = U @ Vt
    return rest, local


def _joint_paths(rig, order: np.ndarray) -> list:
    """The UsdSkel joint path (``root/child/...``) of every joint, in ``order`` (parents first)."""
    paths: dict[int, str] = {}
    for j in order.tolist():  # a loop over joints, parents first
        parent = int(rig.parents[j])
        paths[j] = rig.joint_names[j] if parent < 0 else f"{paths[parent]}/{rig.joint_names[j]}"
    return [paths[j] for j in order.tolist()]


def _define_stage(path: Path, n_frames: int, fps: float):
    _, _, Usd, UsdGeom, _, _, _ = _pxr(path)
    stage = Usd.Stage.CreateInMemory()  # exported at the end: a file of that name may be open already
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max(n_frames - 1, 0))
    return stage


def _define_mesh(stage, root: str, rig, indices: np.ndarray, skeleton_path, path: Path):
    Gf, _, _, UsdGeom, UsdSkel, _, Vt = _pxr(path)
    mesh = UsdGeom.Mesh.Define(stage, f"{root}/Mesh")
    rest = rig.rest_vertices.astype(np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(rest))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(rig.faces), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(rig.faces.astype(np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)  # a triangle mesh, drawn as it is
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([rest.min(axis=0), rest.max(axis=0)])))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skeleton_path])
    weights = rig.weights / rig.weights.sum(axis=1, keepdims=True)
    width = weights.shape[1]
    binding.CreateJointIndicesPrimvar(False, width).Set(Vt.IntArray.FromNumpy(indices.astype(np.int32).ravel()))
    binding.CreateJointWeightsPrimvar(False, width).Set(Vt.FloatArray.FromNumpy(weights.astype(np.float32).ravel()))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))


def export_rig(rig, path, transforms=None, times=None, name: str | None = None) -> Path:
    """Write a :class:`kinskel.rig.Rig` as a UsdSkel stage (``.usd``, ``.usda``, ``.usdc``; ``.usdz``
    packages a ``.usdc``).

    Parameters
    ----------
    rig : Rig
    path : str or Path
    transforms : (T, J, 4, 4), optional, bone motions from the rest pose (default: the rig's own)
    times : (T,) seconds, optional (default: the rig's, or 24 fps for other transforms); their median
        step is the stage's ``timeCodesPerSecond`` and frame t is time code t
    name : str, optional, of the ``UsdSkelRoot`` (the default prim; default ``Rig``)

    Returns
    -------
    The path written.
    """
    path = Path(path)
    Gf, Sdf, _, _, UsdSkel, UsdUtils, Vt = _pxr(path)
    transforms = rig.transforms if transforms is None else np.asarray(transforms, dtype=np.float64)
    times = rig_times(rig, transforms, times)
    fps = frame_rate(times)
    if path.suffix.lower() == ".usdz":
        with tempfile.TemporaryDirectory(prefix="kinskel-usd-") as folder:
            layer = export_rig(rig, Path(folder) / f"{path.stem}.usdc", transforms, times, name)
            if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer)), str(path)):
                raise FormatError(f"{path}: usd-core could not write the package")
        return path
    stage = _define_stage(path, len(transforms), fps)
    root = f"/{name or 'Rig'}"
    stage.SetDefaultPrim(UsdSkel.Root.Define(stage, root).GetPrim())
    order = rig.order
    position = np.empty(rig.n_joints, dtype=np.int64)
    position[order] = np.arange(rig.n_joints)  # UsdSkel wants every parent before its children
    joints = Vt.TokenArray(_joint_paths(rig, order))
    rest, local = _joint_frames(rig, transforms)
    skeleton = UsdSkel.Skeleton.Define(stage, f"{root}/Skeleton")
    skeleton.CreateJointsAttr(joints)
    skeleton.CreateJointNamesAttr(Vt.TokenArray([rig.joint_names[j] for j in order.tolist()]))
    row_major = lambda m: Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(m.transpose(0, 2, 1)))  # noqa: E731
    skeleton.CreateBindTransformsAttr(row_major(rest[order]))
    skeleton.CreateRestTransformsAttr(row_major(local[0][order]))
    animation = UsdSkel.Animation.Define(stage, f"{root}/Skeleton/Motion")
    animation.CreateJointsAttr(joints)
    translations, rotations = animation.CreateTranslationsAttr(), animation.CreateRotationsAttr()
    # (x, y, z, w): the memory order of GfQuatf too
    # C order: Vt reads a numpy array's buffer as it lies
    quaternions = np.ascontiguousarray(matrices_to_quaternions(local[:, order, :3, :3]), dtype=np.float32)
    offsets = np.ascontiguousarray(local[:, order][..., :3, 3], dtype=np.float32)
    for t in range(len(transforms)):  # a loop over frames: one time sample each
        translations.Set(Vt.Vec3fArray.FromNumpy(offsets[t]), float(t))
        rotations.Set(Vt.QuatfArray.FromNumpy(quaternions[t]), float(t))
    animation.CreateScalesAttr(Vt.Vec3hArray.FromNumpy(np.ones((rig.n_joints, 3), dtype=np.float16)))
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    _define_mesh(stage, root, rig, position[rig.indices], skeleton.GetPath(), path)
    if not stage.GetRootLayer().Export(str(path)):
        raise FormatError(f"{path}: usd-core could not write it")
    return path


_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
READERS = {suffix: load for suffix in _SUFFIXES}
"""The file extensions this module reads."""
RIG_WRITERS = {suffix: export_rig for suffix in _SUFFIXES}
"""The file extensions this module writes a rig as: ``writer(rig, path, transforms=None, times=None)``."""
