"""The writers of a result folder's meshes: OBJ (plain, and one group per segment) and PLY (binary or
ASCII, with colours). :mod:`.obj` and :mod:`.ply` give them as their ``export_mesh``; they live here, apart
from the readers (and their text parsers, :mod:`._text`), so that ``kinskel extract`` does not compile
some 500 lines of readers it never calls."""

from __future__ import annotations

import numpy as np

from ..errors import InputError, OutputError
from ..geometry import face_labels

__all__ = ["export_obj", "export_segmented_obj", "export_ply", "export_colored_ply"]


def _number_format(vertices: np.ndarray) -> str:
    # enough digits that reading the text back gives the same floats
    return "%.9g" if vertices.dtype == np.float32 else "%.17g"


# bytes formatted as bytes: a mesh of 1M vertices is some 100 MB of text, which as str would be joined
# and encoded again before it is written
def _vertex_bytes(vertices: np.ndarray) -> bytes:
    fmt = _number_format(vertices)
    line = f"v {fmt} {fmt} {fmt}\n".encode()
    return (line * len(vertices)) % tuple(vertices.ravel().tolist())


def _face_bytes(faces: np.ndarray) -> bytes:
    return (b"f %d %d %d\n" * len(faces)) % tuple((faces + 1).ravel().tolist())


def _write(path, *parts: str | bytes) -> None:
    """Write ``parts`` one after the other into the file ``path`` (str parts as UTF-8)."""
    try:
        with open(path, "wb") as out:
            for part in parts:
                out.write(part.encode() if isinstance(part, str) else part)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None


def _mesh_arrays(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.asarray(vertices)
    if not np.issubdtype(vertices.dtype, np.floating):
        vertices = vertices.astype(np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise InputError(f"vertices must have shape (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"faces must have shape (m, 3), got {faces.shape}")
    return vertices, faces


def export_obj(path, vertices, faces) -> None:
    """Write one triangle mesh as OBJ (``v`` and ``f`` records, floats written to round-trip exactly).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int, 0-based
    """
    vertices, faces = _mesh_arrays(vertices, faces)
    _write(path, _vertex_bytes(vertices), _face_bytes(faces))


def export_segmented_obj(path, vertices, faces, labels) -> None:
    """Write a mesh as OBJ with one group ``g segment_k`` per segment.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    labels : (n,) int
        Segment of every vertex; a face goes to the segment of the majority of its corners.
        Negative labels (no segment) go to the group ``unassigned``.

    Examples
    --------
    >>> export_segmented_obj("segments.obj", V, F, labels)  # doctest: +SKIP
    """
    vertices, faces = _mesh_arrays(vertices, faces)
    labels = np.asarray(labels)
    if labels.shape != (len(vertices),):
        raise InputError(f"labels must have shape ({len(vertices)},) (one per vertex), got {labels.shape}")
    per_face = face_labels(labels, faces)
    order = np.argsort(per_face, kind="stable")
    groups, starts = np.unique(per_face[order], return_index=True)
    stops = np.append(starts[1:], len(order))
    parts = [_vertex_bytes(vertices)]
    for group, begin, stop in zip(groups, starts, stops):  # one loop step per segment
        name = f"segment_{int(group)}" if group >= 0 else "unassigned"
        parts.append(f"g {name}\n")
        parts.append(_face_bytes(faces[order[begin:stop]]))
    _write(path, *parts)


def export_ply(path, vertices, faces, colors=None, ascii: bool = False) -> None:
    """Write a triangle mesh as PLY (binary little-endian unless ``ascii``), with optional colours.

    Parameters
    ----------
    vertices : (n, 3) float
        Written as ``float`` when float32, else as ``double``.
    faces : (m, 3) int
    colors : (n, 3) or (n, 4) uint8, optional
        Per-vertex ``red green blue (alpha)``.
    """
    vertices, faces = _mesh_arrays(vertices, faces)
    kind = "float" if vertices.dtype == np.float32 else "double"
    fields = [("x", vertices.dtype), ("y", vertices.dtype), ("z", vertices.dtype)]
    header = ["ply", f"format {'ascii' if ascii else 'binary_little_endian'} 1.0",
              "comment written by kinskel", f"element vertex {len(vertices)}",
              f"property {kind} x", f"property {kind} y", f"property {kind} z"]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape not in ((len(vertices), 3), (len(vertices), 4)):
            raise InputError(f"colors must have shape ({len(vertices)}, 3 or 4), got {colors.shape}")
        if colors.dtype != np.uint8:
            raise InputError(f"colors must be uint8 (0-255), got dtype {colors.dtype}")
        channels = ["red", "green", "blue", "alpha"][:colors.shape[1]]
        header += [f"property uchar {c}" for c in channels]
        fields += [(c, np.uint8) for c in channels]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    table = np.empty(len(vertices), dtype=np.dtype(fields).newbyteorder("<"))
    for k, axis in enumerate("xyz"):
        table[axis] = vertices[:, k]
    if colors is not None:
        for k, channel in enumerate(channels):
            table[channel] = colors[:, k]
    records = np.empty(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    records["n"] = 3
    records["i"] = faces
    try:
        with open(path, "wb") as out:
            out.write(("\n".join(header) + "\n").encode("ascii"))
            if ascii:
                fmt = "%.9g" if vertices.dtype == np.float32 else "%.17g"
                row = " ".join([fmt] * 3 + ["%d"] * (len(fields) - 3)) + "\n"
                columns = [table[name].astype(object if k < 3 else np.int64) for k, (name, _) in
                           enumerate(fields)]
                values = np.stack(columns, axis=1).ravel().tolist()
                out.write(((row * len(vertices)) % tuple(values)).encode("ascii"))
                out.write((("3 %d %d %d\n" * len(faces)) % tuple(faces.ravel().tolist())).encode("ascii"))
            else:
                out.write(table.tobytes())
                out.write(records.tobytes())
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None


def export_colored_ply(path, vertices, faces, colors) -> None:
    """Write a mesh with per-vertex colours as binary PLY, which common viewers show in colour.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    colors : (n, 3) or (n, 4) uint8
        For example :func:`~kinskel.render.colors.segment_colors` of a segmentation or
        :func:`~kinskel.render.colors.scalar_colors` of a field.

    Examples
    --------
    >>> export_colored_ply("segments.ply", V, F, segment_colors(labels))  # doctest: +SKIP
    >>> export_colored_ply("deviation.ply", V, F, scalar_colors(L_d))  # doctest: +SKIP
    """
    if colors is None:
        raise InputError("export_colored_ply needs colors (n, 3|4) uint8")
    export_ply(path, vertices, faces, colors=colors)
