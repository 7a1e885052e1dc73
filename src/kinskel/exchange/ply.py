"""Stanford PLY: a numpy reader (ASCII and binary, either byte order) and writers, with per-vertex colours.

The reader takes the ``x y z`` properties of the ``vertex`` element and the index list of the ``face``
element (``vertex_indices`` or ``vertex_index``); polygons are split into fans. Other elements and
properties are skipped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..animation import Animation
from ..errors import FormatError
from ._text import Lines, fan_triangulate, parse_numbers, ragged_rows
from ..render.colors import scalar_colors, segment_colors
from ._meshout import export_colored_ply, export_ply as export_mesh
from .obj import read_bytes

__all__ = ["load", "read_mesh", "parse", "export", "export_mesh", "export_colored_ply",
           "segment_colors", "scalar_colors", "READERS"]

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_FACE_LISTS = ("vertex_indices", "vertex_index")


class _Element:
    def __init__(self, name: str, count: int):
        self.name = name
        self.count = count
        self.properties: list[tuple[str, str, str | None]] = []  # (name, value type, list count type)

    @property
    def has_list(self) -> bool:
        return any(count is not None for _, _, count in self.properties)


def _header(buffer: bytes, source: str) -> tuple[str, list[_Element], int]:
    if not buffer.startswith(b"ply"):
        raise FormatError(f"{source}: not a PLY file (it does not start with 'ply')")
    marker = buffer.find(b"end_header")
    if marker < 0:
        raise FormatError(f"{source}: PLY header has no 'end_header'")
    body = buffer.find(b"\n", marker)
    body = len(buffer) if body < 0 else body + 1
    fmt = None
    elements: list[_Element] = []
    for number, raw in enumerate(buffer[:marker].decode("ascii", "replace").splitlines(), 1):
        words = raw.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
                if fmt not in _FORMATS:
                    raise FormatError(f"{source}: unknown PLY format {fmt!r}")
            elif words[0] == "element":
                elements.append(_Element(words[1], int(words[2])))
                if elements[-1].count < 0:
                    raise FormatError(f"{source}: header line {number}: element {words[1]!r} has a negative "
                                      f"count {words[2]}")
            elif words[0] == "property":
                if not elements:
                    raise FormatError(f"{source}: header line {number}: a property before any element")
                if words[1] == "list":
                    elements[-1].properties.append((words[4], _TYPES[words[3]], _TYPES[words[2]]))
                else:
                    elements[-1].properties.append((words[2], _TYPES[words[1]], None))
        except FormatError:
            raise
        except (IndexError, KeyError, ValueError):
            raise FormatError(f"{source}: header line {number} is malformed: {raw.strip()!r}") from None
    if fmt is None:
        raise FormatError(f"{source}: PLY header has no 'format' line")
    return fmt, elements, body


def _check_elements(elements: list[_Element], source: str) -> tuple[_Element, _Element]:
    named = {e.name: e for e in elements}
    if "vertex" not in named or named["vertex"].count == 0:
        raise FormatError(f"{source}: no vertices (no 'vertex' element)")
    if "face" not in named or named["face"].count == 0:
        raise FormatError(f"{source}: no faces (no 'face' element)")
    vertex, face = named["vertex"], named["face"]
    names = [p[0] for p in vertex.properties]
    if not all(axis in names for axis in "xyz"):
        raise FormatError(f"{source}: the vertex element has no x, y, z properties")
    if vertex.has_list:
        raise FormatError(f"{source}: list properties on vertices are not supported")
    lists = [p for p in face.properties if p[2] is not None]
    if len(lists) != 1 or lists[0][0] not in _FACE_LISTS:
        raise FormatError(f"{source}: the face element has no vertex_indices list")
    return vertex, face


def parse(buffer: bytes, source: str = "<ply>") -> tuple[np.ndarray, np.ndarray]:
    """The vertices (n, 3) float64 and triangles (m, 3) int64 of PLY bytes."""
    fmt, elements, body = _header(buffer, source)
    vertex, face = _check_elements(elements, source)
    if _FORMATS[fmt] is None:
        vertices, faces = _parse_ascii(buffer, body, elements, vertex, face, source)
    else:
        vertices, faces = _parse_binary(buffer, body, _FORMATS[fmt], elements, vertex, face, source)
    bad = (faces < 0) | (faces >= len(vertices))
    if bad.any():
        index = int(np.argmax(bad.any(axis=1)))
        vertex = int(faces[index][bad[index]][0])
        raise FormatError(f"{source}: triangle {index} refers to a vertex that does not exist "
                          f"(vertex {vertex} of {len(vertices)})")
    return vertices, faces


def _scalar_dtype(element: _Element, order: str) -> np.dtype:
    return np.dtype([(name, order + kind) for name, kind, _ in element.properties])


def _xyz(table, names) -> np.ndarray:
    return np.stack([np.asarray(table[axis], dtype=np.float64) for axis in "xyz"], axis=1) \
        if names is None else table[:, [names.index(axis) for axis in "xyz"]].astype(np.float64)


def _parse_binary(buffer, offset, order, elements, vertex, face, source):
    vertices = faces = None
    for element in elements:
        if element is face or (element.has_list and faces is None):
            if element is not face:
                raise FormatError(f"{source}: element {element.name!r} with lists comes before the "
                                  "faces; not supported")
            faces, offset = _binary_faces(buffer, offset, order, face, source)
            continue
        if element.has_list:
            break  # elements after the faces are not needed
        dtype = _scalar_dtype(element, order)
        size = dtype.itemsize * element.count
        if offset + size > len(buffer):
            raise FormatError(f"{source}: truncated: the {element.name} element needs {size} bytes, "
                              f"{max(len(buffer) - offset, 0)} remain")
        if element is vertex:
            vertices = _xyz(np.frombuffer(buffer, dtype=dtype, count=element.count, offset=offset), None)
        offset += size
        if vertices is not None and faces is not None:
            break
    return vertices, faces


def _binary_faces(buffer, offset, order, face, source):
    """Faces whose corner count is that of the first face: one fixed-size record per face."""
    before, after, count_type, index_type = [], [], None, None
    for name, kind, count in face.properties:
        if count is not None:
            count_type, index_type = order + count, order + kind
        else:
            (after if count_type else before).append((name, order + kind))
    lead = np.dtype(before)
    if offset + lead.itemsize + np.dtype(count_type).itemsize > len(buffer):
        raise FormatError(f"{source}: truncated: the file ends before the first face")
    corners = int(np.frombuffer(buffer, dtype=count_type, count=1, offset=offset + lead.itemsize)[0])
    if corners < 3:
        raise FormatError(f"{source}: face 0 has {corners} corners")
    record = np.dtype(before + [("n", count_type), ("i", index_type, (corners,))] + after)
    size = record.itemsize * face.count
    if offset + size > len(buffer):
        # too short for faces all the size of the first: truncated, or polygons of several sizes
        truncated = (f"{source}: truncated: {face.count} faces of {corners} corners need {size} bytes, "
                     f"{len(buffer) - offset} remain")
        return _binary_faces_mixed(buffer, offset, order, face, truncated)
    table = np.frombuffer(buffer, dtype=record, count=face.count, offset=offset)
    other = table["n"] != corners
    if other.any():
        # mixed polygon sizes: records have no fixed size, fall back to a sequential reader
        return _binary_faces_mixed(buffer, offset, order, face, f"{source}: the faces cannot be read")
    flat = table["i"].reshape(-1).astype(np.int64)
    offsets = np.arange(face.count, dtype=np.int64) * corners
    return fan_triangulate(flat, offsets, np.full(face.count, corners)), offset + size


def _binary_faces_mixed(buffer, offset, order, face, failure: str):
    """Faces of several polygon sizes, whose records have no fixed size: walk the records (compiled),
    then gather every corner index at once. ``failure`` is the error when the records run off the end."""
    before, count_type, index_type, after = 0, None, None, 0
    for _, kind, count in face.properties:
        if count is not None:
            count_type, index_type = np.dtype(order + count), np.dtype(order + kind)
        elif count_type is None:
            before += np.dtype(kind).itemsize
        else:
            after += np.dtype(kind).itemsize
    smallest = before + count_type.itemsize + 3 * index_type.itemsize + after  # a triangle's record
    if face.count * smallest > len(buffer) - offset:
        raise FormatError(failure)
    data = np.frombuffer(buffer, dtype=np.uint8)
    starts, corners, end = _walk_records(data, offset, face.count, before, count_type.itemsize,
                                         order == ">", index_type.itemsize, after)
    if end < 0:
        raise FormatError(failure)
    if (corners < 3).any():
        raise FormatError(f"{failure.split(': ')[0]}: face {int(np.argmax(corners < 3))} has fewer than 3 "
                          "corners")
    rows, total = ragged_rows(corners)
    corner = np.arange(total) - np.repeat(rows, corners)
    positions = np.repeat(starts, corners) + corner * index_type.itemsize
    raw = data[positions[:, None] + np.arange(index_type.itemsize)]
    flat = raw.copy().view(index_type).reshape(-1).astype(np.int64)
    return fan_triangulate(flat, rows, corners), end


def _walk_records(data, pos, n, before, count_size, big_endian, index_size, after):
    """Walk ``n`` face records of a binary PLY from byte ``pos`` of ``data``: the start of every record's
    index list and its corner count, and the byte after the last record (-1 when the data ends first)."""
    global _walk_records_compiled
    if _walk_records_compiled is None:
        # numba takes ~0.3 s to import: a binary PLY with a face list pays it, not every import of
        # kinskel.exchange (which `kinskel --help` does, for the formats its commands list)
        from numba import njit

        _walk_records_compiled = njit(cache=True)(_walk_records_loop)
    return _walk_records_compiled(data, pos, n, before, count_size, big_endian, index_size, after)


_walk_records_compiled = None


def _walk_records_loop(data, pos, n, before, count_size, big_endian, index_size, after):  # pragma: no cover
    """:func:`_walk_records` in plain Python, for numba to compile: a loop over the records, since each
    record's length depends on the one before."""
    starts = np.empty(n, dtype=np.int64)
    corners = np.empty(n, dtype=np.int64)
    for f in range(n):
        p = pos + before
        if p + count_size > len(data):
            return starts, corners, -1
        c = 0
        for b in range(count_size):
            c = (c << 8) | data[p + (b if big_endian else count_size - 1 - b)]
        starts[f] = p + count_size
        corners[f] = c
        pos = p + count_size + c * index_size + after
        if pos > len(data):
            return starts, corners, -1
    return starts, corners, pos


