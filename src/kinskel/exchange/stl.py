"""STL (binary and ASCII): triangles without shared vertices, welded by exact position.

STL stores every triangle's three corners on their own, so :func:`read_mesh` welds corners at exactly the
same position into one vertex (vertices numbered in order of first appearance). Frames of an animation
must list the same triangles in the same order; :class:`Weld` applies frame 0's welding to them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..animation import Animation
from ..errors import FormatError, OutputError
from ..geometry import face_normals
from ._text import parse_numbers, split_lines
from ._meshout import _mesh_arrays
from .obj import read_bytes

__all__ = ["load", "read_mesh", "read_corners", "parse_corners", "Weld", "export", "export_mesh", "READERS"]

_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def parse_corners(buffer: bytes, source: str = "<stl>") -> np.ndarray:
    """(m, 3, 3) the corners of every triangle of STL bytes (float32 for binary, float64 for ASCII)."""
    if len(buffer) >= 84:
        count = int(np.frombuffer(buffer, dtype="<u4", count=1, offset=80)[0])
        if len(buffer) == 84 + 50 * count:
            if count == 0:
                raise FormatError(f"{source}: no triangles")
            return np.frombuffer(buffer, dtype=_RECORD, count=count, offset=84)["corners"].copy()
    if buffer.lstrip()[:5].lower() == b"solid":
        return _ascii_corners(buffer, source)
    if len(buffer) >= 84:
        count = int(np.frombuffer(buffer, dtype="<u4", count=1, offset=80)[0])
        raise FormatError(f"{source}: binary STL of {count} triangles should be {84 + 50 * count} bytes, "
                          f"it is {len(buffer)} (truncated or not STL)")
    raise FormatError(f"{source}: not an STL file (too short and no 'solid' header)")


def _ascii_corners(buffer: bytes, source: str) -> np.ndarray:
    lines = split_lines(buffer)
    is_vertex = lines.keyword(b"vertex")
    n_facets = int(lines.keyword(b"facet").sum())
    n_corners = int(is_vertex.sum())
    if n_corners == 0:
        raise FormatError(f"{source}: no triangles")
    if n_corners != 3 * n_facets:
        raise FormatError(f"{source}: {n_facets} facets with {n_corners} vertices; every facet needs 3 "
                          "(truncated, or not triangles)")
    counts = lines.token_counts(is_vertex)
    if (counts != 4).any():
        line = np.flatnonzero(is_vertex)[np.argmax(counts != 4)]
        raise FormatError(f"{source}: line {line + 1}: a vertex needs 3 coordinates")
    lines.blank_keywords(is_vertex, len(b"vertex"))
    flat = parse_numbers(lines.select(is_vertex), np.float64, 3 * n_corners, f"{source}: vertex lines")
    return flat.reshape(-1, 3, 3)


def read_corners(path) -> np.ndarray:
    """(m, 3, 3) the corners of every triangle of an STL file."""
    return parse_corners(read_bytes(path), str(path))


@dataclass
class Weld:
    """Corners at the same position merged into vertices.

    Attributes
    ----------
    representative : (n,) int64
        For every vertex, the first corner (flat index into the 3m corners) at its position.
    corner_vertex : (3m,) int64
        For every corner, its vertex.
    """

    representative: np.ndarray
    corner_vertex: np.ndarray

    @classmethod
    def of(cls, corners: np.ndarray) -> "Weld":
        """Weld ``corners`` (m, 3, 3) by exact position; vertices numbered in order of first appearance."""
        flat = corners.reshape(-1, 3)
        _, first, inverse = np.unique(flat, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        return cls(first[order].astype(np.int64), rank[inverse.reshape(-1)].astype(np.int64))

    @property
    def faces(self) -> np.ndarray:
        """(m, 3) int64 triangles on the welded vertices."""
        return self.corner_vertex.reshape(-1, 3)

    def vertices(self, corners: np.ndarray, source: str = "<stl>") -> np.ndarray:
        """(n, 3) the vertex positions of a frame whose triangles are those this weld was made from.

        Raises :class:`FormatError` when the frame has another number of triangles, or when corners that
        share a vertex are not at the same position (the triangles are not the same).
        """
        flat = corners.reshape(-1, 3)
        if len(flat) != len(self.corner_vertex):
            raise FormatError(f"{source}: {len(flat) // 3} triangles, frame 0 has "
                              f"{len(self.corner_vertex) // 3}")
        vertices = flat[self.representative]
        shared = vertices[self.corner_vertex]
        # NaN corners are left for the caller's check of the coordinates, which names the vertex
        apart = np.any((flat != shared) & ~(np.isnan(flat) & np.isnan(shared)), axis=1)
        if apart.any():
            corner = int(np.argmax(apart))
            raise FormatError(f"{source}: triangle {corner // 3} corner {corner % 3} is not at the vertex it "
                              "shares with other triangles in frame 0 (STL frames must list the same "
                              "triangles in the same order)")
        return vertices


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """The welded vertices (n, 3) and triangles (m, 3) int64 of an STL file."""
    corners = read_corners(path)
    weld = Weld.of(corners)
    return corners.reshape(-1, 3)[weld.representative], weld.faces


def load(path, **_options) -> Animation:
    """A one-frame :class:`Animation` from an STL file (corners welded by exact position)."""
    vertices, faces = read_mesh(path)
    return Animation(vertices, faces, source=str(path))


def export_mesh(path, vertices, faces) -> None:
    """Write a triangle mesh as binary STL (float32 corners and unit normals)."""
    vertices, faces = _mesh_arrays(vertices, faces)
    stored = vertices.astype(np.float32)
    records = np.zeros(len(faces), dtype=_RECORD)
    records["normal"] = face_normals(stored, faces)  # of the triangles as written; (0, 0, 0) if degenerate
    records["corners"] = stored[faces]
    header = b"binary STL written by kinskel".ljust(80, b" ")
    try:
        with open(path, "wb") as out:
            out.write(header)
            out.write(np.uint32(len(faces)).tobytes())
            out.write(records.tobytes())
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None


def export(animation: Animation, path, frame: int = 0) -> None:
    """Write one frame of ``animation`` as binary STL."""
    export_mesh(path, animation.vertices[frame], animation.faces)


READERS = {".stl": load}
"""The file extensions this module reads."""
