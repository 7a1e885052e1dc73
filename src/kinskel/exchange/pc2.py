"""PC2 point caches (Blender, 3ds Max): vertex positions of every frame, with faces from a base mesh.

Layout (little-endian): ``b'POINTCACHE2\\0'``, int32 version (1), int32 number of points, float32 start
frame, float32 sample rate (frames per sample), int32 number of samples, then float32 x y z of every point
of every sample.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError, OutputError
from ._pointcache import base_faces, check_sizes

__all__ = ["load", "export", "read_header", "MAGIC", "READERS", "WRITERS"]

MAGIC = b"POINTCACHE2\0"
_HEADER = np.dtype([("magic", "S12"), ("version", "<i4"), ("points", "<i4"), ("start", "<f4"),
                    ("rate", "<f4"), ("samples", "<i4")])


def read_header(file, path: Path) -> dict:
    """The header fields of an open PC2 file (version, points, start, rate, samples)."""
    raw = file.read(_HEADER.itemsize)
    if len(raw) < _HEADER.itemsize or not raw.startswith(MAGIC):
        if raw[:len(MAGIC)] == MAGIC[:len(raw)] and len(raw) < _HEADER.itemsize:
            raise FormatError(f"{path}: truncated: the PC2 header needs {_HEADER.itemsize} bytes, "
                              f"the file has {len(raw)}")
        raise FormatError(f"{path}: not a PC2 file (it does not start with 'POINTCACHE2')")
    header = np.frombuffer(raw, dtype=_HEADER)[0]
    fields = {name: header[name].item() for name in ("version", "points", "start", "rate", "samples")}
    if fields["version"] != 1:
        raise FormatError(f"{path}: PC2 version {fields['version']}, only version 1 exists")
    check_sizes(path, fields["samples"], fields["points"])
    return fields


def load(path, mesh=None, faces=None, fps: float | None = None, **_options) -> Animation:
    """Read the PC2 point cache ``path``, with the faces of the base ``mesh`` file or the ``faces``
    (m, 3) given (:func:`~kinskel.exchange._pointcache.base_faces`).

    Parameters
    ----------
    fps : float, optional
        Frames per second: when given, ``times`` are the samples' frame numbers divided by ``fps``.

    Returns
    -------
    Animation (float32 vertices, memory-mapped from the file) with ``meta['frame_numbers']``, the scene
    frame of every sample.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    with open(path, "rb") as file:
        header = read_header(file, path)
        n, t = header["points"], header["samples"]
        faces = base_faces(path, mesh, faces, n)
        size = path.stat().st_size
        expected = _HEADER.itemsize + 12 * n * t
        if size < expected:
            raise FormatError(f"{path}: truncated: {t} samples of {n} points need {expected} bytes, the "
                              f"file has {size} ({(size - _HEADER.itemsize) // (12 * n)} whole samples)")
        if size > expected:
            raise FormatError(f"{path}: {size - expected} bytes after the {t} samples the header declares")
    # memory-mapped: a long cache is paged in as the stages read it, never copied (float32 little-endian
    # is the native layout of the machines kinskel runs on; elsewhere validation makes one native copy)
    vertices = np.memmap(path, dtype="<f4", mode="r", offset=_HEADER.itemsize, shape=(t, n, 3))
    frame_numbers = header["start"] + header["rate"] * np.arange(t)
    times = None if fps is None else frame_numbers / float(fps)
    animation = Animation(vertices, faces, source=str(path), times=times)
    animation.meta["frame_numbers"] = frame_numbers
    return animation


def export(animation: Animation, path, start_frame: float = 0.0, sample_rate: float = 1.0) -> None:
    """Write ``animation``'s vertices as a PC2 point cache (its faces go in a separate base mesh)."""
    vertices = np.asarray(animation.vertices, dtype="<f4")
    header = np.array([(MAGIC, 1, vertices.shape[1], start_frame, sample_rate, vertices.shape[0])],
                      dtype=_HEADER)
    try:
        with open(path, "wb") as out:
            out.write(header.tobytes())
            out.write(vertices.tobytes())
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None


READERS = {".pc2": load}
"""The file extensions this module reads."""
WRITERS = {".pc2": export}
"""The file extensions this module writes an animation as: ``writer(animation, path)``."""
