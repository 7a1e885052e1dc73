"""NumPy archives: ``vertices`` (T, n, 3) and ``faces`` (m, 3), the layout of ../shared/data."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError

__all__ = ["load", "export", "first_line", "READERS", "WRITERS"]


def load(path, **_options) -> Animation:
    """Read an ``.npz`` holding ``vertices`` and ``faces`` (optionally ``times``); an ``.npy`` of vertices
    alone is read by :mod:`kinskel.exchange.npy`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - numpy's header parser raises many kinds on damaged files
        raise FormatError(f"{path}: not a readable .npz archive ({first_line(exc)})") from None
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
                raise FormatError(f"{path}: array {name!r} cannot be read ({first_line(exc)})") from None
    vertices, faces, times = arrays["vertices"], arrays["faces"], arrays.get("times")
    return Animation(vertices, faces, source=str(path), times=times)


def first_line(exc: Exception) -> str:
    """The first line of an exception's message (numpy's header errors span several)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def export(animation: Animation, path) -> None:
    """Write ``animation`` as an ``.npz`` with ``vertices``, ``faces`` (and ``times``)."""
    arrays = {"vertices": animation.vertices, "faces": animation.faces.astype(np.int32)}
    if animation.times is not None:
        arrays["times"] = animation.times
    np.savez_compressed(path, **arrays)


READERS = {".npz": load}
"""The file extensions this module reads."""
WRITERS = {".npz": export}
"""The file extensions this module writes an animation as: ``writer(animation, path)``."""
