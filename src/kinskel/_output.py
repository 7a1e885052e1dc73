"""Output folders written atomically: everything goes to a hidden temporary folder beside the target,
which replaces the target's files only once all of them are complete."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import OutputError

__all__ = ["check_output_dir", "check_output_file", "atomic_output_dir", "atomic_output_file",
           "discard_scratch"]


def _check_writable(target: Path) -> None:
    """Fail when ``target`` (a file or folder to be made) could not be created: its nearest existing
    ancestor must be a folder in which a file can be created (tried, not guessed from permission bits:
    root, read-only mounts and ACLs all answer truly)."""
    ancestor = target.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"{target}: cannot be created, {ancestor} is a file, not a folder")
    try:
        handle, probe = tempfile.mkstemp(prefix=".kinskel-probe.", dir=ancestor)
    except OSError as exc:
        raise OutputError(f"{target}: the folder {ancestor} is not writable ({exc.strerror or exc})") from None
    os.close(handle)
    os.unlink(probe)


def check_output_dir(out, overwrite: bool, marker: str | None = "skeleton.json") -> Path:
    """Fail early (before any work) when ``out`` cannot be written or holds a result already.

    ``marker`` is the file whose presence means a result (``None``: any file in the folder).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    if out.is_dir() and not overwrite:
        if marker is None and any(out.iterdir()):
            raise OutputError(f"{out}: already holds files; pass --overwrite to replace them")
        if marker is not None and (out / marker).exists():
            raise OutputError(f"{out}: already holds a result ({marker}); pass --overwrite to replace it")
    _check_writable(out / "result")
    return out


def check_output_file(path, overwrite: bool) -> Path:
    """Fail early (before any work) when the file ``path`` cannot be written or exists already."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, not a file")
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: already there; pass --overwrite to replace it")
    _check_writable(path)
    return path


def _scratch_beside(path: Path) -> Path:
    """A new hidden temporary folder in ``path``'s parent (made if needed), on the same file system, so
    that what is written there moves into place with one rename."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    except OSError as exc:
        raise OutputError(f"{path}: cannot be created ({exc.strerror or exc})") from None


def discard_scratch(path) -> None:
    """Remove the temporary folders of ``path`` (of :func:`atomic_output_dir` or
    :func:`atomic_output_file`) left by a process that was killed while writing it. Only when no other
    process may be writing ``path``."""
    path = Path(path)
    # mkdtemp's random part is 8 letters, digits or '_': a longer name is another path's scratch
    own = re.compile(re.escape(f".{path.name}.") + r"[a-z0-9_]{8}")
    try:
        found = [item for item in path.parent.iterdir() if own.fullmatch(item.name) and item.is_dir()]
    except OSError:
        return
    for item in found:
        shutil.rmtree(item, ignore_errors=True)


@contextmanager
def atomic_output_dir(out):
    """Yield a temporary folder; on success its files are moved into ``out``, on failure discarded."""
    out = Path(out)
    tmp = _scratch_beside(out)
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
    tmp = _scratch_beside(path)
    try:
        yield tmp / path.name
        os.replace(tmp / path.name, path)
    except OSError as exc:
        raise OutputError(f"{path}: could not write it ({exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