def _parse_ascii(buffer, body, elements, vertex, face, source):
    lines = Lines(np.frombuffer(buffer, dtype=np.uint8, offset=body).copy())
    nonblank = np.flatnonzero(lines.first < lines.end)
    row = 0
    vertices = faces = None
    for element in elements:
        if row + element.count > len(nonblank):
            raise FormatError(f"{source}: truncated: the {element.name} element needs {element.count} "
                              f"lines, {len(nonblank) - row} remain")
        chosen = np.zeros(len(lines), dtype=bool)
        chosen[nonblank[row:row + element.count]] = True
        if element is vertex:
            width = len(element.properties)
            counts = lines.token_counts(chosen)
            wrong = counts != width
            if wrong.any():
                raise FormatError(f"{source}: vertex {int(np.argmax(wrong))} has {counts[np.argmax(wrong)]} "
                                  f"values, the header declares {width}")
            flat = parse_numbers(lines.select(chosen), np.float64, width * element.count,
                                 f"{source}: vertex lines")
            names = [p[0] for p in element.properties]
            vertices = _xyz(flat.reshape(element.count, width), names)
        elif element is face:
            faces = _ascii_faces(lines, chosen, face, source)
        row += element.count
        if vertices is not None and faces is not None:
            break
    return vertices, faces


