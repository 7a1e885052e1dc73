"""The result folder of an extraction: :func:`save` writes it, :func:`load_result` reads it back.

A result folder (what ``kinskel extract -o OUT`` writes) holds:

- ``skeleton.json``: the skeleton, parameters, input summary, repairs, pieces, timings and warnings
  (schema in :mod:`kinskel.exchange.skeleton_json`);
- ``fields.npz``: per-vertex arrays (n,) of the input mesh: ``deviation`` (L_d), ``f``, ``segments``
  (skeleton edge of each vertex, -1 for none), ``reeb_arc``; and ``feature_points`` (k,);
- ``segments.ply``, ``segments.obj``, ``deviation.ply``: frame 0 coloured by segment and by L_d;
- ``uvs.npz``, only for an input with UVs (a glTF or FBX file): how the file draws its surface, which
  ``kinskel export`` gives the rig (``meta['uvs']`` of :func:`kinskel.exchange.gltf.load`).

It holds no animation: a command that needs the frames reads them from where skeleton.json says they
came from (:meth:`SavedResult.load_animation`). Reading never re-runs the extraction.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import exchange
from ._output import atomic_output_dir, check_output_dir
from .errors import FormatError, InputError, KinskelError
from .render.colors import scalar_colors, segment_colors
from .exchange._meshout import export_ply, export_segmented_obj
from .exchange.skeleton_json import dumps, fields_arrays, load_skeleton, result_to_dict
from .params import ExtractParams
from .skeleton import Skeleton

__all__ = ["SavedResult", "save", "load_result", "write_files", "FIELDS"]

FIELDS = ("deviation", "f", "segments", "reeb_arc")
"""The per-vertex arrays of ``fields.npz`` (with ``feature_points``, which is not per vertex)."""


@dataclass
class SavedResult:
    """What a result folder holds (see the module's docstring), as :func:`load_result` reads it.

    Attributes
    ----------
    folder : Path
    skeleton : Skeleton
    deviation : (n,) float64, L_d per vertex of the input mesh
    f : (n,) float64, geodesic distance to the nearest feature point of its piece on frame 0
    segments : (n,) int64, skeleton edge of each vertex (-1: none)
    feature_points : (k,) int64, vertex indices
    reeb_arc : (n,) int64, Reeb graph arc of each vertex (-1: none)
    params : ExtractParams, the parameters the result was extracted with
    input : dict, summary of the input animation (``source``, ``frames``, ``vertices``, ``faces``...)
    warnings : list of str
    document : dict, the whole of skeleton.json (repairs, pieces, timings, counts...)
    """

    folder: Path
    skeleton: Skeleton
    deviation: np.ndarray
    f: np.ndarray
    segments: np.ndarray
    feature_points: np.ndarray
    reeb_arc: np.ndarray
    params: ExtractParams
    input: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    document: dict = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        return len(self.deviation)

    @property
    def n_frames(self) -> int:
        """Frames of the animation the skeleton follows (0 when skeleton.json does not say)."""
        return int(self.document.get("frames") or 0)

    def animation_path(self, given=None) -> str:
        """Where the animation is: ``given``, else FOLDER/animation.npz (``kinskel demo`` writes it),
        else the source recorded in skeleton.json when it still exists."""
        if given:
            return str(given)
        if (self.folder / "animation.npz").is_file():
            return str(self.folder / "animation.npz")
        source = self.input.get("source")
        if source and not str(source).startswith("<") and Path(source).exists():
            return str(source)
        raise InputError(f"{self.folder}: cannot find the animation (recorded source: {source!r}); "
                         "pass it with --input")

    def uvs(self) -> dict | None:
        """The arrays of ``uvs.npz`` (the input's UVs, file triangles and materials), None without it."""
        path = self.folder / "uvs.npz"
        if not path.is_file():
            return None
        try:
            with np.load(path) as data:
                return {key: data[key] for key in data.files}
        except (OSError, ValueError) as exc:
            raise FormatError(f"{path}: not a readable .npz archive ({exc})") from None

    def load_animation(self, given=None, mesh=None):
        """Read the animation the result was extracted from (see :meth:`animation_path`; ``mesh`` is
        the base mesh of a point cache) and check that it is that one: same vertex and frame counts.

        Returns
        -------
        Animation
        """
        source = self.animation_path(given)
        animation = exchange.load(source, **({"mesh": mesh} if mesh else {}))
        if animation.n_vertices != self.n_vertices:
            raise InputError(f"{source}: has {animation.n_vertices} vertices, but the result in "
                             f"{self.folder} was computed on {self.n_vertices}; pass the right animation "
                             "with --input")
        if self.n_frames and animation.n_frames != self.n_frames:
            raise InputError(f"{source}: has {animation.n_frames} frames, but the result in {self.folder} "
                             f"has {self.n_frames}; pass the right animation with --input")
        return animation


def write_files(folder, result, animation=None) -> list[str]:
    """Write the files of ``result`` (an :class:`~kinskel.pipeline.ExtractionResult`) into the existing
    folder ``folder``, as they are: :func:`save` is the safe way, this is for a command that adds its
    own files to the same atomic folder. The meshes need ``animation`` (its frame 0 and faces) and are
    left out without it. Returns the names of the files written."""
    folder = Path(folder)
    (folder / "skeleton.json").write_text(dumps(result_to_dict(result)))
    np.savez_compressed(folder / "fields.npz", **fields_arrays(result))
    if animation is None:
        return ["skeleton.json", "fields.npz"]
    rest = animation.vertices[0]
    export_ply(folder / "segments.ply", rest, animation.faces, segment_colors(result.segments))
    export_ply(folder / "deviation.ply", rest, animation.faces,
                scalar_colors(np.sqrt(result.deviation), cmap="Reds"))
    export_segmented_obj(folder / "segments.obj", rest, animation.faces, result.segments)
    files = ["skeleton.json", "fields.npz", "segments.ply", "deviation.ply", "segments.obj"]
    if animation.meta.get("uvs") is not None:
        np.savez_compressed(folder / "uvs.npz", **animation.meta["uvs"])
        files.append("uvs.npz")
    return files


def save(result, folder, animation=None, overwrite: bool = False) -> list[str]:
    """Write ``result`` into the result folder ``folder``, atomically: the files appear together once
    all are written, or (on any failure) not at all, and an earlier result is left as it was.

    Parameters
    ----------
    result : ExtractionResult
    folder : str or Path, made if needed
    animation : Animation, optional, the one ``result`` was extracted from: without it the segmentation
        meshes (segments.ply, segments.obj, deviation.ply) are not written
    overwrite : bool, replace a result already in ``folder`` (else an OutputError)

    Returns
    -------
    list of str, the names of the files written

    Examples
    --------
    >>> import kinskel, kinskel.synth
    >>> anim = kinskel.synth.generate("snake", faces=2000, frames=6).animation()  # doctest: +SKIP
    >>> kinskel.save(kinskel.extract(anim), "snake-skeleton", anim)               # doctest: +SKIP
    ['skeleton.json', 'fields.npz', 'segments.ply', 'deviation.ply', 'segments.obj']
    """
    folder = check_output_dir(folder, overwrite)
    with atomic_output_dir(folder) as tmp:
        return write_files(tmp, result, animation)


def load_result(folder) -> SavedResult:
    """Read the result folder ``folder`` (see :func:`save`) back, without re-running anything.

    Raises
    ------
    InputError : ``folder`` is no folder
    FormatError : skeleton.json or fields.npz is missing or malformed (the message names the file)

    Examples
    --------
    >>> saved = kinskel.load_result("snake-skeleton")   # doctest: +SKIP
    >>> saved.skeleton.counts()["motion"], saved.params.persistence  # doctest: +SKIP
    (5, 0.01)
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder (a folder written by `kinskel extract` is needed)")
    if not (folder / "skeleton.json").is_file():
        raise InputError(f"{folder}: no skeleton.json (not a folder written by `kinskel extract`)")
    skeleton, doc = load_skeleton(folder / "skeleton.json")
    arrays = _read_fields(folder / "fields.npz")
    known = {fld.name for fld in dataclasses.fields(ExtractParams)}
    try:  # a parameter a later kinskel added is ignored: the skeleton is what it is
        params = ExtractParams(**{k: v for k, v in (doc.get("parameters") or {}).items() if k in known})
    except KinskelError as exc:
        raise FormatError(f"{folder / 'skeleton.json'}: parameters: {exc}") from None
    return SavedResult(folder, skeleton, arrays["deviation"], arrays["f"], arrays["segments"],
                       arrays["feature_points"], arrays["reeb_arc"], params, dict(doc.get("input") or {}),
                       list(doc.get("warnings") or []), doc)


def _read_fields(path: Path) -> dict:
    """The arrays of ``fields.npz``, as float64 (L_d, f) and int64 (labels, vertex indices), each
    checked for its shape."""
    try:
        with np.load(path) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise FormatError(f"{path}: not a readable .npz archive ({exc})") from None
    missing = [key for key in FIELDS + ("feature_points",) if key not in arrays]
    if missing:
        raise FormatError(f"{path}: no array {missing[0]!r}")
    n = len(arrays["deviation"])
    for key in FIELDS:
        if arrays[key].shape != (n,):
            raise FormatError(f"{path}: {key} has shape {arrays[key].shape}, the fields have ({n},)")
    arrays["feature_points"] = arrays["feature_points"].ravel()
    kinds = {"deviation": np.float64, "f": np.float64}
    return {key: np.asarray(arrays[key], dtype=kinds.get(key, np.int64))
            for key in FIELDS + ("feature_points",)}
