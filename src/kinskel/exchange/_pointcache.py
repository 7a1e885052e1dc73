"""What point-cache readers (PC2, MDD, bare ``.npy`` vertices) share: the base mesh that gives the faces,
and reading the frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError
from .frames import read_mesh


def base_faces(path: Path, mesh, faces, n_points: int) -> np.ndarray:
    """The faces for a cache of ``n_points`` points: from ``faces`` (m, 3) or from the base ``mesh`` file
    (any mesh format kinskel reads, or an ``.npz`` animation), whose vertex count must be ``n_points``.

    Raises :class:`InputError` when neither is given and :class:`FormatError` when the vertex counts differ.
    """
    if faces is not None:
        faces = np.asarray(faces)
        where = "the faces given"
        n_base = None
    elif mesh is not None:
        vertices, faces = read_mesh(mesh)
        n_base = len(vertices)
        where = f"base mesh {mesh}"
    else:
        raise InputError(f"{path}: a point cache holds no faces; give its base mesh "
                         "(load(path, mesh='base.obj'), or --mesh base.obj)")
    if n_base is not None and n_base != n_points:
        raise FormatError(f"{path}: {n_points} points per frame, but {where} has {n_base} vertices")
    return faces


def read_floats(file, path: Path, dtype: str, count: int, what: str) -> np.ndarray:
    """``count`` floats of ``dtype`` from the open ``file`` into one new native-order array."""
    values = np.fromfile(file, dtype=dtype, count=count)
    if len(values) != count:
        raise FormatError(f"{path}: truncated: {what} need {count * 4} bytes, the file has "
                          f"{len(values) * 4}")
    if not values.dtype.isnative:
        values = values.byteswap(inplace=True).view(values.dtype.newbyteorder("="))
    return values


def check_sizes(path: Path, n_frames: int, n_points: int) -> None:
    if n_points <= 0 or n_frames <= 0:
        raise FormatError(f"{path}: the header declares {n_frames} frames of {n_points} points")