def _ascii_faces(lines, chosen, face, source):
    before = next(k for k, p in enumerate(face.properties) if p[2] is not None)
    after = len(face.properties) - before - 1
    counts = lines.token_counts(chosen)
    text = lines.select(chosen)
    try:
        flat = parse_numbers(text, np.int64, int(counts.sum()), f"{source}: face lines")
    except FormatError:  # float face properties (colours, quality) after the indices
        flat = parse_numbers(text, np.float64, int(counts.sum()), f"{source}: face lines")
    offsets, _ = ragged_rows(counts)
    corners = flat[offsets + before].astype(np.int64)
    wrong = counts != before + 1 + corners + after
    if wrong.any():
        raise FormatError(f"{source}: face {int(np.argmax(wrong))} does not have the number of values "
                          "its corner count says")
    if (corners < 3).any():
        raise FormatError(f"{source}: face {int(np.argmax(corners < 3))} has fewer than 3 corners")
    triangles = fan_triangulate(flat, offsets + before + 1, corners)
    if flat.dtype != np.int64:
        exact = fan_triangulate(flat.astype(np.int64), offsets + before + 1, corners)
        if np.any(triangles != exact):
            raise FormatError(f"{source}: a face index is not an integer")
        triangles = exact
    return triangles


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (n, 3) float64 and triangles (m, 3) int64 of a PLY file."""
    return parse(read_bytes(path), str(path))


def load(path, **_options) -> Animation:
    """A one-frame :class:`Animation` from a PLY file."""
    vertices, faces = read_mesh(path)
    return Animation(vertices, faces, source=str(path))


def export(animation: Animation, path, frame: int = 0, ascii: bool = False) -> None:
    """Write one frame of ``animation`` as PLY."""
    export_mesh(path, animation.vertices[frame], animation.faces, ascii=ascii)


def read_colors(path) -> np.ndarray | None:
    """(n, 3|4) uint8 per-vertex colours of a PLY file, or None when it has none."""
    buffer = read_bytes(path)
    source = str(path)
    fmt, elements, body = _header(buffer, source)
    vertex, _ = _check_elements(elements, source)
    names = [p[0] for p in vertex.properties]
    channels = [c for c in ("red", "green", "blue", "alpha") if c in names]
    if len(channels) < 3:
        return None
    if _FORMATS[fmt] is None:
        lines = Lines(np.frombuffer(buffer, dtype=np.uint8, offset=body).copy())
        nonblank = np.flatnonzero(lines.first < lines.end)
        offset = sum(e.count for e in elements[:elements.index(vertex)])
        chosen = np.zeros(len(lines), dtype=bool)
        chosen[nonblank[offset:offset + vertex.count]] = True
        flat = parse_numbers(lines.select(chosen), np.float64, len(names) * vertex.count, source)
        table = flat.reshape(vertex.count, len(names))
        return table[:, [names.index(c) for c in channels]].astype(np.uint8)
    order = _FORMATS[fmt]
    offset = body
    for element in elements[:elements.index(vertex)]:
        offset += _scalar_dtype(element, order).itemsize * element.count
    table = np.frombuffer(buffer, dtype=_scalar_dtype(vertex, order), count=vertex.count, offset=offset)
    return np.stack([table[c] for c in channels], axis=1).astype(np.uint8)


READERS = {".ply": load}
"""The file extensions this module reads."""
