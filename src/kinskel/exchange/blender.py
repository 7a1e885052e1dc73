"""Alembic (``.abc``), FBX (``.fbx``) and ``.blend`` files, read through Blender's Python module ``bpy``.

``bpy`` pins numpy < 2, so it lives in its own environment and runs in a subprocess: a worker script
(:mod:`kinskel.exchange._blender_worker`) imports the file, evaluates the scene's meshes (modifiers,
armatures, shape keys, caches) at every frame and writes an .npz that this module reads.

Install once::

    python3.11 -m venv ~/.kinskel-bpy && ~/.kinskel-bpy/bin/pip install bpy

kinskel looks for that interpreter, or the one named by the environment variable ``KINSKEL_BPY_PYTHON``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError

__all__ = ["load", "bpy_python", "INSTALL_HINT", "ENV_VAR", "READERS"]

ENV_VAR = "KINSKEL_BPY_PYTHON"
DEFAULT_ENV = Path("~/.kinskel-bpy/bin/python")
INSTALL_HINT = (f"python3.11 -m venv ~/.kinskel-bpy && ~/.kinskel-bpy/bin/pip install bpy "
                f"(or set {ENV_VAR} to a Python that has bpy)")
WORKER = Path(__file__).with_name("_blender_worker.py")


def bpy_python() -> str | None:
    """The Python interpreter that has ``bpy``: ``$KINSKEL_BPY_PYTHON``, else ``~/.kinskel-bpy``, else
    this one if it has bpy; None when there is none."""
    named = os.environ.get(ENV_VAR)
    if named:
        return named
    default = DEFAULT_ENV.expanduser()
    if default.exists():
        return str(default)
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    return None


def load(path, objects=None, fps: float | None = None, frame_start: int | None = None,
         frame_end: int | None = None, timeout: float = 600.0, **_options) -> Animation:
    """Read an animated mesh from an Alembic, FBX or .blend file through Blender.

    Parameters
    ----------
    path : str or Path
    objects : list of str, optional
        Names of the mesh objects to take (default: every mesh object of the scene, by name). Several
        objects become one surface.
    fps : float, optional
        The frame rate to sample at. Alembic stores times in seconds and Blender maps them to frames at
        the scene's rate (24 by default), so give the rate the file was written at to get its own
        samples; for a .blend, the scene's frame range is rescaled to this rate.
    frame_start, frame_end : int, optional
        The frames to evaluate (default: the scene's range, which the Alembic import sets from the file).
    timeout : float
        Seconds before the Blender subprocess is stopped.

    Returns
    -------
    Animation with ``times`` from the scene's frame rate and ``meta['objects']``, ``meta['frames']``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    python = bpy_python()
    if python is None:
        raise InputError(f"{path}: reading {path.suffix} files needs Blender's bpy module in its own "
                         f"environment: {INSTALL_HINT}")
    options = {}
    if objects:
        options["objects"] = list(objects)
    if fps is not None:
        if not fps > 0:
            raise InputError(f"{path}: fps must be positive, got {fps}")
        options["fps"] = float(fps)
    if frame_start is not None:
        options["frame_start"] = int(frame_start)
    if frame_end is not None:
        options["frame_end"] = int(frame_end)
    with tempfile.TemporaryDirectory(prefix="kinskel-bpy-") as folder:
        target = Path(folder) / "frames.npz"
        try:
            run = subprocess.run([python, str(WORKER), str(path.resolve()), str(target), json.dumps(options)],
                                 capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
        except FileNotFoundError:
            raise InputError(f"{path}: the bpy Python {python!r} does not exist: {INSTALL_HINT}") from None
        except subprocess.TimeoutExpired:
            raise FormatError(f"{path}: Blender did not finish within {timeout:.0f} s") from None
        if run.returncode != 0 or not target.exists():
            raise _worker_error(path, python, run)
        with np.load(target) as data:
            vertices, faces, times = data["vertices"], data["faces"], data["times"]
            names, frames = data["objects"].tolist(), data["frames"]
    animation = Animation(vertices, faces, source=str(path), times=times)
    animation.meta.update({"objects": names, "frames": frames})
    return animation


def _worker_error(path: Path, python: str, run: subprocess.CompletedProcess) -> Exception:
    lines = (run.stderr or "").strip().splitlines()
    reported = [line.split("kinskel-bpy-error:", 1)[1].strip() for line in lines if "kinskel-bpy-error:" in line]
    if reported:
        if "has no bpy" in reported[-1]:
            return InputError(f"{path}: {python} has no bpy module: {INSTALL_HINT}")
        return FormatError(f"{path}: {reported[-1]}")
    last = lines[-1] if lines else f"exit status {run.returncode}"
    return FormatError(f"{path}: Blender failed ({last})")


READERS = {".abc": load, ".fbx": load, ".blend": load}
"""The file extensions this module reads."""
