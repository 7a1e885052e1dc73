"""MDD point caches (LightWave, Blender): vertex positions of every frame, with faces from a base mesh.

Layout (big-endian): int32 number of frames, int32 number of points, float32 time of every frame (seconds),
then float32 x y z of every point of every frame. Blender's exporter writes one extra block, the rest pose,
before the frames; the reader recognises it by the file size and keeps it in ``meta['rest_pose']``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError, OutputError
from ._pointcache import base_faces, check_sizes, read_floats

__all__ = ["load", "export", "READERS", "WRITERS"]


def load(path, mesh=None, faces=None, **_options) -> Animation:
    """Read the MDD point cache ``path``, with the faces of the base ``mesh`` file or the ``faces``
    (m, 3) given (:func:`~kinskel.exchange._pointcache.base_faces`).

    Returns
    -------
    Animation (float32 vertices) with the file's frame times (when they increase; they are always in
    ``meta['file_times']``), and ``meta['rest_pose']`` when the file has Blender's rest block.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    size = path.stat().st_size
    with open(path, "rb") as file:
        raw = file.read(8)
        if len(raw) < 8:
            raise FormatError(f"{path}: truncated: an MDD header needs 8 bytes, the file has {len(raw)}")
        t, n = (int(v) for v in np.frombuffer(raw, dtype=">i4"))
        check_sizes(path, t, n)
        block = 12 * n
        head = 8 + 4 * t
        if head + t * block not in (size, size - block):
            whole = max(size - head, 0) // block
            if size < head + t * block:
                raise FormatError(f"{path}: truncated: {t} frames of {n} points need {head + t * block} "
                                  f"bytes, the file has {size} ({whole} whole frames)")
            raise FormatError(f"{path}: {size} bytes is not {t} frames of {n} points (with or without a "
                              "rest pose); not an MDD file, or a wrong header")
        faces = base_faces(path, mesh, faces, n)
        times = read_floats(file, path, ">f4", t, "frame times").astype(np.float64)
        rest = None
        if size == head + (t + 1) * block:
            rest = read_floats(file, path, ">f4", 3 * n, "the rest pose").reshape(n, 3)
        vertices = read_floats(file, path, ">f4", 3 * n * t, f"{t} frames").reshape(t, n, 3)
    increasing = bool(np.all(np.diff(times) > 0))
    animation = Animation(vertices, faces, source=str(path), times=times if increasing else None)
    animation.meta["file_times"] = times
    if rest is not None:
        animation.meta["rest_pose"] = rest
    return animation


def export(animation: Animation, path, fps: float = 24.0, rest_pose: bool = False) -> None:
    """Write ``animation``'s vertices as an MDD point cache (its faces go in a separate base mesh).

    Parameters
    ----------
    fps : float
        Used for the frame times when ``animation.times`` is None.
    rest_pose : bool
        Write frame 0 once more before the frames, as Blender's exporter does.
    """
    vertices = np.asarray(animation.vertices, dtype=">f4")
    t, n, _ = vertices.shape
    times = animation.times if animation.times is not None else np.arange(t) / float(fps)
    try:
        with open(path, "wb") as out:
            out.write(np.array([t, n], dtype=">i4").tobytes())
            out.write(np.asarray(times, dtype=">f4").tobytes())
            if rest_pose:
                out.write(vertices[0].tobytes())
            out.write(vertices.tobytes())
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None


READERS = {".mdd": load}
"""The file extensions this module reads."""
WRITERS = {".mdd": export}
"""The file extensions this module writes an animation as: ``writer(animation, path)``."""
