"""A rig's motion as BVH (Biovision hierarchy): joint offsets, then per-frame Euler angles.

The root has 6 channels (``Xposition Yposition Zposition Zrotation Xrotation Yrotation``), every other
joint 3 (``Zrotation Xrotation Yrotation``): the rotation R = Rz Rx Ry in degrees (scipy's intrinsic
``"ZXY"``) of the joint's frame relative to its parent's frame. A joint's frame is its rest axes
(:attr:`kinskel.rig.Rig.orientations`: Y along the bone, X its bend axis) at its pivot, so an offset is
the pivot's rest position in the parent's frame, and the angles at rest are the rest axes' rotation
relative to the parent's (BVH has no separate rest rotation); a bone without children ends in an
``End Site`` at its tail. BVH joints only rotate: a chain rig (the default) is exactly what the file
holds; with free bones (``build_rig(..., chain=False)``) the per-frame drift of a pivot relative to its
parent (a translation channel in the glTF export) is not in the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["export_rig", "dumps", "RIG_WRITERS"]

ROOT_CHANNELS = "Xposition Yposition Zposition Zrotation Xrotation Yrotation"
JOINT_CHANNELS = "Zrotation Xrotation Yrotation"


def _euler_zxy(R: np.ndarray) -> np.ndarray:
    shape = R.shape[:-2]
    from scipy.spatial.transform import Rotation  # 0.2 s: only when a BVH is written

    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler("ZXY", degrees=True).reshape(shape + (3,))


def _fmt(v) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def _hierarchy_lines(rig, root: int) -> tuple[list, list]:
    """The HIERARCHY section's lines from joint ``root`` down, and the joints in the order written."""
    lines, order = ["HIERARCHY"], []
    offsets, children = rig.rest_local_matrices[:, :3, 3], rig.children
    axes = rig.orientations

    def write(j: int, depth: int) -> None:  # recursion over joints (depth = tree height)
        pad = "  " * depth
        is_root = rig.parents[j] < 0
        lines.append(f"{pad}{'ROOT' if is_root else 'JOINT'} {rig.joint_names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {_fmt(offsets[j])}")
        lines.append(f"{pad}  CHANNELS {6 if is_root else 3} {ROOT_CHANNELS if is_root else JOINT_CHANNELS}")
        order.append(j)
        for c in children[j]:
            write(c, depth + 1)
        if not children[j]:
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET {_fmt(axes[j].T @ (rig.tail_positions[j] - rig.rest_positions[j]))}")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    write(root, 0)
    return lines, order


def dumps(rig, transforms=None, frame_time: float | None = None) -> str:
    """The BVH text of a :class:`kinskel.rig.Rig` animated by ``transforms`` (T, J, 4, 4; default its
    own motion), ``frame_time`` seconds apart (default: the rig's, or 1/24 s for other transforms)."""
    transforms = rig.transforms if transforms is None else np.asarray(transforms, dtype=np.float64)
    T = len(transforms)
    if frame_time is None:
        frame_time = float(np.median(np.diff(rig.times))) if T == rig.n_frames and T > 1 else 1.0 / 24.0
    local, rotations = rig.local_motion(transforms)
    angles = _euler_zxy(rotations)                   # (T, J, 3)
    roots = [j for j in range(rig.n_joints) if rig.parents[j] < 0]
    if len(roots) != 1:
        raise ValueError(f"BVH needs one root joint, the rig has {len(roots)}")
    lines, order = _hierarchy_lines(rig, roots[0])
    root_position = local[:, roots[0], :3, 3]        # (T, 3): the root pivot in the world
    columns = [root_position, angles[:, order[0]]] + [angles[:, j] for j in order[1:]]
    table = np.concatenate(columns, axis=1)          # (T, 6 + 3 (J - 1))
    # ten digits: 0.041667 makes Blender run at 23.9998 fps, 0.0416666667 at 24 (its fps_base is float32)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {frame_time:.10f}"]
    body = "\n".join(" ".join(f"{x:.6f}" for x in row) for row in table)
    return "\n".join(lines) + "\n" + body + "\n"


def export_rig(rig, path, transforms=None, frame_time: float | None = None, times=None) -> Path:
    """Write a :class:`kinskel.rig.Rig` (or its re-posed ``transforms``) as a ``.bvh``; returns the path.

    ``times`` (T,) seconds give the frame time (their median step) when ``frame_time`` is not given.
    """
    if frame_time is None and times is not None:
        frame_time = float(np.median(np.diff(times))) if len(times) > 1 else 1.0 / 24.0
    path = Path(path)
    path.write_text(dumps(rig, transforms, frame_time))
    return path


RIG_WRITERS = {".bvh": export_rig}
"""The file extensions this module writes a rig as: ``writer(rig, path, transforms=None, times=None)``."""
