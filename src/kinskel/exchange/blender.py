"""Alembic (``.abc``), FBX (``.fbx``) and ``.blend`` files through Blender's Python module ``bpy``: animated
meshes read (:func:`load`), rigs written as FBX or .blend (:func:`export_rig`).

``bpy`` pins numpy < 2, so it lives in its own environment and runs in a subprocess: a worker script
(:mod:`kinskel.exchange._blender_worker`) imports the file, evaluates the scene's meshes (modifiers,
armatures, shape keys, caches) at every frame and writes an .npz that this module reads; or it builds an
armature, a skinned mesh and an action from an .npz of the rig and exports them.

Blender's world is Z-up; Alembic, FBX and glTF files, and kinskel's outputs, are Y-up. Blender's importers
turn Y-up files to Z-up, so :func:`load` turns its results back (x, y, z) -> (x, z, -y), and
:func:`export_rig` the other way, for the exporter to turn them back again: a file in, a rig out, both
stand upright in Blender and in Y-up tools.

Install once::

    python3.11 -m venv ~/.kinskel-bpy && ~/.kinskel-bpy/bin/pip install bpy

kinskel looks for that interpreter, or the one named by the environment variable ``KINSKEL_BPY_PYTHON``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError, InputError
from ._timing import frame_rate, rig_times

__all__ = ["load", "export_rig", "alembic_frame_rate", "corner_uvs", "bpy_python", "INSTALL_HINT", "ENV_VAR",
           "READERS", "RIG_WRITERS"]

ENV_VAR = "KINSKEL_BPY_PYTHON"
DEFAULT_ENV = Path("~/.kinskel-bpy/bin/python")
INSTALL_HINT = (f"python3.11 -m venv ~/.kinskel-bpy && ~/.kinskel-bpy/bin/pip install bpy "
                f"(or set {ENV_VAR} to a Python that has bpy)")
WORKER = Path(__file__).with_name("_blender_worker.py")
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""(x, y, z) -> (x, -z, y), as Blender's importers turn a Y-up file; its transpose turns them back."""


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
         frame_end: int | None = None, y_up: bool = True, timeout: float = 600.0, **_options) -> Animation:
    """Read an animated mesh from an Alembic, FBX or .blend file through Blender.

    Parameters
    ----------
    path : str or Path
    objects : list of str, optional
        Names of the mesh objects to take (default: every mesh object of the scene, by name). Several
        objects become one surface.
    fps : float, optional
        The frame rate to sample at. Default: an Alembic file's own (its time sampling), a .blend's or
        FBX's scene rate. For a .blend the scene's frame range is rescaled to this rate; an Alembic file
        is resampled at it (Blender interpolates between the file's samples).
    frame_start, frame_end : int, optional
        The frames to evaluate (default: the scene's range, which the Alembic import sets from the file,
        or the range of an FBX file's animation).
    y_up : bool
        Turn Blender's Z-up world to Y-up, (x, y, z) -> (x, z, -y), the axes of the Alembic or FBX
        file (whose importers turn it to Z-up) and of kinskel's outputs. False keeps Blender's axes.
    timeout : float
        Seconds before the Blender subprocess is stopped.

    Returns
    -------
    Animation with ``times`` from the frame rate and ``meta['objects']``, ``meta['frames']`` (Blender's
    frame numbers) and ``meta['fps']``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    options = {}
    if objects:
        options["objects"] = list(objects)
    if fps is not None:
        if not fps > 0:
            raise InputError(f"{path}: fps must be positive, got {fps}")
        options["fps"] = float(fps)
    elif path.suffix.lower() == ".abc":
        rate = alembic_frame_rate(path)
        if rate is not None:
            options["fps"] = rate
    if frame_start is not None:
        options["frame_start"] = int(frame_start)
    if frame_end is not None:
        options["frame_end"] = int(frame_end)
    with tempfile.TemporaryDirectory(prefix="kinskel-bpy-") as folder:
        target = Path(folder) / "frames.npz"
        _run_worker("read", path, path.resolve(), target, options, timeout)
        with np.load(target) as data:
            vertices, faces, times = data["vertices"], data["faces"], data["times"]
            names, frames = data["objects"].tolist(), data["frames"]
            uvs = None if "corner_uv" not in data.files else corner_uvs(
                faces, data["corner_uv"], data["face_material"], str(data["materials"]))
    if y_up:
        vertices = vertices @ Y_UP_TO_Z_UP.astype(vertices.dtype)  # row vectors: @ C means C^T v
    animation = Animation(vertices, faces, source=str(path), times=times)
    animation.meta.update({"objects": names, "frames": frames,
                           "fps": frame_rate(times) if len(times) > 1 else options.get("fps")})
    if uvs is not None:
        animation.meta["uvs"] = uvs
    return animation


def corner_uvs(faces, corner_uv, face_material, materials: str) -> dict:
    """The drawing of a mesh whose UVs are per triangle corner (Blender's loops), in the form of
    ``meta['uvs']`` of :func:`kinskel.exchange.gltf.load`: a file vertex for every distinct (vertex, UV)
    pair, as a glTF file would split them.

    Parameters
    ----------
    faces : (m, 3) int, triangles of the mesh's vertices
    corner_uv : (m, 3, 2) float, UV of every corner, Blender's (v up; glTF's v runs down)
    face_material : (m,) int, index into ``materials`` (-1: none)
    materials : str, a JSON list of glTF materials

    Returns
    -------
    dict of arrays: ``uv`` (N, 2) float32, ``vertex_map`` (N,), ``faces`` (m, 3) of file vertices,
    ``face_material`` (m,) and, with materials, ``materials`` (JSON of :func:`gltf._material_arrays`'s form)
    """
    faces = np.asarray(faces, dtype=np.int64)
    uv = np.asarray(corner_uv, dtype=np.float32).reshape(-1, 2) * [1.0, -1.0] + [0.0, 1.0]
    keys = np.column_stack([faces.reshape(-1).astype(np.float64), uv])
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    out = {"uv": unique[:, 1:].astype(np.float32), "vertex_map": unique[:, 0].astype(np.int64),
           "faces": inverse.reshape(-1, 3).astype(np.int64),
           "face_material": np.asarray(face_material, dtype=np.int64)}
    described = json.loads(materials)
    if described:
        out["materials"] = np.array(json.dumps({"materials": described, "textures": [], "samplers": [],
                                                "images": [], "extensionsUsed": []}))
    return out


def _run_worker(mode: str, path: Path, source: Path, target: Path, options: dict, timeout: float) -> None:
    """Run the bpy worker in ``mode`` ('read' or 'rig') from ``source`` to ``target``; errors name ``path``."""
    python = bpy_python()
    if python is None:
        raise InputError(f"{path}: kinskel needs Blender's bpy module for {path.suffix} files, in its own "
                         f"environment: {INSTALL_HINT}")
    try:
        run = subprocess.run([python, str(WORKER), mode, str(source), str(target), json.dumps(options)],
                             capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    except FileNotFoundError:
        raise InputError(f"{path}: the bpy Python {python!r} does not exist: {INSTALL_HINT}") from None
    except subprocess.TimeoutExpired:
        raise FormatError(f"{path}: Blender did not finish within {timeout:.0f} s") from None
    if run.returncode != 0 or not target.exists():
        raise _worker_error(path, python, run)


def alembic_frame_rate(path) -> float | None:
    """The frame rate of an Alembic (Ogawa) file: the rate of its most-sampled time sampling.

    Alembic keeps times in seconds; Blender maps them to frames at the scene's rate, so to get the
    file's own samples the scene must run at the file's rate. The archive's root group holds, as its
    fifth child, every time sampling: max sample count (uint32), time per cycle (float64), sample count
    (uint32) and the sample times (float64 each). Index 0 is the static default and is skipped.

    Returns
    -------
    float, frames per second (1 / time per cycle; for acyclic samplings 1 / the median step), or None
    when the file is not Ogawa or holds no animated sampling.
    """
    data = Path(path).read_bytes()
    if data[:5] != b"Ogawa" or len(data) < 16:
        return None
    try:
        root = struct.unpack_from("<Q", data, 8)[0]
        count = struct.unpack_from("<Q", data, root)[0]
        samplings = struct.unpack_from("<Q", data, root + 8 + 8 * 4)[0] if count > 4 else 0
        if not samplings >> 63:  # a group, not data: not an Alembic archive
            return None
        start = samplings & ~(1 << 63)
        size = struct.unpack_from("<Q", data, start)[0]
        block, position, best = data[start + 8:start + 8 + size], 0, (1, None)
        for index in range(len(block)):  # a loop over the file's time samplings (a handful)
            if position + 16 > len(block):
                break
            max_samples, per_cycle, n_times = struct.unpack_from("<IdI", block, position)
            times = np.frombuffer(block, "<f8", n_times, position + 16)
            position += 16 + 8 * n_times
            acyclic = per_cycle >= np.finfo(np.float64).max / 64.0
            if acyclic:
                rate = 1.0 / float(np.median(np.diff(times))) if n_times > 1 else None
            else:
                rate = 1.0 / per_cycle
            if index > 0 and max_samples > best[0] and rate and np.isfinite(rate):
                best = (max_samples, rate)
    except (struct.error, ValueError):
        return None
    return best[1]


def export_rig(rig, path, transforms=None, times=None, name: str | None = None, timeout: float = 600.0) -> Path:
    """Write a :class:`kinskel.rig.Rig` as an FBX (``.fbx``) or Blender (``.blend``) file, through Blender:
    an armature of the rig's bones (pivot to tail), the rest mesh with a vertex group per bone and an
    Armature modifier, and an action keying every bone at frames 0..T-1 (linear; FBX time 0 on), at the
    rig's frame rate.

    Parameters
    ----------
    rig : Rig
    path : str or Path
    transforms : (T, J, 4, 4), optional, bone motions from the rest pose (default: the rig's own)
    times : (T,) seconds, optional (default: the rig's; their median step gives the frame rate)
    name : str, optional, of the mesh object (default: the file's stem); the armature is ``NAME_rig``,
        its data ``NAME_armature``, the mesh data ``NAME_mesh`` and the action ``NAME_motion``
    timeout : float, seconds before Blender is stopped

    Returns
    -------
    The path written.
    """
    path = Path(path)
    transforms = rig.transforms if transforms is None else np.asarray(transforms, dtype=np.float64)
    fps = frame_rate(rig_times(rig, transforms, times))
    with tempfile.TemporaryDirectory(prefix="kinskel-bpy-") as folder:
        source = Path(folder) / "rig.npz"
        np.savez(source, **_blender_rig_arrays(rig, transforms))
        target = path.resolve()
        _run_worker("rig", path, source, target, {"name": name or path.stem, "fps": fps}, timeout)
    return path


def _blender_rig_arrays(rig, transforms: np.ndarray) -> dict:
    """The rig's arrays in Blender's Z-up axes.

    A bone is at least 1% of the diagonal long (Blender drops a bone of zero length), and its tail is
    moved off the line to its child by 1% of its length: Blender's FBX importer connects a child whose
    head lies on its parent's axis at the parent's length, and a connected bone ignores its
    translation keys (the small drift of a pivot relative to its parent bone)."""
    C = np.eye(4)
    C[:3, :3] = Y_UP_TO_Z_UP
    heads, tails = rig.rest_positions @ Y_UP_TO_Z_UP.T, rig.tail_positions @ Y_UP_TO_Z_UP.T
    diagonal = float(np.linalg.norm(np.ptp(rig.rest_vertices, axis=0)))
    short = np.linalg.norm(tails - heads, axis=1) < 1e-2 * diagonal
    tails[short] = heads[short] + [0.0, 0.0, 1e-2 * diagonal]
    along = tails - heads
    across = np.cross(along, np.eye(3)[np.argmin(np.abs(along), axis=1)])
    tails += 1e-2 * across / np.linalg.norm(across, axis=1, keepdims=True) * np.linalg.norm(along, axis=1,
                                                                                             keepdims=True)
    return {"joint_names": np.array(rig.joint_names), "parents": rig.parents, "heads": heads, "tails": tails,
            "transforms": C @ transforms @ C.T, "indices": rig.indices, "weights": rig.weights,
            "rest_vertices": rig.rest_vertices @ Y_UP_TO_Z_UP.T, "faces": rig.faces}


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
RIG_WRITERS = {".fbx": export_rig}
"""The file extensions this module writes a rig as: ``writer(rig, path, transforms=None, times=None)``."""
