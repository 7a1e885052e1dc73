"""Reading and writing files: one module per format, each registering what it reads and writes.

:func:`load` picks the reader from the path: a folder of frames or a glob pattern (:mod:`.frames`), else
the file's extension in :data:`READERS`. Each format module declares its own ``READERS`` (extension ->
``load(path, **options)``), ``WRITERS`` (extension -> ``export(animation, path)``, for formats that hold
a whole animation) and ``RIG_WRITERS`` (extension -> ``export_rig(rig, path, transforms=None,
times=None)``), as trimesh's ``_ply_loaders`` / ``_ply_exporters``; this package merges them.

============================  ==========================================================================
``.npz``                      :mod:`.npz` (read and written)
``.npy``                      :mod:`.npy`, vertices alone: takes ``mesh=`` for faces
``.obj .ply .off .stl``       one mesh, a one-frame animation (:mod:`.obj`, :mod:`.ply`, ...)
folder, ``frames/*.obj``      one mesh file per frame (:mod:`.frames`)
``.pc2`` / ``.mdd``           point caches with ``mesh=`` a base mesh (:mod:`.pc2`, :mod:`.mdd`; read and written)
``.gltf`` / ``.glb``          skinned and morph-target animations (:mod:`.gltf`); a rig is written as ``.glb``
``.bvh``                      a rig's motion, written (:mod:`.bvh`)
``.abc .fbx .blend``          through Blender's ``bpy`` in its own environment (:mod:`.blender`); a rig is
                              written as ``.fbx``
``.usd .usda .usdc .usdz``    meshes with time-sampled points, skinned or not; a rig is written as UsdSkel
                              (:mod:`.usd`, with ``usd-core``)
============================  ==========================================================================
"""

from __future__ import annotations

import importlib
from pathlib import Path

from ..animation import Animation
from ..errors import FormatError, InputError, KinskelError
from . import npz

__all__ = ["load", "is_pattern", "READERS", "WRITERS", "RIG_WRITERS"]

LATER = {"npy": {"READERS": (".npy",)},
         "obj": {"READERS": (".obj",)},
         "ply": {"READERS": (".ply",)},
         "off": {"READERS": (".off",)},
         "stl": {"READERS": (".stl",)},
         "pc2": {"READERS": (".pc2",), "WRITERS": (".pc2",)},
         "mdd": {"READERS": (".mdd",), "WRITERS": (".mdd",)},
         "gltf": {"READERS": (".gltf", ".glb"), "RIG_WRITERS": (".glb",)},
         "blender": {"READERS": (".abc", ".fbx", ".blend"), "RIG_WRITERS": (".fbx",)},
         "usd": {"READERS": (".usd", ".usda", ".usdc", ".usdz"),
                 "RIG_WRITERS": (".usd", ".usda", ".usdc", ".usdz")},
         "bvh": {"RIG_WRITERS": (".bvh",)}}
"""The formats imported when a file of theirs is read or written (every one but ``.npz``; the folders
and patterns of frames, :mod:`.frames`, when one is read): module -> table -> the extensions of its own
table (tests/test_exchange_load.py checks that they are the module's). Each is source that a new
``kinskel extract`` process would otherwise compile (some 2,900 lines with glTF, Blender, USD and BVH)
or load; the result folder's writers import the OBJ and PLY modules themselves."""


def _later(module: str, table: str) -> dict:
    """The entries of ``module``'s ``table`` (:data:`LATER`), each importing the module when called."""
    def entry(suffix):
        def call(*args, **kwargs):
            return getattr(importlib.import_module(f".{module}", __name__), table)[suffix](*args, **kwargs)
        call.__qualname__ = call.__name__ = f"{module}.{table}[{suffix!r}]"
        return call
    return {suffix: entry(suffix) for suffix in LATER[module].get(table, ())}


def _all_later(table: str) -> dict:
    return {suffix: call for module in LATER for suffix, call in _later(module, table).items()}


def __getattr__(name: str):
    if name in LATER or name == "frames":  # ``kinskel.exchange.gltf`` without importing it first
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def is_pattern(path) -> bool:
    """Whether ``path`` is a glob pattern (has ``*``, ``?`` or ``[``) rather than a file name."""
    return any(ch in str(path) for ch in "*?[")


READERS = {**npz.READERS, **_all_later("READERS")}
"""The reader of each file extension: ``load(path, **options) -> Animation``."""

WRITERS = {**npz.WRITERS, **_all_later("WRITERS")}
"""The writer of each file extension that holds a whole animation: ``export(animation, path)``. (One-mesh
formats write a folder of frames: :func:`kinskel.exchange.frames.export`.)"""

RIG_WRITERS = _all_later("RIG_WRITERS")
"""The writer of each file extension that holds a rig: ``export_rig(rig, path, transforms=None,
times=None)``, ``transforms`` (T, J, 4, 4) a re-posed motion and ``times`` (T,) seconds."""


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
    text = str(path)
    path = Path(path)
    try:
        if path.is_dir() or (is_pattern(text) and not path.exists()):
            from . import frames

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
    return READERS[suffix](path, **options)
