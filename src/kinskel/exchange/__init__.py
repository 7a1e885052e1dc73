"""Reading and writing files: one module per format, each with ``load`` and/or ``export``.

:func:`load` picks the reader from the path: a folder of frames or a glob pattern (:mod:`.frames`), else
the file's extension.

========================  ==========================================================
``.npz`` / ``.npy``       :mod:`.npz` (an ``.npy`` of vertices takes ``mesh=`` for faces)
``.obj .ply .off .stl``   one mesh, a one-frame animation (:mod:`.obj`, :mod:`.ply`, ...)
folder, ``frames/*.obj``  one mesh file per frame (:mod:`.frames`)
``.pc2`` / ``.mdd``       point caches with ``mesh=`` a base mesh (:mod:`.pc2`, :mod:`.mdd`)
``.gltf`` / ``.glb``      skinned and morph-target animations (:mod:`.gltf`)
``.abc .fbx .blend``      through Blender's ``bpy`` in its own environment (:mod:`.blender`)
========================  ==========================================================
"""

from __future__ import annotations

import importlib
from pathlib import Path

from ..animation import Animation
from ..errors import FormatError, InputError, KinskelError

__all__ = ["load", "READERS"]

READERS = {
    ".npz": "npz", ".npy": "npz",
    ".obj": "obj", ".ply": "ply", ".off": "off", ".stl": "stl",
    ".pc2": "pc2", ".mdd": "mdd",
    ".gltf": "gltf", ".glb": "gltf",
    ".abc": "blender", ".fbx": "blender", ".blend": "blender",
}
"""The module (in :mod:`kinskel.exchange`) that reads each file extension."""


def load(path, **options) -> Animation:
    """Read a mesh animation from ``path``.

    Parameters
    ----------
    path : str or Path
        A file whose extension is in :data:`READERS`, a folder of mesh frames, or a glob pattern of frames
        (``"walk/*.obj"``).
    **options
        Format-specific options (for example ``mesh=`` for point caches, ``fps=`` and ``animation=``
        for glTF).

    Raises
    ------
    InputError
        With a one-line message naming the file and what is wrong (:class:`FormatError` when the file is
        not what its format says).
    """
    from . import frames

    text = str(path)
    path = Path(path)
    try:
        if path.is_dir() or (frames.is_pattern(text) and not path.exists()):
            return frames.load(text, **options)
        return _load_file(path, options)
    except KinskelError:
        raise
    except OSError as exc:  # permissions, a file that vanished, an I/O error, in any reader
        where = exc.filename or path
        raise InputError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    except MemoryError:
        raise InputError(f"{path}: the animation does not fit in memory") from None


def _load_file(path: Path, options: dict) -> Animation:
    suffix = path.suffix.lower()
    if suffix not in READERS:
        if not path.exists():
            raise InputError(f"{path}: no such file or folder")
        known = " ".join(sorted(READERS))
        raise FormatError(f"{path}: unknown animation format {suffix or '(no extension)'!r} "
                          f"(kinskel reads {known}, folders and glob patterns of frames)")
    if not path.exists():
        raise InputError(f"{path}: no such file")
    module = importlib.import_module(f".{READERS[suffix]}", __name__)
    return module.load(path, **options)
