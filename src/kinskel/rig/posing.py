"""Re-animation: new joint rotations applied down the hierarchy, and the mesh skinned by them."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .core import Rig, skin, translation_matrices

__all__ = ["pose_transforms", "pose", "keyframe_rotations", "rotations_from_spec"]


def _as_matrices(rotations, n_joints: int) -> np.ndarray:
    R = np.asarray(rotations, dtype=np.float64)
    if R.shape[-1] == 3 and R.ndim >= 2 and R.shape[-2:] != (3, 3):  # rotation vectors (radians)
        R = Rotation.from_rotvec(R.reshape(-1, 3)).as_matrix().reshape(R.shape[:-1] + (3, 3))
    if R.ndim == 3:
        R = R[None]
    if R.shape[1:] != (n_joints, 3, 3):
        raise ValueError(f"rotations must be (T, {n_joints}, 3, 3) matrices or (T, {n_joints}, 3) rotation "
                         f"vectors, got {np.shape(rotations)}")
    return R


def pose_transforms(rig: Rig, rotations, root_translations=None) -> np.ndarray:
    """Forward kinematics: the bone transforms (T, J, 4, 4) from the rest pose of new local rotations.

    Parameters
    ----------
    rig : Rig
    rotations : (T, J, 3, 3) rotation matrices, or (T, J, 3) rotation vectors in radians: every joint's
        rotation about its pivot relative to its parent (identity = the rest pose)
    root_translations : (T, 3) float, optional, displacement of the root pivot from its rest position
    """
    R = _as_matrices(rotations, rig.n_joints)
    T = len(R)
    offsets = rig.rest_offsets
    world = np.empty((T, rig.n_joints, 4, 4))
    local = np.zeros((T, rig.n_joints, 4, 4))
    local[..., :3, :3] = R
    local[..., :3, 3] = offsets
    local[..., 3, 3] = 1.0
    if root_translations is not None:
        local[:, rig.root, :3, 3] += np.asarray(root_translations, dtype=np.float64).reshape(T, 3)
    for j in rig.order:  # a loop over joints, parents first
        parent = rig.parents[j]
        world[:, j] = local[:, j] if parent < 0 else world[:, parent] @ local[:, j]
    return world @ translation_matrices(-rig.rest_positions)


def pose(rig: Rig, rotations, root_translations=None) -> np.ndarray:
    """(T, n, 3) the rest mesh re-animated by new local joint rotations (see :func:`pose_transforms`).

    Examples
    --------
    >>> R = np.tile(np.eye(3), (1, rig.n_joints, 1, 1)); R[0, 3] = rotation_about_z  # doctest: +SKIP
    >>> vertices = pose(rig, R)                                                       # doctest: +SKIP
    """
    return skin(rig.rest_vertices, rig.indices, rig.weights, pose_transforms(rig, rotations, root_translations))


def rotations_from_spec(spec) -> np.ndarray:
    """A (3, 3) rotation from a POSES.json entry: ``{"axis_angle": [x, y, z]}`` (axis times the angle in
    degrees), ``{"axis": [x, y, z], "angle": degrees}``, or ``{"euler": [a, b, c], "order": "ZXY"}``
    (degrees, intrinsic when the order is upper case, as in scipy)."""
    if isinstance(spec, (list, tuple)):
        spec = {"axis_angle": spec}
    if "axis_angle" in spec:
        return Rotation.from_rotvec(np.radians(np.asarray(spec["axis_angle"], dtype=float))).as_matrix()
    if "axis" in spec:
        axis = np.asarray(spec["axis"], dtype=float)
        axis = axis / max(np.linalg.norm(axis), 1e-300)
        return Rotation.from_rotvec(axis * np.radians(float(spec.get("angle", 0.0)))).as_matrix()
    if "euler" in spec:
        return Rotation.from_euler(spec.get("order", "ZXY"), spec["euler"], degrees=True).as_matrix()
    raise ValueError(f"a rotation needs 'axis_angle', 'axis'+'angle' or 'euler', got {sorted(spec)}")


def _joint_index(rig: Rig, key) -> int:
    if isinstance(key, int) or (isinstance(key, str) and key.lstrip("-").isdigit()):
        index = int(key)
        if not -rig.n_joints <= index < rig.n_joints:
            raise ValueError(f"joint {index} out of range ({rig.n_joints} joints)")
        return index % rig.n_joints
    if key == "root":
        return rig.root
    if key in rig.joint_names:
        return rig.joint_names.index(key)
    raise ValueError(f"no joint named {key!r} (joints: {', '.join(rig.joint_names)})")


AXES = ("local", "world")
"""The axes a POSES.json rotation is read in: every joint's own rest axes, or the world's."""


def keyframe_rotations(rig: Rig, keyframes: list, n_frames: int | None = None,
                       relative: bool = False, axes: str = "local") -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local rotations interpolated (slerp) between keyframes.

    Parameters
    ----------
    keyframes : list of ``{"frame": int, "rotations": {joint: rotation spec}, "root_translation": [x,y,z]}``
        ``joint`` is a name of :attr:`Rig.joint_names`, an index, or ``"root"``; a spec as in
        :func:`rotations_from_spec`. A joint takes its own keys (held before the first and after the
        last); a joint never keyed stays at rest.
    n_frames : int, default the last key frame + 1
    relative : bool
        Compose the keyed rotations onto the rig's own motion (frame t of the animation, looped), so that
        an edit adds to the recovered animation instead of replacing it.
    axes : {"local", "world"}
        Read a keyed rotation in the joint's own rest axes (:attr:`Rig.orientations`: X the bend axis,
        Y along the bone; a turn about X bends the limb as the animation did) or in the world's.

    Returns
    -------
    rotations : (T, J, 3, 3) in world axes (as :func:`pose_transforms` takes them), root_translations : (T, 3)
    """
    if axes not in AXES:
        raise ValueError(f"axes must be one of {', '.join(AXES)}, got {axes!r}")
    keyframes = sorted(keyframes, key=lambda k: int(k["frame"]))
    if not keyframes:
        raise ValueError("no keyframes")
    T = int(n_frames) if n_frames else int(keyframes[-1]["frame"]) + 1
    frames = np.arange(T, dtype=float)
    out = np.tile(np.eye(3), (T, rig.n_joints, 1, 1))
    tracks: dict[int, list] = {}
    for key in keyframes:
        for joint, spec in (key.get("rotations") or {}).items():
            tracks.setdefault(_joint_index(rig, joint), []).append((int(key["frame"]), rotations_from_spec(spec)))
    for j, keys in tracks.items():  # a loop over joints
        times = np.array([k for k, _ in keys], dtype=float)
        times, unique = np.unique(times, return_index=True)
        mats = np.stack([keys[i][1] for i in unique])
        if len(times) == 1:
            out[:, j] = mats[0]
            continue
        out[:, j] = Slerp(times, Rotation.from_matrix(mats))(np.clip(frames, times[0], times[-1])).as_matrix()
    keyed = sorted(tracks)
    if axes == "local" and keyed:  # a turn R about a joint's own axes O is O R O^T in the world's
        O = rig.orientations[keyed]
        out[:, keyed] = O @ out[:, keyed] @ np.swapaxes(O, -1, -2)
    translation_keys = [(int(k["frame"]), k["root_translation"]) for k in keyframes if "root_translation" in k]
    if translation_keys:
        kt = np.array([k for k, _ in translation_keys], dtype=float)
        kv = np.asarray([v for _, v in translation_keys], dtype=float)
        translations = np.stack([np.interp(frames, kt, kv[:, a]) for a in range(3)], axis=1)
    else:
        translations = np.zeros((T, 3))
    if relative:
        base = rig.local_rotations[np.arange(T) % rig.n_frames]
        out = base @ out
        base_root = rig.joint_positions[np.arange(T) % rig.n_frames, rig.root] - rig.rest_positions[rig.root]
        translations = translations + base_root
    return out, translations
