"""numba, imported when a compiled kernel is first needed, with an on-disk cache that works when kinskel
is installed read-only.

numba caches a compiled function next to its source, else in the user's cache folder; when neither can
be written (a read-only install in a container without a home), it cannot cache at all, and every new
process would compile again. :func:`load` then points ``NUMBA_CACHE_DIR`` at a folder of the temporary
directory first. Only the large inputs (:mod:`kinskel.deviation` above its size, :mod:`kinskel.simplify`)
and the rig use numba: ``kinskel --help`` and a Horse-sized extraction never import it.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

__all__ = ["load", "cache_dir"]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        return os.access(folder, os.W_OK)
    except OSError:
        return False


def cache_dir() -> str | None:
    """The folder numba should cache in, or None where its own choice works (the source tree or the
    user's cache folder is writable, or ``NUMBA_CACHE_DIR`` is set)."""
    if os.environ.get("NUMBA_CACHE_DIR") or os.access(Path(__file__).parent, os.W_OK):
        return None
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"
    if _writable(user):
        return None
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return str(Path(tempfile.gettempdir()) / f"kinskel-numba-{uid}")


def load():
    """The numba module, with ``NUMBA_CACHE_DIR`` set first when :func:`cache_dir` says so."""
    if "numba" not in sys.modules:
        folder = cache_dir()
        if folder is not None:
            os.environ["NUMBA_CACHE_DIR"] = folder
    import numba

    return numba
