"""``skeleton.json`` and ``fields.npz``: what ``kinskel extract`` writes (:mod:`kinskel.result` writes
and reads the whole result folder with these).

Schema of ``skeleton.json`` (``schema_version`` 1; see docs/skeleton-json.md):

- ``format``: ``"kinskel-skeleton"``, ``schema_version``: 1, ``kinskel_version``
- ``input``: summary of the animation (source, frames, vertices, faces, boundary edges)
- ``parameters``: the :class:`~kinskel.params.ExtractParams` used
- ``frames``: T
- ``nodes``: list of ``{"id", "kind": "motion" | "topological", "position": [x, y, z] (frame 0),
  "positions": [[x, y, z], ...] (one per frame), "f", "critical": "minimum" | "saddle" | "maximum" |
  null, "vertex": int | null, "arc": int | null, "piece": int}``; motion nodes may also carry
  ``"joint_position"`` and ``"joint_positions"`` (a joint centre fitted to the rigid motion of the two
  segments they join). ``piece`` is the connected piece of the mesh the node belongs to
- ``edges``: ``[[id, id], ...]``; edge k owns the surface segment of the vertices labelled k in
  ``fields.npz``
- ``feature_points``: vertex indices; ``reeb``: node and arc counts; ``timings``: seconds per stage
- ``warnings``: list of strings
- ``repairs``: counts of what :func:`kinskel.repair.repair_mesh` found and did (welded vertices, dropped
  degenerate and duplicate faces, cut non-manifold edges, split non-manifold vertices, ...)
- ``pieces``: ``{"count", "kept", "min_area", "min_faces", "left_out": {"count", "faces", "vertices"},
  "pieces": [{"id", "faces", "vertices", "area", "diameter"}, ...] (the kept ones)}``; for a mesh of
  several pieces also ``"skeletons"`` and, per piece, ``"role"`` and ``"skeleton"`` (see
  :class:`kinskel.surface.Pieces`)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import FormatError, InputError
from ..skeleton import Skeleton, SkeletonNode

_string = json.encoder.encode_basestring_ascii  # the C function json.dumps uses (ensure_ascii)
_compact = json.JSONEncoder(separators=(",", ":")).encode  # C, without an indent

__all__ = ["FORMAT", "SCHEMA_VERSION", "skeleton_to_dict", "result_to_dict", "dumps", "read_json",
           "load_skeleton", "skeleton_from_dict", "point_array", "fields_arrays"]

FORMAT = "kinskel-skeleton"
SCHEMA_VERSION = 1


def _round(values, digits: int = 7):
    return np.round(np.asarray(values, dtype=np.float64), digits).tolist()


def skeleton_to_dict(skeleton: Skeleton) -> dict:
    nodes = []
    for node in skeleton.nodes:
        entry = {"id": node.id, "kind": node.kind, "position": _round(node.positions[0]),
                 "positions": _round(node.positions), "f": round(float(node.f), 9),
                 "critical": node.critical, "vertex": node.vertex, "arc": node.arc, "piece": node.piece}
        if node.joint_positions is not None:
            entry["joint_position"] = _round(node.joint_positions[0])
            entry["joint_positions"] = _round(node.joint_positions)
        nodes.append(entry)
    return {"nodes": nodes, "edges": np.asarray(skeleton.edges, dtype=int).tolist()}


def result_to_dict(result, timings: bool = True) -> dict:
    """The JSON document of an :class:`~kinskel.pipeline.ExtractionResult`."""
    doc = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "kinskel_version": __version__,
           "input": result.input, "parameters": result.params.to_dict(),
           "frames": int(result.skeleton.nodes[0].positions.shape[0]) if result.skeleton.nodes else 0}
    doc.update(skeleton_to_dict(result.skeleton))
    doc["counts"] = result.skeleton.counts()
    doc["feature_points"] = np.asarray(result.feature_points).tolist()
    doc["reeb"] = result.reeb.counts()
    doc["warnings"] = list(result.warnings)
    doc["repairs"] = result.repairs.to_dict()
    if result.pieces is not None:
        doc["pieces"] = result.pieces.to_dict()
    if timings:
        doc["timings"] = {k: round(v, 6) for k, v in result.timings.items()}
    return doc


def dumps(doc: dict) -> str:
    """``json.dumps(doc, indent=1) + "\\n"``, the same text to the byte (tests/test_result.py), written
    without the standard library's pure-Python encoder (with an indent, json encodes every number by a
    generator step: 35 ms of a whole ``kinskel extract`` of the Horse, whose nodes hold some 25,000)."""
    parts: list[str] = []
    _encode(doc, "\n", parts)
    parts.append("\n")
    return "".join(parts)


_CONSTANTS = {True: "true", False: "false", None: "null"}  # looked up by identity of the key's type below


def _number(value) -> str:
    """A number as json writes it (floats by their repr, NaN and infinities as JavaScript's names)."""
    if isinstance(value, float):
        if value != value:
            return "NaN"
        if value in (_INF, -_INF):
            return "Infinity" if value > 0 else "-Infinity"
        return float.__repr__(value)
    return int.__repr__(value)


_INF = float("inf")


def _encode(value, newline: str, parts: list) -> None:
    """Append the text of ``value`` at the indent ``newline`` ("\\n" and one space per level) to
    ``parts``, as json's encoder with ``indent=1`` writes it; a list of floats alone (a point) is joined
    in one step."""
    if isinstance(value, str):
        parts.append(_string(value))
    elif value is None or value is True or value is False:
        parts.append(_CONSTANTS[value])
    elif isinstance(value, (int, float)):
        parts.append(_number(value))
    elif isinstance(value, (list, tuple)):
        if not value:
            parts.append("[]")
            return
        inner = newline + " "
        text = _points(value, inner)
        if text is not None:
            parts.extend(("[", inner, text, newline, "]"))
            return
        parts.append("[")
        for k, item in enumerate(value):
            parts.append(inner if k == 0 else "," + inner)
            _encode(item, inner, parts)
        parts.extend((newline, "]"))
    elif isinstance(value, dict):
        if not value:
            parts.append("{}")
            return
        inner = newline + " "
        parts.append("{")
        for k, (key, item) in enumerate(value.items()):
            parts.extend((inner if k == 0 else "," + inner, _key(key), ": "))
            _encode(item, inner, parts)
        parts.extend((newline, "}"))
    else:
        raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


def _points(value, inner: str) -> str | None:
    """The items of the list ``value`` at the indent ``inner``, as json's ``indent=1`` lays them out,
    when they are numbers (a point) or non-empty lists of numbers (a point per frame); None for any
    other list. The numbers are json's C encoder's (the same text as its pure-Python one's), laid out
    by replacing the separators: a number's text holds no comma or bracket."""
    first = value[0]
    if type(first) in (list, tuple):
        if not first or type(first[0]) not in (float, int):
            return None
    elif type(first) not in (float, int):
        return None
    try:
        text = _compact(value)[1:-1]
    except TypeError:  # not JSON at all: the general path raises json's error
        return None
    if '"' in text or "{" in text:
        return None
    if not text.startswith("["):  # numbers (constants too: each on its line, as any scalar)
        return None if "[" in text else text.replace(",", "," + inner)
    rows = text.count("],[")  # a list of lists: each "[" but the first must open a row after "],"
    if text.count("[") != rows + 1 or text.count("]") != rows + 1 or "[]" in text or text[-1] != "]":
        return None
    deeper = inner + " "
    text = text[1:-1].replace("],[", "\0").replace(",", "," + deeper)
    return "[" + deeper + text.replace("\0", inner + "]," + inner + "[" + deeper) + inner + "]"


def _key(key) -> str:
    """A dictionary key as json writes it (numbers and constants as strings of their JSON text)."""
    if isinstance(key, str):
        return _string(key)
    if key is None or key is True or key is False:
        return f'"{_CONSTANTS[key]}"'
    if isinstance(key, (int, float)):
        return f'"{_number(key)}"'
    raise TypeError(f"keys must be str, int, float, bool or None, not {type(key).__name__}")


def read_json(path, error=FormatError):
    """The document of a JSON file; ``error`` (a KinskelError class) names the file when it is missing
    or not JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{path}: not a readable JSON file ({exc})") from None


def load_skeleton(path) -> tuple[Skeleton, dict]:
    """Read a ``skeleton.json``; returns the :class:`Skeleton` and the whole document (read by
    :func:`skeleton_from_dict`, whose rules and errors name ``path``)."""
    doc = read_json(path)
    return skeleton_from_dict(doc, str(path)), doc


def skeleton_from_dict(doc, source: str = "<skeleton>") -> Skeleton:
    """The :class:`Skeleton` of a parsed ``skeleton.json`` document; the one reader of the format.

    A document is a skeleton when it is an object with a ``"nodes"`` list. ``"format"`` may be left
    out (hand-written skeletons given to ``kinskel evaluate``), but when present it must be
    ``"kinskel-skeleton"``; ``"edges"`` may be left out too (no edges). Every node needs a ``kind``
    (motion or topological) and ``positions`` (T, 3) or ``position`` (3,); ``joint_positions``, when
    present, has as many frames as ``positions``. Errors name ``source``, and the node (by id) at fault.
    """
    if not isinstance(doc, dict) or not isinstance(doc.get("nodes"), list):
        raise FormatError(f"{source}: not a kinskel skeleton (no \"nodes\" list)")
    if doc.get("format", FORMAT) != FORMAT:
        raise FormatError(f"{source}: format is {doc.get('format')!r}, expected {FORMAT!r}")
    nodes = [_node_from_dict(entry, k, source) for k, entry in enumerate(doc["nodes"])]
    try:
        edges = np.asarray(doc.get("edges", []), dtype=np.int64).reshape(-1, 2)
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{source}: edges must be a list of [id, id] pairs ({exc})") from None
    return Skeleton(nodes, edges)


def _node_from_dict(entry, k: int, source: str) -> SkeletonNode:
    if not isinstance(entry, dict):
        raise InputError(f"{source}: nodes[{k}] is not an object")
    node_id = entry.get("id", k)
    where = f"{source}: node {node_id}"
    kind = entry.get("kind")
    if kind not in ("motion", "topological"):
        raise InputError(f"{where}: kind must be 'motion' or 'topological', got {kind!r}")
    key = "positions" if "positions" in entry else "position"
    if key not in entry:
        raise InputError(f"{where}: a node needs 'positions' or 'position'")
    positions = point_array(entry[key], f"{where}: {key}")
    joint = entry.get("joint_positions")
    joint = None if joint is None else point_array(joint, f"{where}: joint_positions", len(positions))
    try:
        return SkeletonNode(int(node_id), kind, positions, critical=entry.get("critical"),
                            vertex=entry.get("vertex"), f=float(entry.get("f", 0.0)), arc=entry.get("arc"),
                            piece=int(entry.get("piece") or 0), joint_positions=joint)
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{where}: malformed node ({exc})") from None


def point_array(value, where: str, frames: int | None = None) -> np.ndarray:
    """``value`` as points (k, 3) float64 (one point [x, y, z] gives k = 1), finite, and ``frames``
    of them when given; the InputError starts with ``where``."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where} is not a list of numbers") from None
    if array.ndim == 1:
        array = array[None]
    if array.ndim != 2 or array.shape[1] != 3 or len(array) == 0:
        raise InputError(f"{where} must be [x, y, z] or a list of them, got shape {array.shape}")
    if frames is not None and len(array) != frames:
        raise InputError(f"{where} has {len(array)} frames, the node's positions have {frames}")
    if not np.isfinite(array).all():
        raise InputError(f"{where} holds NaN or infinite coordinates")
    return array


def fields_arrays(result) -> dict:
    """The per-vertex arrays written to ``fields.npz``."""
    return {"deviation": result.deviation, "f": result.f, "segments": result.segments,
            "feature_points": np.asarray(result.feature_points), "reeb_arc": result.reeb.vertex_arc}
