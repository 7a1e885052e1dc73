"""Reading and writing files: one module per format, each with ``load`` and/or ``export``.

:func:`load` picks the reader from the path (a folder of frames, a glob pattern, or a file's extension).
"""

from __future__ import annotations

from pathlib import Path

from ..animation import Animation
from ..errors import FormatError, InputError

__all__ = ["load"]


def load(path, **options) -> Animation:
    """Read a mesh animation from ``path``.

    Parameters
    ----------
    path : str or Path
        An ``.npz``/``.npy`` file, or another format that :mod:`kinskel.exchange` reads.
    **options
        Format-specific options (for example ``mesh=`` for point caches).

    Raises
    ------
    InputError
        With a one-line message naming the file and what is wrong.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".npz", ".npy"):
        from . import npz
        return npz.load(path, **options)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    raise FormatError(f"{path}: unknown animation format {suffix or '(no extension)'!r}")
