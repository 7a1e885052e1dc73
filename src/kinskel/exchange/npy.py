"""A bare NumPy array of vertices (``.npy``, (T, n, 3)): a point cache, whose faces come from a base mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError
from ._pointcache import base_faces
from .npz import first_line

__all__ = ["load", "READERS"]


def load(path, mesh=None, faces=None, **_options) -> Animation:
    """Read an ``.npy`` of vertices (T, n, 3), memory-mapped, with the faces of a base ``mesh`` file
    (any mesh format kinskel reads, or an ``.npz``) or a ``faces`` (m, 3) array."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        # memory-mapped: a long animation is paged in as the stages read it, never copied
        vertices = np.load(path, allow_pickle=False, mmap_mode="r")
    except Exception as exc:  # noqa: BLE001 - numpy's header parser raises many kinds on damaged files
        raise FormatError(f"{path}: not a readable .npy array ({first_line(exc)})") from None
    if not isinstance(vertices, np.ndarray) or vertices.ndim not in (2, 3) or vertices.shape[-1] != 3:
        raise FormatError(f"{path}: an .npy animation must hold vertices (T, n, 3), got "
                          f"{getattr(vertices, 'shape', type(vertices).__name__)}")
    if mesh is None and faces is None:
        raise InputError(f"{path}: a bare .npy array has no faces; give the base mesh "
                         "(load(path, mesh='base.obj'), or --mesh) or use an .npz with 'vertices' and 'faces'")
    faces = base_faces(path, mesh, faces, vertices.shape[-2])
    return Animation(vertices, faces, source=str(path))


READERS = {".npy": load}
"""The file extensions this module reads."""
