"""NumPy archives: ``vertices`` (T, n, 3) and ``faces`` (m, 3), the layout of ../shared/data."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError

__all__ = ["load", "export"]


def load(path, **_options) -> Animation:
    """Read an ``.npz`` holding ``vertices`` and ``faces`` (optionally ``times``)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            if isinstance(data, np.ndarray):
                raise FormatError(f"{path}: a bare .npy array has no faces; use an .npz with "
                                  "'vertices' and 'faces'")
            missing = [k for k in ("vertices", "faces") if k not in data.files]
            if missing:
                raise FormatError(f"{path}: missing array(s) {', '.join(missing)} "
                                  f"(found {', '.join(data.files) or 'none'})")
            vertices = data["vertices"]
            faces = data["faces"]
            times = data["times"] if "times" in data.files else None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise FormatError(f"{path}: not a readable .npz archive ({exc})") from None
    return Animation(vertices, faces, source=str(path), times=times)


def export(animation: Animation, path) -> None:
    """Write ``animation`` as an ``.npz`` with ``vertices``, ``faces`` (and ``times``)."""
    arrays = {"vertices": animation.vertices, "faces": animation.faces.astype(np.int32)}
    if animation.times is not None:
        arrays["times"] = animation.times
    np.savez_compressed(path, **arrays)
