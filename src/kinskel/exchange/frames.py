"""Animations stored as one mesh file per frame: a folder or a glob pattern of ``.obj``, ``.ply``, ``.off``
or ``.stl`` files.

Frames are taken in natural order (``frame_2`` before ``frame_10``) and read one at a time into a
preallocated (T, n, 3) array, so memory holds the animation once. Every frame must have frame 0's
connectivity; the error names the first frame that differs and how.
"""

from __future__ import annotations

import glob
import re
from pathlib import Path

import numpy as np

from ..animation import Animation, check_coordinates
from ..errors import FormatError, InputError, OutputError
from . import is_pattern, npz, obj, off, ply, stl

__all__ = ["load", "export", "read_mesh", "frame_files", "natural_key", "MESH_FORMATS", "is_pattern"]

MESH_FORMATS = {".obj": obj, ".ply": ply, ".off": off, ".stl": stl}
"""The modules that read one mesh frame, by file extension."""


def natural_key(name: str) -> list:
    """Sort key that orders the numbers inside names by value: ``frame_2`` < ``frame_10``."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def frame_files(path) -> list[Path]:
    """The frame files of a folder or a glob pattern, in natural order.

    Raises :class:`InputError` when there are none, and :class:`FormatError` when they mix formats.
    """
    text = str(path)
    if Path(text).is_dir():
        candidates = [p for p in Path(text).iterdir() if p.is_file()]
        where = f"{text}: folder"
    elif is_pattern(text):
        candidates = [Path(p) for p in glob.glob(text) if Path(p).is_file()]
        if not candidates:
            raise InputError(f"{text}: no files match this pattern")
        where = f"{text}: pattern"
    else:
        raise InputError(f"{text}: neither a folder nor a glob pattern of frames")
    meshes = [p for p in candidates if p.suffix.lower() in MESH_FORMATS]
    kinds = sorted({p.suffix.lower() for p in meshes})
    if not kinds:
        raise InputError(f"{where} has no mesh frames ({', '.join(MESH_FORMATS)})")
    if len(kinds) > 1:
        counts = ", ".join(f"{sum(p.suffix.lower() == k for p in meshes)} {k}" for k in kinds)
        raise FormatError(f"{where} mixes frame formats ({counts}); give a pattern such as '*.obj'")
    return sorted(meshes, key=lambda p: natural_key(p.name))


def _check_frame(file: Path, index: int, first: Path, n: int, faces0: np.ndarray,
                 vertices: np.ndarray, faces: np.ndarray) -> None:
    if len(vertices) != n:
        raise FormatError(f"{file}: frame {index} has {len(vertices)} vertices, frame 0 ({first.name}) "
                          f"has {n}")
    if faces.shape != faces0.shape:
        raise FormatError(f"{file}: frame {index} has {len(faces)} faces, frame 0 ({first.name}) "
                          f"has {len(faces0)}")
    differs = np.any(faces != faces0, axis=1)
    if differs.any():
        face = int(np.argmax(differs))
        raise FormatError(f"{file}: frame {index}: face {face} is {tuple(faces[face].tolist())}, in frame 0 "
                          f"({first.name}) it is {tuple(faces0[face].tolist())}")


def _check_finite(file: Path, index: int, vertices: np.ndarray) -> None:
    """Before a frame goes into the (float32) animation: name the file of a NaN or huge coordinate."""
    check_coordinates(vertices[None], str(file), first_frame=index)


def load(path, dtype=np.float32, fps: float | None = None, **_options) -> Animation:
    """Read an animation from a folder or glob pattern of mesh frames.

    Parameters
    ----------
    path : str or Path
        A folder (all its ``.obj``/``.ply``/``.off``/``.stl`` files, one format) or a pattern such as
        ``"walk/frame_*.obj"``.
    dtype : numpy dtype
        Of the vertex array (float32 halves the memory of long sequences; float64 keeps text exactly).
    fps : float, optional
        Frame rate; when given, ``times`` are ``arange(T) / fps``.

    Returns
    -------
    Animation with ``meta['frame_files']``, the file names in frame order.
    """
    files = frame_files(path)
    module = MESH_FORMATS[files[0].suffix.lower()]
    if module is stl:
        corners = stl.read_corners(files[0])
        weld = stl.Weld.of(corners)
        first_vertices, faces = corners.reshape(-1, 3)[weld.representative], weld.faces
    else:
        first_vertices, faces = module.read_mesh(files[0])
    vertices = np.empty((len(files), len(first_vertices), 3), dtype=dtype)
    _check_finite(files[0], 0, first_vertices)
    vertices[0] = first_vertices
    for index, file in enumerate(files[1:], start=1):  # one vectorised parse per frame file
        if module is stl:
            frame_vertices = weld.vertices(stl.read_corners(file), f"{file} (frame {index})")
        else:
            frame_vertices, frame_faces = module.read_mesh(file)
            _check_frame(file, index, files[0], len(first_vertices), faces, frame_vertices, frame_faces)
        _check_finite(file, index, frame_vertices)
        vertices[index] = frame_vertices
    times = None if fps is None else np.arange(len(files)) / float(fps)
    animation = Animation(vertices, faces, source=str(path), times=times)
    animation.meta["frame_files"] = [f.name for f in files]
    return animation


def export(animation: Animation, folder, format: str = "obj", name: str = "frame_{:04d}") -> list[Path]:
    """Write every frame of ``animation`` as a mesh file in ``folder`` (created if needed).

    Parameters
    ----------
    format : {'obj', 'ply', 'off', 'stl'}
    name : str
        File name pattern without extension, formatted with the frame index.

    Returns
    -------
    The paths written, in frame order.
    """
    suffix = "." + format.lower().lstrip(".")
    if suffix not in MESH_FORMATS:
        raise InputError(f"unknown frame format {format!r} (choose from {', '.join(MESH_FORMATS)})")
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot be created ({exc.strerror or exc})") from None
    module = MESH_FORMATS[suffix]
    paths = []
    for index in range(animation.n_frames):
        target = folder / (name.format(index) + suffix)
        module.export_mesh(target, animation.vertices[index], animation.faces)
        paths.append(target)
    return paths


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (n, 3) and triangles (m, 3) of one mesh file, of any format kinskel reads as a mesh
    (``.obj``, ``.ply``, ``.off``, ``.stl``; an ``.npz`` animation gives its frame 0).

    Used for the base mesh of point caches.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        animation = npz.load(path)
        return animation.vertices[0], animation.faces
    if suffix not in MESH_FORMATS:
        raise FormatError(f"{path}: not a mesh format kinskel reads ({', '.join(MESH_FORMATS)}, .npz)")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    return MESH_FORMATS[suffix].read_mesh(path)
