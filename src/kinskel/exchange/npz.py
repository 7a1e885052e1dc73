"""NumPy archives: ``vertices`` (T, n, 3) and ``faces`` (m, 3), the layout of ../shared/data."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError

__all__ = ["load", "export"]


def load(path, mesh=None, faces=None, **_options) -> Animation:
    """Read an ``.npz`` holding ``vertices`` and ``faces`` (optionally ``times``), or an ``.npy`` of
    vertices (T, n, 3) whose faces come from a base ``mesh`` file or a ``faces`` array."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.suffix.lower() == ".npy":
        return _load_npy(path, mesh, faces)
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - numpy's header parser raises many kinds on damaged files
        raise FormatError(f"{path}: not a readable .npz archive ({_one_line(exc)})") from None
    with data:
        if isinstance(data, np.ndarray):
            raise FormatError(f"{path}: a bare .npy array has no faces; use an .npz with "
                              "'vertices' and 'faces'")
        missing = [k for k in ("vertices", "faces") if k not in data.files]
        if missing:
            raise FormatError(f"{path}: missing array(s) {', '.join(missing)} "
                              f"(found {', '.join(data.files) or 'none'})")
        arrays = {}
        for name in ("vertices", "faces", "times"):
            if name not in data.files:
                continue
            try:
                arrays[name] = data[name]
            except Exception as exc:  # noqa: BLE001 - zlib, zipfile and numpy errors of a damaged member
                raise FormatError(f"{path}: array {name!r} cannot be read ({_one_line(exc)})") from None
    vertices, faces, times = arrays["vertices"], arrays["faces"], arrays.get("times")
    return Animation(vertices, faces, source=str(path), times=times)


def _load_npy(path: Path, mesh, faces) -> Animation:
    from ._cache import base_faces

    try:
        # memory-mapped: a long animation is paged in as the stages read it, never copied
        vertices = np.load(path, allow_pickle=False, mmap_mode="r")
    except Exception as exc:  # noqa: BLE001 - numpy's header parser raises many kinds on damaged files
        raise FormatError(f"{path}: not a readable .npy array ({_one_line(exc)})") from None
    if not isinstance(vertices, np.ndarray) or vertices.ndim not in (2, 3) or vertices.shape[-1] != 3:
        raise FormatError(f"{path}: an .npy animation must hold vertices (T, n, 3), got "
                          f"{getattr(vertices, 'shape', type(vertices).__name__)}")
    if mesh is None and faces is None:
        raise InputError(f"{path}: a bare .npy array has no faces; give the base mesh "
                         "(load(path, mesh='base.obj'), or --mesh) or use an .npz with 'vertices' and 'faces'")
    faces = base_faces(path, mesh, faces, vertices.shape[-2])
    return Animation(vertices, faces, source=str(path))


def _one_line(exc: Exception) -> str:
    """The first line of an exception's message (numpy's header errors span several)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def export(animation: Animation, path) -> None:
    """Write ``animation`` as an ``.npz`` with ``vertices``, ``faces`` (and ``times``)."""
    arrays = {"vertices": animation.vertices, "faces": animation.faces.astype(np.int32)}
    if animation.times is not None:
        arrays["times"] = animation.times
    np.savez_compressed(path, **arrays)
