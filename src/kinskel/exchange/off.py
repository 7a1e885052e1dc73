"""Object File Format (OFF, ASCII): reader and writer of one triangle mesh.

Variants with colours or normals (``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``) are read for their positions;
polygons are split into fans; ``#`` comments are ignored.
"""

from __future__ import annotations

import numpy as np

from ..animation import Animation
from ..errors import FormatError
from ._text import fan_triangulate, parse_numbers, ragged_rows, split_lines
from ._meshout import _mesh_arrays, _number_format, _write
from .obj import read_bytes

__all__ = ["load", "read_mesh", "parse", "export", "export_mesh", "READERS"]

_KEYWORDS = (b"OFF", b"COFF", b"NOFF", b"CNOFF", b"STOFF", b"STCOFF", b"STNOFF", b"STCNOFF")


def parse(buffer: bytes, source: str = "<off>") -> tuple[np.ndarray, np.ndarray]:
    """The vertices (n, 3) float64 and triangles (m, 3) int64 of OFF text."""
    lines = split_lines(buffer)
    if b"#" in buffer:
        lines.blank_from(ord("#"))
    content = np.flatnonzero(lines.first < lines.end)
    if len(content) == 0:
        raise FormatError(f"{source}: empty file")
    head = content[0]
    words = lines.data[lines.first[head]:lines.end[head]].tobytes().split()
    keyword = words[0]
    if keyword not in _KEYWORDS:
        detail = "4-dimensional and n-dimensional OFF are" if b"OFF" in keyword else "it is"
        raise FormatError(f"{source}: not an OFF file ({detail} not supported; header {keyword[:20]!r})")
    if b"BINARY" in words[1:2]:
        raise FormatError(f"{source}: binary OFF is not supported")
    rest = words[1:]
    row = 1
    if not rest:
        if len(content) < 2:
            raise FormatError(f"{source}: truncated: no vertex and face counts")
        rest = lines.data[lines.first[content[1]]:lines.end[content[1]]].tobytes().split()
        row = 2
    try:
        n_vertices, n_faces = int(rest[0]), int(rest[1])
    except (IndexError, ValueError):
        raise FormatError(f"{source}: the counts line is not 'vertices faces edges'") from None
    if n_vertices <= 0 or n_faces <= 0:
        raise FormatError(f"{source}: {n_vertices} vertices and {n_faces} faces: nothing to read")
    if len(content) < row + n_vertices + n_faces:
        raise FormatError(f"{source}: truncated: the header declares {n_vertices} vertices and {n_faces} "
                          f"faces, the file has {max(len(content) - row, 0)} records")
    vertex_lines = np.zeros(len(lines), dtype=bool)
    vertex_lines[content[row:row + n_vertices]] = True
    face_lines = np.zeros(len(lines), dtype=bool)
    face_lines[content[row + n_vertices:row + n_vertices + n_faces]] = True

    counts = lines.token_counts(vertex_lines)
    if (counts < 3).any():
        raise FormatError(f"{source}: vertex {int(np.argmax(counts < 3))} has fewer than 3 coordinates")
    flat = parse_numbers(lines.select(vertex_lines), np.float64, int(counts.sum()), f"{source}: vertices")
    offsets, _ = ragged_rows(counts)
    vertices = flat.reshape(-1, 3) if np.all(counts == 3) else flat[offsets[:, None] + np.arange(3)]

    counts = lines.token_counts(face_lines)
    text = lines.select(face_lines)
    try:
        flat = parse_numbers(text, np.int64, int(counts.sum()), f"{source}: faces")
    except FormatError:  # faces followed by float colours
        flat = parse_numbers(text, np.float64, int(counts.sum()), f"{source}: faces")
    offsets, _ = ragged_rows(counts)
    corners = flat[offsets].astype(np.int64)
    wrong = (corners < 3) | (counts < corners + 1)
    if wrong.any():
        face = int(np.argmax(wrong))
        raise FormatError(f"{source}: face {face} declares {corners[face]} corners and has "
                          f"{counts[face] - 1} values")
    faces = fan_triangulate(flat, offsets + 1, corners)
    if flat.dtype != np.int64:
        exact = faces.astype(np.int64)
        if np.any(faces != exact):
            raise FormatError(f"{source}: a face index is not an integer")
        faces = exact
    corners_flat = flat[_corner_positions(offsets, corners)].astype(np.int64)
    bad = (corners_flat < 0) | (corners_flat >= n_vertices)
    if bad.any():
        k = int(np.argmax(bad))
        face = int(np.searchsorted(np.cumsum(corners), k, side="right"))
        raise FormatError(f"{source}: face {face} refers to a vertex that does not exist "
                          f"(vertex {corners_flat[k]} of {n_vertices})")
    return vertices, faces


def _corner_positions(offsets: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Flat positions of every polygon's corner indices (after its count) in the parsed numbers."""
    rows, total = ragged_rows(corners)
    return np.repeat(offsets + 1 - rows, corners) + np.arange(total)


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (n, 3) float64 and triangles (m, 3) int64 of an OFF file."""
    return parse(read_bytes(path), str(path))


def load(path, **_options) -> Animation:
    """A one-frame :class:`Animation` from an OFF file."""
    vertices, faces = read_mesh(path)
    return Animation(vertices, faces, source=str(path))


def export_mesh(path, vertices, faces) -> None:
    """Write a triangle mesh as ASCII OFF (floats written to round-trip exactly)."""
    vertices, faces = _mesh_arrays(vertices, faces)
    fmt = _number_format(vertices)
    text = (f"OFF\n{len(vertices)} {len(faces)} 0\n"
            + (f"{fmt} {fmt} {fmt}\n" * len(vertices)) % tuple(vertices.ravel().tolist())
            + ("3 %d %d %d\n" * len(faces)) % tuple(faces.ravel().tolist()))
    _write(path, text)


def export(animation: Animation, path, frame: int = 0) -> None:
    """Write one frame of ``animation`` as OFF."""
    export_mesh(path, animation.vertices[frame], animation.faces)


READERS = {".off": load}
"""The file extensions this module reads."""
