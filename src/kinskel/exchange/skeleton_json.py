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
  "pieces": [{"id", "faces", "vertices", "area", "diameter"}, ...] (the kept ones)}``
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import FormatError
from ..skeleton import Skeleton, SkeletonNode

__all__ = ["FORMAT", "SCHEMA_VERSION", "skeleton_to_dict", "result_to_dict", "dumps", "load_skeleton",
           "fields_arrays"]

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
    return json.dumps(doc, indent=1) + "\n"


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
    """Read a ``skeleton.json``; returns the :class:`Skeleton` and the whole document."""
    path = Path(path)
    doc = read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise FormatError(f"{path}: not a kinskel skeleton (no \"format\": \"{FORMAT}\")")
    try:
        nodes = []
        for entry in doc["nodes"]:
            positions = np.asarray(entry.get("positions") or [entry["position"]], dtype=np.float64)
            joint = entry.get("joint_positions")
            nodes.append(SkeletonNode(int(entry["id"]), str(entry["kind"]), positions.reshape(-1, 3),
                                      critical=entry.get("critical"), vertex=entry.get("vertex"),
                                      f=float(entry.get("f", 0.0)), arc=entry.get("arc"),
                                      piece=int(entry.get("piece") or 0),
                                      joint_positions=None if joint is None else
                                      np.asarray(joint, dtype=np.float64).reshape(-1, 3)))
        edges = np.asarray(doc["edges"], dtype=np.int64).reshape(-1, 2)
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{path}: malformed skeleton ({exc!r})") from None
    return Skeleton(nodes, edges), doc


def fields_arrays(result) -> dict:
    """The per-vertex arrays written to ``fields.npz``."""
    return {"deviation": result.deviation, "f": result.f, "segments": result.segments,
            "feature_points": np.asarray(result.feature_points), "reeb_arc": result.reeb.vertex_arc}
