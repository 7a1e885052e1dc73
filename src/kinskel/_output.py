"""Output folders written atomically: everything goes to a hidden temporary folder beside the target,
which replaces the target's files only once all of them are complete."""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import OutputError

__all__ = ["check_output_dir", "atomic_output_dir", "atomic_output_file"]


def check_output_dir(out, overwrite: bool, marker: str = "skeleton.json") -> Path:
    """Fail early (before any work) when ``out`` cannot be written or holds a result already."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    if (out / marker).exists() and not overwrite:
        raise OutputError(f"{out}: already holds a result ({marker}); pass --overwrite to replace it")
    parent = out if out.exists() else out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: the folder {parent} is not writable")
    return out


@contextmanager
def atomic_output_dir(out):
    """Yield a temporary folder; on success its files are moved into ``out``, on failure discarded."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield tmp
        out.mkdir(parents=True, exist_ok=True)
        for item in sorted(tmp.rglob("*")):
            if item.is_file():
                target = out / item.relative_to(tmp)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(item, target)
    except OSError as exc:
        raise OutputError(f"{out}: could not write the result ({exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def atomic_output_file(path):
    """Yield a path in a temporary folder beside ``path``: on success the file written there replaces
    ``path``, on failure it is discarded."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        yield tmp / path.name
        os.replace(tmp / path.name, path)
    except OSError as exc:
        raise OutputError(f"{path}: could not write it ({exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
